//! What the demo does by itself at start-up: `--basis` (set once the lattice exists) and
//! `--screenshot` (render, save, exit), as small state machines tests can drive.

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_ffd::prelude::*;

use super::{DemoLattice, PresetPlayer, cli};

/// The demo's Bernstein lattice (the default, `--basis bernstein`): 4 × 4 × 4 points.
pub const BERNSTEIN_DIVISIONS: u32 = 3;
/// `--basis bspline`: the divisions of the cubic B-spline lattice (6 × 6 × 6 points).
pub const BSPLINE_DIVISIONS: u32 = 5;
/// `--basis nurbs`: the weight of the top layer of control points.
pub const NURBS_TOP_WEIGHT: f32 = 3.0;
/// Where `--basis` is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BasisStep {
    /// Nothing done yet.
    Start,
    /// Divisions and bases set; NURBS still waits for the control points to weight them.
    WaitingForPoints,
    /// Done.
    Done,
}

/// `--basis`: the basis to set once the lattice exists.
#[derive(Resource, Debug)]
pub struct StartBasis {
    /// The choice on the command line.
    pub basis: cli::BasisChoice,
    /// How far it got.
    pub step: BasisStep,
}

impl StartBasis {
    /// Starts setting `basis`.
    pub fn new(basis: cli::BasisChoice) -> Self {
        Self {
            basis,
            step: BasisStep::Start,
        }
    }
}

/// B-spline: a cubic lattice of 5 × 5 × 5 cells (6 × 6 × 6 points). NURBS: weight 3 on
/// the top layer of control points.
pub fn start_basis(
    mut start: ResMut<StartBasis>,
    mut lattices: Query<(&mut FfdLattice, &FfdLatticeState), With<DemoLattice>>,
    points: Query<(Entity, &FfdControlPoint)>,
    mut commands: Commands,
) {
    let Ok((mut lattice, state)) = lattices.single_mut() else {
        return;
    };
    if start.step == BasisStep::Start {
        if start.basis == cli::BasisChoice::BSpline {
            lattice.divisions = UVec3::splat(BSPLINE_DIVISIONS);
            lattice.bases = [FfdBasis::BSpline { degree: 3 }; 3];
        }
        start.step = if start.basis == cli::BasisChoice::Nurbs {
            BasisStep::WaitingForPoints
        } else {
            BasisStep::Done
        };
    }
    if start.step == BasisStep::WaitingForPoints && state.control_lattice().is_some() {
        let top = lattice.divisions.y;
        let mut any = false;
        for (e, p) in &points {
            if p.index.y == top {
                commands.entity(e).insert(FfdWeight(NURBS_TOP_WEIGHT));
                any = true;
            }
        }
        if any {
            start.step = BasisStep::Done;
        }
    }
}

/// `--screenshot`: render `frames` frames, save, exit.
#[derive(Resource, Debug)]
pub struct Unattended {
    /// Where the PNG goes.
    pub path: std::path::PathBuf,
    /// Frames to render before the shot.
    pub frames: u32,
    /// Frames rendered so far.
    pub frame: u32,
}

impl Unattended {
    /// A run that saves `path` after `frames` frames.
    pub fn new(path: std::path::PathBuf, frames: u32) -> Self {
        Self {
            path,
            frames,
            frame: 0,
        }
    }
}

/// Counts frames, takes the screenshot, and exits once it is written (1 if it never is).
pub fn unattended(
    mut u: ResMut<Unattended>,
    mut player: ResMut<PresetPlayer>,
    mut commands: Commands,
    mut exit: MessageWriter<AppExit>,
) {
    // Presets finish well before the shot however slow the renderer is.
    player.duration = 0.0;
    let u = &mut *u;
    shoot_and_exit(&u.path, u.frames, &mut u.frame, &mut commands, &mut exit);
}

/// One frame of an unattended run (the ball demo's and the other examples'): counts
/// `frame`, takes the screenshot to `path` at frame `frames`, and exits 15 frames later,
/// the capture being asynchronous (with 1 if it was never written).
pub fn shoot_and_exit(
    path: &std::path::Path,
    frames: u32,
    frame: &mut u32,
    commands: &mut Commands,
    exit: &mut MessageWriter<AppExit>,
) {
    *frame += 1;
    if *frame == frames {
        commands
            .spawn(Screenshot::primary_window())
            .observe(save_to_disk(std::path::PathBuf::from(path)));
    }
    if *frame == frames + 15 {
        if path.exists() {
            exit.write(AppExit::Success);
        } else {
            error!("the screenshot was not written to {}", path.display());
            exit.write(AppExit::from_code(1));
        }
    }
}

/// `--morph`: the weight the ball's one morph target is drawn at.
pub const MORPH_WEIGHT: f32 = 0.8;

/// A morph target that squashes `mesh` (positions scaled by (1.2, 0.7, 1.2) about the
/// origin, normals as that map takes them, tangents unchanged), as the offsets Bevy's
/// morph targets hold: Δ = A·X − X and Δn = normalize(A⁻ᵀ·n) − n. `None` for a mesh
/// without positions and normals, or one Bevy cannot give morph targets.
pub fn squash_morph(mesh: &Mesh) -> Option<bevy::mesh::morph::MorphTargetImage> {
    use bevy::mesh::VertexAttributeValues::Float32x3;
    use bevy::mesh::morph::{MorphAttributes, MorphTargetImage};
    let scale = Vec3::new(1.2, 0.7, 1.2);
    let (Some(Float32x3(positions)), Some(Float32x3(normals))) = (
        mesh.attribute(Mesh::ATTRIBUTE_POSITION),
        mesh.attribute(Mesh::ATTRIBUTE_NORMAL),
    ) else {
        return None;
    };
    let offsets: Vec<MorphAttributes> = positions
        .iter()
        .zip(normals)
        .map(|(p, n)| {
            let (p, n) = (Vec3::from(*p), Vec3::from(*n));
            MorphAttributes::new(p * scale - p, (n / scale).normalize_or(n) - n, Vec3::ZERO)
        })
        .collect();
    let usage = bevy::asset::RenderAssetUsages::default();
    MorphTargetImage::new([offsets.into_iter()].into_iter(), positions.len(), usage).ok()
}

/// `--morph`: gives the demo's model the [`squash_morph`] target at [`MORPH_WEIGHT`]
/// (before the plugin binds it, so its copy has the target too).
pub fn with_morph(
    mut commands: Commands,
    models: Query<(Entity, &Mesh3d), With<super::DemoModel>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut images: ResMut<Assets<Image>>,
) {
    for (entity, mesh) in &models {
        let Some(target) = meshes.get(&mesh.0).and_then(squash_morph) else {
            warn!("--morph: the model has no positions and normals to squash");
            continue;
        };
        let image = images.add(target.0);
        if let Some(mesh) = meshes.get_mut(&mesh.0) {
            mesh.set_morph_targets(image);
        }
        if let Ok(weights) = bevy::mesh::morph::MeshMorphWeights::new(vec![MORPH_WEIGHT]) {
            commands.entity(entity).insert(weights);
        }
    }
}
