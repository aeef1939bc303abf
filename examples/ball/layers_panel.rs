//! The panel's "Layers" section: the ball's lattices in evaluation order (its own, its
//! `FfdTarget`, first), each layer's strength and on/off, moving a layer up, removing
//! it, how they combine, showing a layer's sphere mask on the ball and dragging it with
//! the gizmo, and adding the layer over the top of the ball (`demo::layers`).

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_egui::egui;
use bevy_ffd::prelude::*;
use bevy_ffd_examples::demo::DemoModel;
use bevy_ffd_examples::demo::layers::{AddTopLayer, MaskView, TopLattice};
use transform_gizmo_bevy::GizmoTarget;

/// What the section reads and writes.
#[derive(SystemParam)]
pub struct LayerParams<'w, 's> {
    models: Query<
        'w,
        's,
        (
            Entity,
            Option<&'static FfdStack>,
            Option<&'static FfdCompose>,
            Has<FfdTarget>,
        ),
        With<DemoModel>,
    >,
    layers: Query<
        'w,
        's,
        (
            &'static mut FfdLayer,
            Option<&'static Name>,
            Has<FfdMask>,
            Has<GizmoTarget>,
        ),
    >,
    tops: Query<'w, 's, (), With<TopLattice>>,
    view: ResMut<'w, MaskView>,
    add: MessageWriter<'w, AddTopLayer>,
    commands: Commands<'w, 's>,
}

/// The section.
pub fn layers_section(ui: &mut egui::Ui, p: &mut LayerParams) {
    ui.strong("Layers");
    let Ok((ball, stack, compose, has_target)) = p.models.single() else {
        return;
    };
    if has_target {
        ui.label("1. the ball's lattice (its FfdTarget: always first)");
    }
    let layers: Vec<Entity> = stack.map(|s| s.layers().to_vec()).unwrap_or_default();
    for (i, &entity) in layers.iter().enumerate() {
        let Ok((mut layer, name, masked, dragged)) = p.layers.get_mut(entity) else {
            continue;
        };
        let number = i + 1 + usize::from(has_target);
        let name = name.map_or("layer".to_string(), |n| n.as_str().to_string());
        ui.horizontal(|ui| {
            ui.label(format!("{number}. {name}"));
            let mut on = layer.strength > 0.0;
            if ui.checkbox(&mut on, "on").changed() {
                layer.strength = if on { 1.0 } else { 0.0 };
            }
            if i > 0 && ui.small_button("up").clicked() {
                p.commands
                    .entity(ball)
                    .insert_related::<FfdLayerOf>(i - 1, &[entity]);
            }
            if ui.small_button("remove").clicked() {
                // The lattice goes with it (and with the lattice, any layer naming it).
                p.commands.entity(layer.lattice).despawn();
                p.commands.entity(entity).despawn();
            }
        });
        let mut strength = layer.strength;
        ui.add(egui::Slider::new(&mut strength, 0.0..=1.0).text("strength"));
        if strength != layer.strength {
            layer.strength = strength;
        }
        if masked {
            let mut show = p.view.0 == Some(entity);
            if ui
                .checkbox(&mut show, "show its mask (orange: full)")
                .changed()
            {
                p.view.0 = show.then_some(entity);
            }
            let mut drag = dragged;
            if ui.checkbox(&mut drag, "drag its sphere mask").changed() {
                let mut e = p.commands.entity(entity);
                if drag {
                    e.insert(GizmoTarget::default());
                } else {
                    e.remove::<GizmoTarget>();
                }
            }
        }
    }
    if layers.len() + usize::from(has_target) > 1 {
        ui.horizontal(|ui| {
            let now = compose.copied().unwrap_or_default();
            let mut c = now;
            ui.radio_value(&mut c, FfdCompose::Sequential, "one after another");
            ui.radio_value(&mut c, FfdCompose::Additive, "added");
            if c != now {
                p.commands.entity(ball).insert(c);
            }
        });
    }
    if p.tops.is_empty() && ui.button("Add a layer over the top").clicked() {
        p.add.write(AddTopLayer);
    }
}
