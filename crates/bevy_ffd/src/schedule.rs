//! When the plugin's systems run: the public sets every feature plugin schedules
//! against, and [`FfdReset`], the one event that reaches into all of them.
//!
//! See [`protocol`](crate::protocol) for what each set hands to the next.

use bevy::asset::AssetEventSystems;
use bevy::prelude::*;
use bevy::transform::TransformSystems;

/// The plugin's system sets, all in `PostUpdate`, chained in this order after transform
/// propagation (so after animation) and before `AssetEventSystems`, so that a control
/// point moved in `Update`, or by a clip, reshapes the mesh, its `Aabb`
/// (`VisibilitySystems::CalculateBounds`) and what is rendered in the same frame. See
/// [`protocol`](crate::protocol) for what each set hands to the next.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FfdSystems {
    /// Binds and unbinds meshes; gives each its own copy of its mesh asset.
    Track,
    /// Reads control-point transforms into the lattices, then keeps the volume of
    /// [`FfdKeepVolume`](crate::FfdKeepVolume) lattices.
    Sync,
    /// Places lattices and spawns or moves their control points (after `Sync`, so that a
    /// refit or a change of divisions carries this frame's moves along).
    Layout,
    /// Steps [`FfdSpring`](crate::FfdSpring)s and shows what the fixed steps of
    /// [`FfdSoftBody`](crate::FfdSoftBody)s left ([`FfdSoftSystems`]).
    Simulate,
    /// Rewrites the deformed meshes (skinning after-skinning meshes on the CPU first).
    Deform,
    /// Moves [`FfdSocket`](crate::FfdSocket)s onto their deformed lattices (and the
    /// `GlobalTransform`s below them, so that what they carry is drawn there this frame).
    Attach,
}

/// The steps inside [`FfdSystems::Sync`] and [`FfdSystems::Deform`], chained in this
/// order: what the feature plugins order their systems by (never by another module's
/// system), and games too.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FfdSteps {
    /// In `Sync`: control-point transforms read into the lattices.
    ReadPoints,
    /// In `Sync`: [`FfdKeepVolume`](crate::FfdKeepVolume) lattices corrected.
    KeepVolume,
    /// In `Deform`: which device deforms each mesh (the GPU path's switch).
    Route,
    /// In `Deform`: after-skinning meshes of the CPU path posed.
    Skin,
    /// In `Deform`: the meshes' masks evaluated.
    Mask,
    /// In `Deform`: the copies written (CPU path) and the buffers uploaded (GPU path).
    Write,
}

impl FfdSystems {
    /// Chains the sets in `PostUpdate` as documented on [`FfdSystems`] and [`FfdSteps`].
    /// Every plugin of the crate calls it, so that each works alone (configuring twice is
    /// harmless).
    pub(crate) fn configure(app: &mut App) {
        app.configure_sets(
            PostUpdate,
            (FfdSteps::ReadPoints, FfdSteps::KeepVolume)
                .chain()
                .in_set(Self::Sync),
        )
        .configure_sets(
            PostUpdate,
            (
                FfdSteps::Route,
                FfdSteps::Skin,
                FfdSteps::Mask,
                FfdSteps::Write,
            )
                .chain()
                .in_set(Self::Deform),
        );
        app.configure_sets(
            PostUpdate,
            (
                Self::Track,
                Self::Sync,
                Self::Layout,
                Self::Simulate,
                Self::Deform,
                Self::Attach,
            )
                .chain()
                .after(TransformSystems::Propagate)
                .before(AssetEventSystems),
        );
    }
}

/// The fixed steps of soft lattices ([`FfdSoftBody`](crate::FfdSoftBody)), chained in this
/// order in `FixedPostUpdate` (after avian's whole step, `PhysicsSystems::Last`, with
/// `FfdPhysicsPlugin`), so that a body is stepped once per physics step, the same number
/// of times whatever the frame rate. What they leave is shown in
/// [`FfdSystems::Simulate`].
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FfdSoftSystems {
    /// Contacts become hits on the bodies (`FfdPhysicsPlugin`; a game's own hits too).
    Hits,
    /// The bodies take their hits and advance one fixed step.
    Step,
    /// Points pushed out of the colliders they sank into (`FfdPhysicsPlugin`).
    KeepOut,
    /// The bodies' colliders follow their shapes (`FfdPhysicsPlugin`).
    Collider,
}

impl FfdSoftSystems {
    /// Chains the sets in `FixedPostUpdate` (configuring twice is harmless).
    pub(crate) fn configure(app: &mut App) {
        app.configure_sets(
            FixedPostUpdate,
            (Self::Hits, Self::Step, Self::KeepOut, Self::Collider).chain(),
        );
    }
}

/// Trigger on a lattice entity to put every control point back at its rest position
/// (respawning despawned ones); its meshes return exactly to their original shape.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ffd::FfdReset;
/// fn reset(mut commands: Commands, lattice: Entity) {
///     commands.trigger(FfdReset { entity: lattice });
/// }
/// ```
#[derive(EntityEvent, Clone, Copy, Debug)]
pub struct FfdReset {
    /// The lattice.
    pub entity: Entity,
}

/// Whether any of `changed` is true, every item looked at. Fed a query's change ticks
/// (`query.iter().map(|r| r.is_changed())`), Bevy's fold over dense tables lets the
/// compiler test many entities at a time, where a `Changed` filter (`Query::is_empty`,
/// `iter`) tests them one by one: this is how an idle frame asks "did anything change?"
/// (64,000 control points' weights: 6 µs on one core, against 38 µs through the filter).
pub(crate) fn any_changed(changed: impl Iterator<Item = bool>) -> bool {
    changed.fold(false, |any, c| any | c)
}
