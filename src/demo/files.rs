//! The panel's file actions as messages, so that no file is touched inside a UI closure
//! and tests can drive them: export the deformed model as OBJ, open an OBJ, save and load
//! a lattice pose (`.pose.ron`).

use std::path::PathBuf;

use bevy::picking::mesh_picking::ray_cast::SimplifiedMesh;
use bevy::prelude::*;
use bevy_ffd::prelude::*;

use super::view::{FrameRequest, bounding_sphere};
use super::{DemoLattice, DemoModel, DemoState, obj};

/// A file action; the outcome goes to [`DemoState::message`].
#[derive(Message, Clone, Debug, PartialEq, Eq)]
pub enum FileCommand {
    /// Writes the deformed model to this OBJ file.
    Export(PathBuf),
    /// Replaces the model by this OBJ file.
    Open(PathBuf),
    /// Writes the lattice's pose to this `.pose.ron` file.
    SavePose(PathBuf),
    /// Puts the lattice in the pose saved in this file.
    LoadPose(PathBuf),
}

/// Carries out file commands.
pub fn run_file_commands(
    mut commands_in: MessageReader<FileCommand>,
    mut commands: Commands,
    models: Query<
        (
            Entity,
            &Mesh3d,
            Option<&obj::ObjSource>,
            Option<&SimplifiedMesh>,
            &GlobalTransform,
        ),
        With<DemoModel>,
    >,
    lattices: Query<(Entity, &FfdLatticeState, &FfdLattice), With<DemoLattice>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut state: ResMut<DemoState>,
    mut frame: ResMut<FrameRequest>,
) {
    for c in commands_in.read() {
        let message = match c {
            FileCommand::Export(path) => match models.single() {
                Ok((_, mesh3d, source, image, _)) => {
                    match (meshes.get(super::shown_mesh(mesh3d, image)), source) {
                        // Read from an OBJ file: written back with its own indexing.
                        (Some(m), Some(src)) => obj::export_like_source(m, src, path),
                        (Some(m), None) => obj::export(m, path),
                        (None, _) => Err("The model is not loaded yet.".into()),
                    }
                    .map(|p| format!("Exported to {}", p.display()))
                }
                Err(_) => Err("There is no model to export.".into()),
            },
            FileCommand::Open(path) => obj::load(path).and_then(|(m, src)| {
                let (e, _, _, _, to_world) = models
                    .single()
                    .map_err(|_| "There is no model.".to_string())?;
                // Show the model and the lattice that will be fitted to it.
                if let Some(bevy::mesh::VertexAttributeValues::Float32x3(p)) =
                    m.attribute(Mesh::ATTRIBUTE_POSITION)
                {
                    let padding = match lattices.single().map(|(_, _, l)| l.frame) {
                        Ok(FfdFrame::Fit { padding }) => padding,
                        _ => 0.0,
                    };
                    let (lo, hi) = p
                        .iter()
                        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                            (lo.min(Vec3::from(*p)), hi.max(Vec3::from(*p)))
                        });
                    let pad = (hi - lo).max_element() * padding.max(0.0);
                    frame.0 = Some(bounding_sphere(lo - pad, hi + pad, to_world));
                }
                commands.entity(e).insert((Mesh3d(meshes.add(m)), src));
                Ok(format!("Opened {}", path.display()))
            }),
            FileCommand::SavePose(path) => match lattices.single() {
                Ok((_, s, _)) => match s.control_lattice() {
                    Some(l) => std::fs::write(path, FfdPose::capture(l).to_ron())
                        .map(|()| format!("Saved the pose to {}", path.display()))
                        .map_err(|e| format!("cannot write {}: {e}", path.display())),
                    None => Err("The lattice is not laid out yet.".into()),
                },
                Err(_) => Err("There is no lattice.".into()),
            },
            FileCommand::LoadPose(path) => std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read {}: {e}", path.display()))
                .and_then(|text| {
                    FfdPose::from_ron(&text)
                        .map_err(|e| format!("{}: not a pose ({e})", path.display()))
                })
                .and_then(|pose| {
                    let (lattice, s, _) = lattices
                        .single()
                        .map_err(|_| "There is no lattice.".to_string())?;
                    let l = s
                        .control_lattice()
                        .ok_or("The lattice is not laid out yet.")?;
                    pose.positions(l).map_err(|e| e.to_string())?;
                    commands.trigger(FfdApplyPose {
                        entity: lattice,
                        pose,
                    });
                    Ok(format!("Loaded the pose from {}", path.display()))
                }),
        };
        state.message = Some(message.unwrap_or_else(|e| e));
    }
}
