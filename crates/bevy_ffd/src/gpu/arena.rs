//! The arena: every GPU mesh's lattices in four storage buffers that all GPU meshes
//! share, so that one bind group serves them all and meshes with the same mesh and
//! material batch (as bevy_hanabi keeps every effect in one `BufferTable`).
//!
//! Reads: what `upload.rs` packs (a mesh's [`GpuStack`] and its control bytes).
//! Writes: the four buffers' bytes (held here, the main world's one copy of them), then
//! once a frame the changed byte ranges, merged, into [`GpuUploads`] (the renderer's
//! buffers); a buffer asset's `data` only where the buffer is made (at first, and anew
//! where it grew: the renderer then makes a new buffer, and every material is prepared
//! again). The assets are for the render world alone (`RenderAssetUsages::RENDER_WORLD`),
//! so extraction moves those bytes out and the main world does not hold them twice.
//!
//! Layout (binding, WGSL type, one row):
//! - 100 `ffd_stacks: array<FfdStack>`: one row per GPU mesh, [`GPU_STACK_ROW_BYTES`]
//!   (48): layer count, additive, where the previous frame's net starts, and the rows of
//!   its layers. The mesh's `MeshTag` is its row; it keeps it while on the GPU path.
//! - 102 `ffd_layers: array<FfdLayer>`: one row per layer, [`GPU_LAYER_ROW_BYTES`]
//!   (352): the lattice (with its first control point's index), the mask, the strength.
//! - 101 `ffd_control: array<vec4<f32>>`: 16 bytes per control point; a mesh's range
//!   holds its layers' nets one after the other, then (with a motion-vector camera) the
//!   previous frame's. Ranges come in powers of two of vec4s, each size with its free list.
//! - 103 `ffd_painted: array<vec4<f32>>`: for a mesh with painted masks, 32 bytes per
//!   vertex (its layers' weights, layer k's in channel k % 4 of vec4 2i + k / 4 for vertex
//!   i), in ranges as the control points'; the stack row's fourth word is where the
//!   mesh's range starts, plus one (0: no painted mask, every weight 1).
//!
//! Rows freed by a mesh that leaves go to the free lists; no row moves while in use.

use bevy::prelude::*;
use bevy::render::render_resource::BufferUsages;
use bevy::render::storage::ShaderStorageBuffer;

use super::render::{GpuUploads, GpuWrite};
use super::{GPU_LAYER_ROW_BYTES, GPU_STACK_ROW_BYTES, GpuStack};

/// Writes closer than this many bytes are sent as one (fewer, larger queue writes).
const MERGE_GAP: usize = 1024;

/// One buffer of the arena: rows of `unit` bytes, handed out in runs of a power of two.
struct Region {
    unit: usize,
    /// What the GPU buffer holds (its whole size).
    data: Vec<u8>,
    /// Units handed out from the start so far (free or in use).
    end: u32,
    /// Free runs per size class (class c: 2^c units), by first unit.
    free: Vec<Vec<u32>>,
    /// Byte ranges written since the last flush.
    dirty: Vec<(usize, usize)>,
    /// `data` grew since the last flush: the buffer is made anew.
    grown: bool,
}

/// The size class of a run of `units`.
fn class(units: u32) -> usize {
    units.max(1).next_power_of_two().trailing_zeros() as usize
}

impl Region {
    fn new(unit: usize, units: usize) -> Self {
        Self {
            unit,
            data: vec![0; unit * units],
            end: 0,
            free: Vec::new(),
            dirty: Vec::new(),
            grown: true,
        }
    }

    /// A run of at least `units` (zeroed where it was used before).
    fn alloc(&mut self, units: u32) -> u32 {
        let c = class(units);
        if let Some(start) = self.free.get_mut(c).and_then(Vec::pop) {
            let run = self.range(start, 1 << c);
            self.data[run.clone()].fill(0);
            self.dirty.push((run.start, run.end));
            return start;
        }
        let start = self.end;
        self.end += 1 << c;
        let needed = self.end as usize * self.unit;
        if needed > self.data.len() {
            let len = needed.max(2 * self.data.len());
            self.data.resize(len, 0);
            self.grown = true;
        }
        start
    }

