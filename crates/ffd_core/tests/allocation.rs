//! What a `Binding` really keeps on the heap, measured by a counting global allocator (not
//! computed from its lengths): at most 48 bytes per point, and what `heap_bytes` reports.
//! One test in this binary, so no other test allocates meanwhile.
// A global allocator is an unsafe trait: this test is the one place outside the kernel
// that needs `unsafe`, each block forwarding to the system allocator.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicIsize, Ordering};

use ffd_core::{AxisBasis, Binding, Frame, Lattice};
use glam::{UVec3, Vec3};

mod support;

/// Counts the bytes currently allocated through it.
struct Counting;

static LIVE: AtomicIsize = AtomicIsize::new(0);

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as isize, Ordering::SeqCst);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as isize, Ordering::SeqCst);
        // SAFETY: `ptr` came from `alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_add(new_size as isize - layout.size() as isize, Ordering::SeqCst);
        // SAFETY: as for `alloc` and `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

#[test]
fn a_binding_keeps_at_most_48_bytes_per_point() {
    let points = support::cloud(100_000);
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    // Random order makes the B-spline binding sort by cell (the 4-byte order array).
    for bases in [[AxisBasis::Bernstein; 3], [AxisBasis::CUBIC_BSPLINE; 3]] {
        let lattice = Lattice::with_bases(f, UVec3::splat(7), bases).unwrap();
        // Warm up: the thread pool's own allocations are not the binding's.
        drop(Binding::new(&lattice, &points[..20_000]).unwrap());
        // Other threads may allocate or free meanwhile (rayon's deferred frees): retry,
        // and ask that one measurement is exactly `heap_bytes` and every one within 48 B.
        let mut exact = false;
        for _ in 0..5 {
            let before = LIVE.load(Ordering::SeqCst);
            let binding = Binding::new(&lattice, &points).unwrap();
            let kept = (LIVE.load(Ordering::SeqCst) - before) as usize;
            let per_point = kept as f64 / points.len() as f64;
            assert!(
                kept <= 48 * points.len(),
                "{bases:?}: {per_point:.1} bytes a point"
            );
            println!(
                "{bases:?}: {per_point:.2} bytes a point (heap_bytes {})",
                binding.heap_bytes()
            );
            exact |= kept == binding.heap_bytes();
            drop(binding);
            if exact {
                break;
            }
        }
        assert!(exact, "{bases:?}: heap_bytes is not what a binding keeps");
    }
}
