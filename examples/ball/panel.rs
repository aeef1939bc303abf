//! The ball demo's egui panel: one function per section over one `SystemParam` bundle.
//! Sections only read and write ECS state or send messages; file actions go through
//! `demo::files::FileCommand`.

use bevy::diagnostic::{DiagnosticsStore, FrameTimeDiagnosticsPlugin};
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_egui::{EguiContexts, egui};
use bevy_ffd::prelude::*;
use bevy_ffd::{FfdInterpolation, FfdMeshState, FfdStats};
use bevy_ffd_examples::demo::files::FileCommand;
use bevy_ffd_examples::demo::presets::Preset;
use bevy_ffd_examples::demo::startup::Unattended;
use bevy_ffd_examples::demo::surface::SurfaceDrag;
use bevy_ffd_examples::demo::volume::VolumeReadout;
use bevy_ffd_examples::demo::{
    DemoCommand, DemoLattice, DemoModel, DemoState, History, PresetPlayer, Selected,
};

use crate::layers_panel::{LayerParams, layers_section};

/// Panel state that other systems react to (they watch it for changes).
#[derive(Resource)]
pub struct Panel {
    pub show_points: bool,
    pub wireframe: bool,
    /// The ball coloured by det(J).
    pub volume_view: bool,
    /// The ball deformed in the vertex shader (`FfdDeformOn::Gpu`).
    pub gpu: bool,
}

impl Default for Panel {
    fn default() -> Self {
        Self {
            show_points: true,
            wireframe: false,
            volume_view: false,
            gpu: false,
        }
    }
}

/// Panel inputs that only the panel reads. Kept apart from [`Panel`] because egui edits
/// them through `&mut` every frame, which would mark `Panel` changed every frame.
#[derive(Resource)]
pub struct PanelInputs {
    obj_path: String,
    pose_path: String,
    plot_axis: usize,
    /// The lattice's rotation, degrees about Y and X.
    yaw: f32,
    pitch: f32,
}

impl Default for PanelInputs {
    fn default() -> Self {
        Self {
            obj_path: "assets/ball.obj".into(),
            pose_path: "ffd_pose.pose.ron".into(),
            plot_axis: 0,
            yaw: 0.0,
            pitch: 0.0,
        }
    }
}

type DemoLatticeItem = (
    Entity,
    &'static mut FfdLattice,
    &'static FfdLatticeState,
    &'static mut Transform,
    Has<ShowFfdLattice>,
    Has<FfdKeepVolume>,
);

/// Everything the panel touches.
#[derive(SystemParam)]
pub struct PanelParams<'w, 's> {
    panel: ResMut<'w, Panel>,
    inputs: ResMut<'w, PanelInputs>,
    lattices: Query<'w, 's, DemoLatticeItem, With<DemoLattice>>,
    weights: Query<'w, 's, (Entity, &'static FfdWeight), With<Selected>>,
    models: Query<'w, 's, Option<&'static FfdMeshState>, With<DemoModel>>,
    player: ResMut<'w, PresetPlayer>,
    demo: MessageWriter<'w, DemoCommand>,
    files: MessageWriter<'w, FileCommand>,
    state: Res<'w, DemoState>,
    history: Res<'w, History>,
    stats: Res<'w, FfdStats>,
    surface: ResMut<'w, SurfaceDrag>,
    volume: Res<'w, VolumeReadout>,
    pins: Query<'w, 's, Entity, With<FfdPinned>>,
    diagnostics: Res<'w, DiagnosticsStore>,
    /// Present for `--screenshot` runs: pictures for documentation show no frame rate.
    unattended: Option<Res<'w, Unattended>>,
    commands: Commands<'w, 's>,
    layers: LayerParams<'w, 's>,
}

/// The panel on the left.
pub fn panel(mut contexts: EguiContexts, mut p: PanelParams) -> Result {
    let ctx = contexts.ctx_mut()?;
    egui::SidePanel::left("ffd")
        .default_width(330.0)
        .min_width(330.0)
        .show(ctx, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| sections(ui, &mut p));
        });
    Ok(())
}

/// The panel's sections, top to bottom (scrolled when the window is short).
fn sections(ui: &mut egui::Ui, p: &mut PanelParams) {
    ui.heading("Free-form deformation");
    ui.label(
        "Click a red point and drag its arrows, or Alt+drag the ball. R resets, Ctrl+Z undoes.",
    );
    ui.separator();
    lattice_section(ui, p);
    basis_section(ui, p);
    ui.separator();
    presets_section(ui, p);
    ui.separator();
    layers_section(ui, &mut p.layers);
    ui.separator();
    surface_section(ui, p);
    ui.separator();
    view_section(ui, p);
    history_section(ui, p);
    egui::CollapsingHeader::new("Files: OBJ and poses").show(ui, |ui| files_section(ui, p));
    ui.separator();
    plot_section(ui, p);
    ui.separator();
    stats_section(ui, p);
}