    /// The run `held` (first unit, units in use) made to hold `units`: kept where it is of
    /// the same size class, else given back and another taken; its first unit.
    fn resize(&mut self, held: &mut Option<(u32, u32)>, units: u32) -> u32 {
        let start = match *held {
            Some((start, used)) if class(used) == class(units) => start,
            other => {
                if let Some((start, used)) = other {
                    self.release(start, used);
                }
                self.alloc(units)
            }
        };
        *held = Some((start, units));
        start
    }

    /// Gives back the run of `units` at `start`.
    fn release(&mut self, start: u32, units: u32) {
        let c = class(units);
        if self.free.len() <= c {
            self.free.resize_with(c + 1, Vec::new);
        }
        self.free[c].push(start);
    }

    fn range(&self, start: u32, units: u32) -> std::ops::Range<usize> {
        let at = start as usize * self.unit;
        at..at + units as usize * self.unit
    }

    /// Writes `bytes` from unit `start` on (listed only where they differ).
    fn write(&mut self, start: u32, bytes: &[u8]) {
        self.write_at(start, 0, bytes);
    }

    /// Writes `bytes` at byte `offset` of unit `start` (listed only where they differ).
    fn write_at(&mut self, start: u32, offset: usize, bytes: &[u8]) {
        let at = start as usize * self.unit + offset;
        let held = &mut self.data[at..at + bytes.len()];
        if held != bytes {
            held.copy_from_slice(bytes);
            self.dirty.push((at, at + bytes.len()));
        }
    }

    /// The bytes from unit `start` on, to be written in place (listed as written).
    fn bytes_mut(&mut self, start: u32, len: usize) -> &mut [u8] {
        let at = start as usize * self.unit;
        self.dirty.push((at, at + len));
        &mut self.data[at..at + len]
    }

    fn bytes(&self, start: u32, len: usize) -> &[u8] {
        let at = start as usize * self.unit;
        &self.data[at..at + len]
    }

    /// Sends what changed: the whole buffer, as a new asset, where it grew (true);
    /// otherwise the written ranges, merged, into the buffer the renderer has.
    fn flush(
        &mut self,
        handle: &Handle<ShaderStorageBuffer>,
        buffers: &mut Assets<ShaderStorageBuffer>,
        uploads: &mut GpuUploads,
    ) -> bool {
        if std::mem::take(&mut self.grown) {
            self.dirty.clear();
            if let Some(buffer) = buffers.get_mut(handle) {
                buffer.data = Some(self.data.clone());
            }
            return true;
        }
        if self.dirty.is_empty() {
            return false;
        }
        self.dirty.sort_unstable();
        let mut runs: Vec<(usize, usize)> = Vec::new();
        for &(a, b) in &self.dirty {
            match runs.last_mut() {
                Some(last) if a <= last.1 + MERGE_GAP => last.1 = last.1.max(b),
                _ => runs.push((a, b)),
            }
        }
        self.dirty.clear();
        for (a, b) in runs {
            uploads.0.push(GpuWrite {
                buffer: handle.id(),
                size: self.data.len(),
                offset: a,
                bytes: self.data[a..b].to_vec(),
            });
        }
        false
    }
}

/// A GPU mesh's rows in the arena.
#[derive(Debug)]
pub(crate) struct Slot {
    /// Its row in `ffd_stacks`: its `MeshTag`.
    pub(crate) stack: u32,
    /// Its layers' rows in `ffd_layers`.
    layers: Vec<u32>,
    /// Its control range: first vec4, vec4s in use.
    control: Option<(u32, u32)>,
    /// Its painted weights' range, as `control`.
    painted: Option<(u32, u32)>,
}

/// Where in a stack row the painted range's start (plus one) is.
const PAINTED_WORD: usize = 12;

/// The four buffers' handles, as [`FfdExtension`](super::FfdExtension) binds them.
#[derive(Clone, Debug)]
pub(crate) struct ArenaBuffers {
    pub(crate) stacks: Handle<ShaderStorageBuffer>,
    pub(crate) layers: Handle<ShaderStorageBuffer>,
    pub(crate) control: Handle<ShaderStorageBuffer>,
    pub(crate) painted: Handle<ShaderStorageBuffer>,
}

/// Every GPU mesh's stack, layers and control points (see the module's docs).
#[derive(Resource)]
pub(crate) struct GpuArena {
    stacks: Region,
    layers: Region,
    control: Region,
    painted: Region,
    /// Made on first use (a renderer's plugins may still replace the asset collection
    /// while plugins are built).
    buffers: Option<ArenaBuffers>,
    /// A buffer was made anew in the last flush: every material is prepared again in
    /// this frame and the next (the renderer prepares materials and buffers in no set
    /// order, so a material prepared in the frame of a new buffer may bind the old one).
    rebind: u8,
}

