//! The render world's half of an upload: new bytes written into the GPU buffers that
//! already exist, so that neither a buffer nor a material's bind group is made again
//! when control points move.
//!
//! The main world keeps each buffer asset's `data` current without marking it changed
//! (which would make the renderer create a new buffer and need a new bind group), and
//! lists the writes in [`GpuUploads`]. Extraction copies the list into the render world,
//! where [`write_uploads`] queues them, after the assets are prepared and before the
//! frame is drawn. A buffer whose size changes (new divisions) goes the ordinary way:
//! the asset is modified and its material prepared again.

use bevy::asset::AssetId;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::renderer::RenderQueue;
use bevy::render::storage::{GpuShaderStorageBuffer, ShaderStorageBuffer};
use bevy::render::{Extract, ExtractSchedule, Render, RenderApp, RenderSystems};

/// This frame's writes into existing storage buffers (main world), or those still to
/// be made (render world: kept until the buffer exists).
#[derive(Resource, Default)]
pub(crate) struct GpuUploads(pub(crate) Vec<(AssetId<ShaderStorageBuffer>, Vec<u8>)>);

/// Writes waiting in the render world, newest per buffer.
#[derive(Resource, Default)]
struct Pending(HashMap<AssetId<ShaderStorageBuffer>, Vec<u8>>);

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
        for (id, bytes) in &main.0 {
            pending.0.insert(*id, bytes.clone());
        }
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
    pending.0.retain(|id, bytes| match buffers.get(*id) {
        Some(gpu) if gpu.buffer.size() == bytes.len() as u64 => {
            queue.write_buffer(&gpu.buffer, 0, bytes);
            false
        }
        // Not prepared yet: try again next frame.
        None => true,
        // Replaced by a buffer of another size, which came with its own data.
        Some(_) => false,
    });
}
