//! The render world's half of an upload: changed byte ranges written into the arena's
//! GPU buffers (`arena.rs`) where they are, so that neither a buffer nor a material's
//! bind group is made again when control points move.
//!
//! The main world keeps each buffer asset's `data` current without marking it changed
//! (which would make the renderer create a new buffer and need a new bind group), and
//! lists the writes in [`GpuUploads`]. Extraction copies the list into the render world,
//! where [`write_uploads`] queues them, after the assets are prepared and before the
//! frame is drawn. A buffer that grows goes the ordinary way: the asset is modified
//! (the renderer makes it anew with all its bytes) and the materials prepared again.

use bevy::asset::AssetId;
use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::renderer::RenderQueue;
use bevy::render::storage::{GpuShaderStorageBuffer, ShaderStorageBuffer};
use bevy::render::{Extract, ExtractSchedule, Render, RenderApp, RenderSystems};

/// One write into a storage buffer the renderer already has.
#[derive(Clone, Debug)]
pub(crate) struct GpuWrite {
    pub(crate) buffer: AssetId<ShaderStorageBuffer>,
    /// The size of the buffer it is meant for (a buffer made anew since, of another
    /// size, came with these bytes).
    pub(crate) size: usize,
    /// Where in the buffer `bytes` go.
    pub(crate) offset: usize,
    pub(crate) bytes: Vec<u8>,
}

/// This frame's writes into existing storage buffers (main world), or those still to
/// be made (render world: kept until the buffer exists), in the order they are made.
#[derive(Resource, Default)]
pub(crate) struct GpuUploads(pub(crate) Vec<GpuWrite>);

/// Writes waiting in the render world, in order.
#[derive(Resource, Default)]
struct Pending(Vec<GpuWrite>);

/// Adds the render-world systems (when there is a render world).
pub(crate) fn build(app: &mut App) {
    if let Some(render_app) = app.get_sub_app_mut(RenderApp) {
        render_app
            .init_resource::<Pending>()
            .add_systems(ExtractSchedule, extract_uploads)
            .add_systems(
                Render,
                write_uploads.in_set(RenderSystems::PrepareResources),
            );
    }
}

fn extract_uploads(main: Extract<Res<GpuUploads>>, mut pending: ResMut<Pending>) {
    if main.is_changed() {
        pending.0.extend(main.0.iter().cloned());
    }
}

/// Queues every pending write whose buffer exists with that size.
fn write_uploads(
    mut pending: ResMut<Pending>,
    buffers: Res<RenderAssets<GpuShaderStorageBuffer>>,
    queue: Res<RenderQueue>,
) {
    if pending.0.is_empty() {
        return;
    }
    pending.0.retain(|write| match buffers.get(write.buffer) {
        Some(gpu) if gpu.buffer.size() == write.size as u64 => {
            queue.write_buffer(&gpu.buffer, write.offset as u64, &write.bytes);
            false
        }
        // Not prepared yet: try again next frame.
        None => true,
        // Replaced by a buffer of another size, which came with its own data.
        Some(_) => false,
    });
}