impl Default for GpuArena {
    fn default() -> Self {
        Self {
            stacks: Region::new(GPU_STACK_ROW_BYTES, 64),
            layers: Region::new(GPU_LAYER_ROW_BYTES, 64),
            control: Region::new(16, 1024),
            painted: Region::new(16, 64),
            buffers: None,
            rebind: 0,
        }
    }
}

/// A storage buffer holding `bytes` that the renderer can also write into (`render.rs`),
/// for the render world alone: extraction takes its bytes out of the main world.
fn new_buffer(bytes: &[u8]) -> ShaderStorageBuffer {
    let mut buffer = ShaderStorageBuffer::new(bytes, bevy::asset::RenderAssetUsages::RENDER_WORLD);
    buffer.buffer_description.usage |= BufferUsages::COPY_DST;
    buffer
}

impl GpuArena {
    /// The buffers' handles (made on the first call).
    pub(crate) fn buffers(&mut self, assets: &mut Assets<ShaderStorageBuffer>) -> ArenaBuffers {
        if self.buffers.is_none() {
            self.buffers = Some(ArenaBuffers {
                stacks: assets.add(new_buffer(&self.stacks.data)),
                layers: assets.add(new_buffer(&self.layers.data)),
                control: assets.add(new_buffer(&self.control.data)),
                painted: assets.add(new_buffer(&self.painted.data)),
            });
            for region in [
                &mut self.stacks,
                &mut self.layers,
                &mut self.control,
                &mut self.painted,
            ] {
                (region.grown, region.dirty) = (false, Vec::new());
            }
        }
        self.buffers.clone().unwrap_or_else(|| unreachable!())
    }

    /// A new mesh's rows: a stack row with no layers (which deforms nothing).
    pub(crate) fn new_slot(&mut self) -> Slot {
        Slot {
            stack: self.stacks.alloc(1),
            layers: Vec::new(),
            control: None,
            painted: None,
        }
    }

    /// Gives back a mesh's rows.
    pub(crate) fn free(&mut self, slot: &Slot) {
        self.stacks.write(slot.stack, &[0; GPU_STACK_ROW_BYTES]);
        self.stacks.release(slot.stack, 1);
        for &row in &slot.layers {
            self.layers.release(row, 1);
        }
        if let Some((start, len)) = slot.control {
            self.control.release(start, len);
        }
        if let Some((start, len)) = slot.painted {
            self.painted.release(start, len);
        }
    }

    /// Writes the painted weights of `slot`'s mesh (two vec4 a vertex, see the module's
    /// docs), or with `None` gives back its range: the shaders then take every weight as
    /// 1. Its stack row says where they are.
    pub(crate) fn put_painted(&mut self, slot: &mut Slot, weights: Option<&[[f32; 4]]>) {
        let at = match weights {
            None => {
                if let Some((start, len)) = slot.painted.take() {
                    self.painted.release(start, len);
                }
                0
            }
            Some(w) => {
                let start = self.painted.resize(&mut slot.painted, w.len() as u32);
                self.painted.write(start, bytemuck::cast_slice(w));
                start + 1
            }
        };
        self.stacks
            .write_at(slot.stack, PAINTED_WORD, &at.to_le_bytes());
    }

    /// Writes `packed` into `slot`'s rows, with `control`, its control range's bytes
    /// (this frame's nets, then the previous frame's `previous` vec4s further on, or
    /// `previous` = 0), taking or giving back rows where its size changed.
    pub(crate) fn put(
        &mut self,
        slot: &mut Slot,
        packed: &GpuStack,
        control: &[u8],
        previous: u32,
    ) {
        let count = packed.layer_count().min(8);
        while slot.layers.len() > count {
            if let Some(row) = slot.layers.pop() {
                self.layers.release(row, 1);
            }
        }
        while slot.layers.len() < count {
            slot.layers.push(self.layers.alloc(1));
        }
        let start = self
            .control
            .resize(&mut slot.control, (control.len() / 16) as u32);
        let (mut head, layers) = packed.rows(&slot.layers, start, previous);
        let painted = slot.painted.map_or(0, |(start, _)| start + 1);
        head[PAINTED_WORD..PAINTED_WORD + 4].copy_from_slice(&painted.to_le_bytes());
        self.stacks.write(slot.stack, &head);
        for (row, bytes) in slot
            .layers
            .iter()
            .zip(layers.chunks_exact(GPU_LAYER_ROW_BYTES))
        {
            self.layers.write(*row, bytes);
        }
        self.control.write(start, control);
    }