/// Divisions, the paper's figure, the lattice's rotation.
fn lattice_section(ui: &mut egui::Ui, p: &mut PanelParams) {
    let Ok((_, mut lattice, _, mut transform, _, _)) = p.lattices.single_mut() else {
        return;
    };
    ui.strong("Lattice");
    let mut d = lattice.divisions;
    for (axis, name) in ["l (s)", "m (t)", "n (u)"].iter().enumerate() {
        ui.add(egui::Slider::new(&mut d[axis], 1..=8).text(*name));
    }
    if d != lattice.divisions {
        lattice.divisions = d;
        for a in 0..3 {
            if let FfdBasis::BSpline { degree } = &mut lattice.bases[a] {
                *degree = (*degree).min(d[a]);
            }
        }
    }
    ui.horizontal(|ui| {
        ui.label("Rotate lattice");
        let inputs = &mut *p.inputs;
        let before = (inputs.yaw, inputs.pitch);
        ui.add(egui::DragValue::new(&mut inputs.yaw).suffix("° yaw"));
        ui.add(egui::DragValue::new(&mut inputs.pitch).suffix("° pitch"));
        if before != (inputs.yaw, inputs.pitch) {
            transform.rotation = Quat::from_euler(
                EulerRot::YXZ,
                inputs.yaw.to_radians(),
                inputs.pitch.to_radians(),
                0.0,
            );
        }
    });
}

/// The basis per axis, the NURBS weight of the selection, outside policy, strength.
fn basis_section(ui: &mut egui::Ui, p: &mut PanelParams) {
    let Ok((_, mut lattice, state, _, _, _)) = p.lattices.single_mut() else {
        return;
    };
    ui.strong("Basis per axis");
    for (a, name) in ["s", "t", "u"].iter().enumerate() {
        ui.horizontal(|ui| {
            ui.label(*name);
            // 0 Bernstein, 1 B-spline, 2 Blender's interpolation.
            let mut kind = match lattice.bases[a] {
                FfdBasis::Bernstein => 0,
                FfdBasis::BSpline { .. } => 1,
                FfdBasis::Blender(_) => 2,
            };
            ui.radio_value(&mut kind, 0, "Bernstein");
            ui.radio_value(&mut kind, 1, "B-spline");
            ui.radio_value(&mut kind, 2, "Blender");
            let mut b = match (kind, lattice.bases[a]) {
                (0, _) => FfdBasis::Bernstein,
                (1, FfdBasis::BSpline { degree }) => FfdBasis::BSpline { degree },
                (1, _) => FfdBasis::BSpline {
                    degree: lattice.divisions[a].min(3),
                },
                (_, FfdBasis::Blender(i)) => FfdBasis::Blender(i),
                _ => FfdBasis::Blender(FfdInterpolation::BSpline),
            };
            if let FfdBasis::Blender(i) = &mut b {
                egui::ComboBox::from_id_salt(("interpolation", a))
                    .selected_text(format!("{i:?}"))
                    .show_ui(ui, |ui| {
                        for k in [
                            FfdInterpolation::Linear,
                            FfdInterpolation::Cardinal,
                            FfdInterpolation::CatmullRom,
                            FfdInterpolation::BSpline,
                        ] {
                            ui.selectable_value(i, k, format!("{k:?}"));
                        }
                    });
            }
            if let FfdBasis::BSpline { degree } = &mut b {
                let max = lattice.divisions[a].min(5);
                ui.add(egui::Slider::new(degree, 1..=max).text("degree"));
            }
            if b != lattice.bases[a] {
                lattice.bases[a] = b;
            }
        });
    }
    // The weights in use, selected or not: a rational lattice says so.
    if let Some(w) = state.control_lattice().and_then(|l| l.weights()) {
        let (lo, hi) = w
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), w| (a.min(*w), b.max(*w)));
        let heavy = w.iter().filter(|x| **x != 1.0).count();
        ui.label(format!(
            "NURBS: {heavy} points weighted, weights {lo:.2} to {hi:.2} (rational)"
        ));
    }
    if let Some((_, first)) = p.weights.iter().next() {
        let mut v = first.0;
        let slider = egui::Slider::new(&mut v, 0.1..=5.0).logarithmic(true);
        ui.add(slider.text("NURBS weight (selected)"));
        if v != first.0 {
            // (`FfdWeight` is immutable: a new one is inserted.)
            for (e, _) in &p.weights {
                p.commands.entity(e).insert(FfdWeight(v));
            }
        }
    } else {
        ui.weak("Select a point to set its NURBS weight.");
    }
    ui.horizontal(|ui| {
        ui.label("Outside");
        let mut o = lattice.outside;
        ui.radio_value(&mut o, FfdOutside::FollowBoundary, "follow boundary");
        ui.radio_value(&mut o, FfdOutside::Unaffected, "unaffected");
        let falloff = FfdOutside::Falloff { distance: 0.5 };
        if ui
            .radio(matches!(o, FfdOutside::Falloff { .. }), "falloff")
            .clicked()
        {
            o = falloff;
        }
        if let FfdOutside::Falloff { distance } = &mut o {
            ui.add(egui::Slider::new(distance, 0.05..=3.0).text("distance"));
        }
        if o != lattice.outside {
            lattice.outside = o;
        }
    });
    let mut strength = lattice.strength;
    ui.add(egui::Slider::new(&mut strength, 0.0..=1.0).text("strength"));
    if strength != lattice.strength {
        lattice.strength = strength;
    }
}

