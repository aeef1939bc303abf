//! Layers: several lattices on one mesh, in order.
//!
//! A layer is an entity of its own: [`FfdLayer`] (which lattice, how strongly) and the
//! relationship [`FfdLayerOf`] to the mesh (or the root of a glTF scene); the mesh gets
//! [`FfdStack`], Bevy's ordered collection of its layers, whose order is the evaluation
//! order ([`FfdCompose`]). An [`FfdMask`](crate::FfdMask) on the layer entity masks that
//! layer, a sphere or box mask in the layer entity's local space. An
//! [`FfdTarget`](crate::FfdTarget) on the mesh is one more layer, the first (strength 1,
//! masked by an `FfdMask` on the mesh).

use bevy::prelude::*;

use crate::FfdLattice;

/// One lattice's share in deforming a mesh: put it on an entity with [`FfdLayerOf`].
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ffd::prelude::*;
/// # fn spawn(mut commands: Commands, squash: Entity, bulge: Entity, mesh: Handle<Mesh>) {
/// let prop = commands.spawn(Mesh3d(mesh)).id();
/// // Squash the whole prop, then bulge it at half strength, in that order.
/// commands.spawn((FfdLayer::new(squash), FfdLayerOf(prop)));
/// commands.spawn((FfdLayer { lattice: bulge, strength: 0.5 }, FfdLayerOf(prop)));
/// # }
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Component, Debug, Clone, PartialEq)]
pub struct FfdLayer {
    /// The lattice entity.
    #[entities]
    pub lattice: Entity,
    /// How much of the lattice's deformation the mesh takes: 0 none, 1 all of it, above 1
    /// more (X + s·(F(X) − X) extrapolates, as Blender's modifier strength does), negative
    /// the other way (as Blender's does too); NaN counts as 0 with
    /// [`Problem::NanStrength`](crate::Problem). A strength so large that the mesh's
    /// positions overflow f32 is refused with
    /// [`Problem::DeformFailed`](crate::Problem) and the mesh keeps its last shape.
    pub strength: f32,
}

impl FfdLayer {
    /// A layer of `lattice` at full strength.
    pub fn new(lattice: Entity) -> Self {
        Self {
            lattice,
            strength: 1.0,
        }
    }
}

/// The mesh (or scene root) a layer deforms.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component, Debug, Clone, PartialEq)]
#[relationship(relationship_target = FfdStack)]
pub struct FfdLayerOf(pub Entity);

/// A mesh's layers in evaluation order (kept by Bevy's relationships: reorder with
/// `insert_related` or `place`). Despawning the mesh despawns its layers.
#[derive(Component, Reflect, Debug, Default)]
#[reflect(Component, Debug)]
#[relationship_target(relationship = FfdLayerOf, linked_spawn)]
pub struct FfdStack(Vec<Entity>);

impl FfdStack {
    /// The layer entities, first evaluated first.
    pub fn layers(&self) -> &[Entity] {
        &self.0
    }
}

/// How a mesh's layers combine (on the mesh or scene root with the [`FfdStack`]).
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[reflect(Component, Debug, Clone, PartialEq, Default)]
pub enum FfdCompose {
    /// Each layer deforms the previous one's output, as Blender's modifier stack does:
    /// Y_k = Y_(k−1) + s_k·m_k·(F_k(Y_(k−1)) − Y_(k−1)), J = J_n ⋯ J_1.
    #[default]
    Sequential,
    /// Every layer deforms the rest shape and the displacements add up, in any order:
    /// X' = X + Σ s_k·m_k·(F_k(X) − X).
    Additive,
}

/// The lattice a layer reads, as a relationship (kept from [`FfdLayer::lattice`] by
/// [`link_layer`] and [`follow_layer_lattices`]), so that a lattice knows its layers
/// ([`LatticeLayers`]) without a scan of every layer.
#[derive(Component, Debug, PartialEq, Eq)]
#[relationship(relationship_target = LatticeLayers)]
pub(crate) struct LayerLattice(pub(crate) Entity);

/// The layers reading a lattice (on the lattice entity).
#[derive(Component, Debug, Default)]
#[relationship_target(relationship = LayerLattice)]
pub(crate) struct LatticeLayers(Vec<Entity>);

/// Links a layer to the lattice its `FfdLayer` names, when that entity exists (a layer
/// naming nothing gets `Problem::NotALattice` from the stack, not a relationship warning).
fn link(commands: &mut Commands, layer: Entity, lattice: Entity, exists: bool) {
    if exists && lattice != layer {
        commands.entity(layer).try_insert(LayerLattice(lattice));
    } else {
        commands.entity(layer).try_remove::<LayerLattice>();
    }
}

/// An `FfdLayer` inserted (or replaced): its link follows.
pub(crate) fn link_layer(
    event: On<Insert, FfdLayer>,
    mut commands: Commands,
    layers: Query<&FfdLayer>,
    entities: Query<()>,
) {
    if let Ok(layer) = layers.get(event.entity) {
        let exists = entities.contains(layer.lattice);
        link(&mut commands, event.entity, layer.lattice, exists);
    }
}

/// An `FfdLayer` removed: so is its link.
pub(crate) fn unlink_layer(event: On<Remove, FfdLayer>, mut commands: Commands) {
    commands.entity(event.entity).try_remove::<LayerLattice>();
}

/// `FfdSystems::Track`: a layer whose `FfdLayer::lattice` was changed in place follows
/// with its link (only changed layers are looked at).
pub(crate) fn follow_layer_lattices(
    mut commands: Commands,
    layers: Query<(Entity, &FfdLayer, Option<&LayerLattice>), Changed<FfdLayer>>,
    entities: Query<()>,
) {
    for (entity, layer, link_now) in &layers {
        if link_now.map(|l| l.0) != Some(layer.lattice) {
            link(
                &mut commands,
                entity,
                layer.lattice,
                entities.contains(layer.lattice),
            );
        }
    }
}

/// Despawning a lattice (or removing its `FfdLattice`) removes the layers naming it (found
/// through [`LatticeLayers`]; a layer whose lattice changed this frame is checked by name).
pub(crate) fn remove_layers_of_lattice(
    event: On<Remove, FfdLattice>,
    mut commands: Commands,
    lattices: Query<&LatticeLayers>,
    layers: Query<&FfdLayer>,
) {
    let Ok(of) = lattices.get(event.entity) else {
        return;
    };
    for entity in of.iter() {
        if layers.get(entity).is_ok_and(|l| l.lattice == event.entity) {
            commands.entity(entity).try_despawn();
        }
    }
}