    /// The bytes of `slot`'s control range, as last put.
    pub(crate) fn control(&self, slot: &Slot) -> Option<&[u8]> {
        let (start, len) = slot.control?;
        Some(self.control.bytes(start, 16 * len as usize))
    }

    /// The bytes of `slot`'s control range, to be written in place.
    pub(crate) fn control_mut(&mut self, slot: &Slot) -> Option<&mut [u8]> {
        let (start, len) = slot.control?;
        Some(self.control.bytes_mut(start, 16 * len as usize))
    }

    /// Sends this frame's writes (see [`Region::flush`]); true where every material must
    /// be prepared again in this frame (a buffer was made anew now or last frame).
    pub(crate) fn flush(
        &mut self,
        assets: &mut Assets<ShaderStorageBuffer>,
        uploads: &mut GpuUploads,
    ) -> bool {
        let buffers = self.buffers(assets);
        let mut grown = false;
        for (region, handle) in [
            (&mut self.stacks, &buffers.stacks),
            (&mut self.layers, &buffers.layers),
            (&mut self.control, &buffers.control),
            (&mut self.painted, &buffers.painted),
        ] {
            grown |= region.flush(handle, assets, uploads);
        }
        if grown {
            self.rebind = 2;
        }
        if self.rebind > 0 {
            self.rebind -= 1;
            return true;
        }
        false
    }

    /// Whether every material is to be prepared again in the next frame too.
    pub(crate) fn rebinding(&self) -> bool {
        self.rebind > 0
    }

    /// The bytes the buffer asset `buffer` is made with (what the GPU's buffer holds once
    /// this frame's writes are sent), if it is one of the arena's.
    #[cfg(feature = "testing")]
    pub(crate) fn bytes_of(&self, buffer: &Handle<ShaderStorageBuffer>) -> Option<&[u8]> {
        let b = self.buffers.as_ref()?;
        [
            (&b.stacks, &self.stacks),
            (&b.layers, &self.layers),
            (&b.control, &self.control),
            (&b.painted, &self.painted),
        ]
        .into_iter()
        .find(|(h, _)| *h == buffer)
        .map(|(_, region)| &region.data[..])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_are_reused_by_size_and_never_overlap() {
        let mut r = Region::new(16, 4);
        let a = r.alloc(3); // 4 units
        let b = r.alloc(1);
        let c = r.alloc(5); // 8 units: grows
        assert_eq!((a, b, c), (0, 4, 5));
        assert!(r.grown && r.data.len() >= 13 * 16);
        r.release(a, 3);
        assert_eq!(r.alloc(1), 13, "a run of 4 is not split");
        assert_eq!(r.alloc(4), 0, "a freed run of 4 is taken again");
    }

    #[test]
    fn only_written_bytes_are_sent_merged() {
        let mut r = Region::new(16, 1024);
        let mut assets = Assets::<ShaderStorageBuffer>::default();
        let handle = assets.add(new_buffer(&r.data));
        let mut uploads = GpuUploads::default();
        assert!(r.flush(&handle, &mut assets, &mut uploads), "new: whole");
        r.write(0, &[1; 16]);
        r.write(2, &[2; 16]); // within MERGE_GAP of the first
        r.write(10, &[0; 16]); // as it was: nothing
        r.write(900, &[3; 32]);
        assert!(!r.flush(&handle, &mut assets, &mut uploads));
        let writes: Vec<(usize, usize)> = uploads
            .0
            .iter()
            .map(|w| (w.offset, w.bytes.len()))
            .collect();
        assert_eq!(writes, [(0, 48), (900 * 16, 32)]);
        assert!(uploads.0.iter().all(|w| w.size == 1024 * 16));
        let first = assets.get(&handle).and_then(|b| b.data.clone()).unwrap();
        assert_eq!(
            first,
            vec![0; 1024 * 16],
            "the asset's bytes are not copied again"
        );
        // Grown: the whole buffer again, as the asset's bytes.
        r.alloc(2048);
        assert!(r.flush(&handle, &mut assets, &mut uploads));
        let held = assets.get(&handle).and_then(|b| b.data.clone()).unwrap();
        assert_eq!(held, r.data);
    }
}