/// Grabbing the surface, pins, keep volume, the volume readout and view.
fn surface_section(ui: &mut egui::Ui, p: &mut PanelParams) {
    let Ok((entity, _, _, _, _, kept)) = p.lattices.single() else {
        return;
    };
    ui.strong("Surface and volume");
    let mut mode = p.surface.mode;
    ui.checkbox(
        &mut mode,
        "surface mode: drag the ball itself (or hold Alt)",
    );
    if mode != p.surface.mode {
        p.surface.mode = mode;
    }
    // Pins matter in surface mode (Shift+click) or once some exist.
    let pins = p.pins.iter().count();
    if pins > 0 || p.surface.mode {
        ui.horizontal(|ui| {
            ui.label(format!("{pins} pinned (Shift+click a point)"));
            if pins > 0 && ui.button("Unpin all").clicked() {
                for e in &p.pins {
                    p.commands.entity(e).remove::<FfdPinned>();
                }
            }
        });
    }
    if let Some(e) = p.surface.last_error_px {
        ui.label(format!(
            "grab: {e:.2} px from the cursor (max {:.2} px over {} frames)",
            p.surface.max_error_px, p.surface.frames
        ));
    }
    ui.horizontal(|ui| {
        let mut keep = kept;
        ui.checkbox(&mut keep, "keep volume");
        if keep && !kept {
            p.commands.entity(entity).insert(FfdKeepVolume);
        } else if !keep && kept {
            p.commands.entity(entity).remove::<FfdKeepVolume>();
        }
        ui.label(format!("volume {:.1} % of rest", p.volume.percent()));
    });
    let mut view = p.panel.volume_view;
    // det J per vertex is written by the CPU path.
    ui.add_enabled(
        !p.panel.gpu,
        egui::Checkbox::new(
            &mut view,
            "volume view: det J (blue < 1 < red, black = fold)",
        ),
    );
    if view != p.panel.volume_view {
        p.panel.volume_view = view;
    }
    if p.models.iter().flatten().any(|s| s.is_folded()) {
        ui.colored_label(
            egui::Color32::LIGHT_RED,
            "The ball folded through itself (det J ≤ 0).",
        );
    }
}

fn presets_section(ui: &mut egui::Ui, p: &mut PanelParams) {
    ui.strong("Presets");
    ui.horizontal_wrapped(|ui| {
        for preset in Preset::ALL {
            if ui.button(preset.name()).clicked() {
                p.player.play(preset);
            }
        }
    });
}

/// What is drawn: the lattice, the control points, the wireframe.
fn view_section(ui: &mut egui::Ui, p: &mut PanelParams) {
    let Ok((entity, _, _, _, drawn, _)) = p.lattices.single() else {
        return;
    };
    ui.horizontal(|ui| {
        let mut draw = drawn;
        ui.checkbox(&mut draw, "lattice");
        if draw && !drawn {
            p.commands.entity(entity).insert(ShowFfdLattice::default());
        } else if !draw && drawn {
            p.commands.entity(entity).remove::<ShowFfdLattice>();
        }
        let mut show = p.panel.show_points;
        ui.checkbox(&mut show, "control points");
        if show != p.panel.show_points {
            p.panel.show_points = show;
        }
        let mut wire = p.panel.wireframe;
        ui.checkbox(&mut wire, "wireframe");
        if wire != p.panel.wireframe {
            p.panel.wireframe = wire;
        }
    });
    let mut gpu = p.panel.gpu;
    ui.checkbox(&mut gpu, "deform on the GPU (vertex shader)")
        .on_hover_text("FfdDeformOn::Gpu: only the control points are uploaded");
    if gpu != p.panel.gpu {
        p.panel.gpu = gpu;
        if gpu {
            p.panel.volume_view = false;
        }
    }
}

fn history_section(ui: &mut egui::Ui, p: &mut PanelParams) {
    ui.horizontal(|ui| {
        if ui.button("Reset (R)").clicked() {
            p.demo.write(DemoCommand::Reset);
        }
        let undo = egui::Button::new("Undo");
        if ui.add_enabled(p.history.undo_steps() > 0, undo).clicked() {
            p.demo.write(DemoCommand::Undo);
        }
        let redo = egui::Button::new("Redo");
        if ui.add_enabled(p.history.redo_steps() > 0, redo).clicked() {
            p.demo.write(DemoCommand::Redo);
        }
    });
}

/// Export and open OBJ files, save and load poses; the last message.
fn files_section(ui: &mut egui::Ui, p: &mut PanelParams) {
    let inputs = &mut *p.inputs;
    ui.horizontal(|ui| {
        if ui.button("Export OBJ").clicked() {
            p.files.write(FileCommand::Export("ffd_export.obj".into()));
        }
        ui.add(egui::TextEdit::singleline(&mut inputs.obj_path).desired_width(140.0));
        if ui.button("Open OBJ").clicked() {
            p.files
                .write(FileCommand::Open(inputs.obj_path.clone().into()));
        }
    });
    ui.horizontal(|ui| {
        ui.add(egui::TextEdit::singleline(&mut inputs.pose_path).desired_width(140.0));
        if ui.button("Save pose").clicked() {
            p.files
                .write(FileCommand::SavePose(inputs.pose_path.clone().into()));
        }
        if ui.button("Load pose").clicked() {
            p.files
                .write(FileCommand::LoadPose(inputs.pose_path.clone().into()));
        }
    });
    if let Some(m) = &p.state.message {
        ui.colored_label(egui::Color32::LIGHT_YELLOW, m);
    }
}

/// The basis functions of one axis, live.
fn plot_section(ui: &mut egui::Ui, p: &mut PanelParams) {
    let Ok((_, lattice, _, _, _, _)) = p.lattices.single() else {
        return;
    };
    ui.strong("Basis functions");
    ui.horizontal(|ui| {
        for (a, n) in ["s", "t", "u"].iter().enumerate() {
            ui.radio_value(&mut p.inputs.plot_axis, a, *n);
        }
    });
    let a = p.inputs.plot_axis;
    let basis: ffd_core::AxisBasis = lattice.bases[a].into();
    let div = lattice.divisions[a];
    let samples: Vec<(f64, Vec<f32>)> = (0..=120)
        .map(|k| {
            let s = k as f32 / 120.0;
            let mut v = vec![0.0; div as usize + 1];
            basis.evaluate(div, s, &mut v, None);
            (s as f64, v)
        })
        .collect();
    egui_plot::Plot::new("basis")
        .height(80.0)
        .allow_drag(false)
        .allow_zoom(false)
        .show(ui, |plot| {
            for i in 0..=div as usize {
                let pts: Vec<[f64; 2]> = samples.iter().map(|(s, v)| [*s, v[i] as f64]).collect();
                plot.line(egui_plot::Line::new(format!("B{i}"), pts));
            }
        });
}

/// Vertex and point counts, deformation time, frame rate.
fn stats_section(ui: &mut egui::Ui, p: &PanelParams) {
    let Ok((_, _, state, _, _, _)) = p.lattices.single() else {
        return;
    };
    let fps = p
        .diagnostics
        .get(&FrameTimeDiagnosticsPlugin::FPS)
        .and_then(|d| d.smoothed())
        .unwrap_or(0.0);
    let verts: usize = p.models.iter().flatten().map(|s| s.vertex_count()).sum();
    let points = state.control_lattice().map_or(0, |l| l.point_count());
    let counts = if p.panel.gpu {
        // The CPU's share is the control points' upload (`FfdCpuTime`), not per vertex.
        format!("{verts} vertices, {points} points, deformed on the GPU")
    } else {
        let deform = p.stats.deform_time.as_secs_f64() * 1e3;
        format!("{verts} vertices, {points} points, deform {deform:.2} ms")
    };
    if p.unattended.is_some() {
        ui.label(counts);
    } else {
        ui.label(format!("{counts}, {fps:.0} fps"));
    }
}
