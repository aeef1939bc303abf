//! The x86-64 implementations of [`Simd`]: AVX2 + FMA (a chunk in two 8-lane registers)
//! and AVX-512F (one 16-lane register), with the trampolines that compile the kernel for
//! each.
//!
//! Their methods are safe functions that execute AVX2 or AVX-512 instructions, which is
//! sound only on a CPU that has them. So the types are private to this module, and the
//! only code that ever runs with them is the trampolines below, which `dispatch` calls
//! after checking the CPU: nothing elsewhere can name them, let alone call them.

use core::arch::x86_64::*;

use super::{Halves, LANES, Lane, Simd, SumLanes, Whole, WithSimd};

/// AVX2 + FMA: lanes 0..8 in the first register, 8..16 in the second.
struct Avx2;

/// Applies an 8-lane intrinsic to both halves of each operand.
macro_rules! halves {
    ($f:ident $(::<$c:ident>)? ($($a:expr),*)) => {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { [$f $(::<$c>)? ($($a[0]),*), $f $(::<$c>)? ($($a[1]),*)] }
    };
}

impl SumLanes for Avx2 {
    type V = [__m256; 2];
    const REGISTERS_PER_VALUE: usize = 2;
    const REGISTERS: usize = 16;
    #[inline(always)]
    fn splat(x: f32) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        let v = unsafe { _mm256_set1_ps(x) };
        [v, v]
    }
    #[inline(always)]
    fn load(x: &Lane) -> Self::V {
        let p = x.as_ptr();
        // SAFETY: after CPU detection only (module docs); the pointers span whole Lanes.
        unsafe { [_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(8))] }
    }
    #[inline(always)]
    fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        halves!(_mm256_fmadd_ps(a, b, c))
    }
    type Index = [HalfIndex; 2];
    #[inline(always)]
    fn index(span: Self::V, plus: u32) -> Self::Index {
        [half_index(span[0], plus), half_index(span[1], plus)]
    }
    #[inline(always)]
    fn lookup(table: &Lane, idx: Self::Index) -> Self::V {
        [half_lookup(table, idx[0]), half_lookup(table, idx[1])]
    }
}

/// Eight lanes' indices into a row of sixteen: the index (its low three bits pick
/// within a register) and a mask of the lanes that read the upper register.
#[derive(Clone, Copy)]
struct HalfIndex(__m256i, __m256);

#[inline(always)]
fn half_index(span: __m256, plus: u32) -> HalfIndex {
    // SAFETY: see the module docs.
    unsafe {
        let i = _mm256_add_epi32(_mm256_cvttps_epi32(span), _mm256_set1_epi32(plus as i32));
        let upper = _mm256_cmpgt_epi32(i, _mm256_set1_epi32(7));
        HalfIndex(i, _mm256_castsi256_ps(upper))
    }
}

/// `table[idx[l]]` for eight lanes: both registers of the row permuted, then blended.
#[inline(always)]
fn half_lookup(table: &Lane, HalfIndex(i, upper): HalfIndex) -> __m256 {
    let p = table.as_ptr();
    // SAFETY: a Lane holds sixteen floats; see the module docs.
    unsafe {
        let lo = _mm256_permutevar8x32_ps(_mm256_loadu_ps(p), i);
        let hi = _mm256_permutevar8x32_ps(_mm256_loadu_ps(p.add(8)), i);
        _mm256_blendv_ps(lo, hi, upper)
    }
}

/// Half a chunk in one AVX2 register: lanes 0..8, or 8..16 if `UPPER`. The sums of
/// eq. (3) with derivatives run on each half in turn, with room for two rows at a time.
struct Avx2Half<const UPPER: bool>;

impl<const UPPER: bool> SumLanes for Avx2Half<UPPER> {
    type V = __m256;
    const REGISTERS_PER_VALUE: usize = 1;
    const REGISTERS: usize = 16;
    #[inline(always)]
    fn splat(x: f32) -> __m256 {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm256_set1_ps(x) }
    }
    #[inline(always)]
    fn load(x: &Lane) -> __m256 {
        // SAFETY: a Lane holds sixteen floats; this reads eight of them.
        unsafe { _mm256_loadu_ps(x.as_ptr().add(if UPPER { 8 } else { 0 })) }
    }
    #[inline(always)]
    fn fma(a: __m256, b: __m256, c: __m256) -> __m256 {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm256_fmadd_ps(a, b, c) }
    }
    type Index = HalfIndex;
    #[inline(always)]
    fn index(span: __m256, plus: u32) -> HalfIndex {
        half_index(span, plus)
    }
    #[inline(always)]
    fn lookup(table: &Lane, idx: HalfIndex) -> __m256 {
        half_lookup(table, idx)
    }
}

/// [`Avx2`]'s chunks as two [`Avx2Half`]s.
struct Avx2Halves;

impl Halves<Avx2> for Avx2Halves {
    const SPLIT: bool = true;
    type Lower = Avx2Half<false>;
    type Upper = Avx2Half<true>;
    #[inline(always)]
    fn join(lower: __m256, upper: __m256) -> [__m256; 2] {
        [lower, upper]
    }
    #[inline(always)]
    fn split(v: [__m256; 2]) -> [__m256; 2] {
        v
    }
}

impl Simd for Avx2 {
    type Halves = Avx2Halves;
    #[inline(always)]
    fn store(v: Self::V) -> Lane {
        let mut out = [0.0; LANES];
        let p = out.as_mut_ptr();
        // SAFETY: after CPU detection only (module docs); the pointers span whole Lanes.
        unsafe {
            _mm256_storeu_ps(p, v[0]);
            _mm256_storeu_ps(p.add(8), v[1]);
        }
        out
    }
    #[inline(always)]
    fn add(a: Self::V, b: Self::V) -> Self::V {
        halves!(_mm256_add_ps(a, b))
    }
    #[inline(always)]
    fn sub(a: Self::V, b: Self::V) -> Self::V {
        halves!(_mm256_sub_ps(a, b))
    }
    #[inline(always)]
    fn mul(a: Self::V, b: Self::V) -> Self::V {
        halves!(_mm256_mul_ps(a, b))
    }
    #[inline(always)]
    fn div(a: Self::V, b: Self::V) -> Self::V {
        halves!(_mm256_div_ps(a, b))
    }
    #[inline(always)]
    fn clamp01(a: Self::V) -> Self::V {
        // max then min, as f32::clamp does; a NaN input gives 0 here and NaN there,
        // but bindings hold no NaN.
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        let (zero, one) = unsafe { (_mm256_setzero_ps(), _mm256_set1_ps(1.0)) };
        let low = halves!(_mm256_max_ps(a, [zero; 2]));
        halves!(_mm256_min_ps(low, [one; 2]))
    }
    #[inline(always)]
    fn span_floor(a: Self::V, last: f32) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        let last = unsafe { _mm256_set1_ps(last) };
        let f = halves!(_mm256_floor_ps(a));
        halves!(_mm256_min_ps(f, [last; 2]))
    }
    #[inline(always)]
    fn sqrt(a: Self::V) -> Self::V {
        halves!(_mm256_sqrt_ps(a))
    }
    #[inline(always)]
    fn not_normalizable(len2: Self::V) -> Self::V {
        // !(len2 > MIN_POSITIVE && len2 < ∞), true for NaN too.
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        let (tiny, inf) = unsafe {
            (
                _mm256_set1_ps(f32::MIN_POSITIVE),
                _mm256_set1_ps(f32::INFINITY),
            )
        };
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        let ones = unsafe { _mm256_castsi256_ps(_mm256_set1_epi32(-1)) };
        let big = halves!(_mm256_cmp_ps::<_CMP_GT_OQ>(len2, [tiny; 2]));
        let finite = halves!(_mm256_cmp_ps::<_CMP_LT_OQ>(len2, [inf; 2]));
        let ok = halves!(_mm256_and_ps(big, finite));
        halves!(_mm256_xor_ps(ok, [ones; 2]))
    }
    #[inline(always)]
    fn select(mask: Self::V, if_true: Self::V, if_false: Self::V) -> Self::V {
        halves!(_mm256_blendv_ps(if_false, if_true, mask))
    }
    #[inline(always)]
    fn any_nonzero(a: Self::V) -> bool {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe {
            let z = _mm256_setzero_ps();
            let ne = _mm256_or_ps(
                _mm256_cmp_ps::<_CMP_NEQ_UQ>(a[0], z),
                _mm256_cmp_ps::<_CMP_NEQ_UQ>(a[1], z),
            );
            _mm256_movemask_ps(ne) != 0
        }
    }
    #[inline(always)]
    fn store_xyz(v: &[Self::V; 3], out: &mut [f32; 3 * LANES]) {
        let p = out.as_mut_ptr();
        // SAFETY: `out` holds 48 floats, two runs of 24.
        unsafe {
            interleave8([v[0][0], v[1][0], v[2][0]], p);
            interleave8([v[0][1], v[1][1], v[2][1]], p.add(24));
        }
    }
    #[inline(always)]
    fn load_xyz(src: &[f32; 3 * LANES]) -> [Self::V; 3] {
        let p = src.as_ptr();
        // SAFETY: `src` holds 48 floats, two runs of 24.
        let (lo, hi) = unsafe { (deinterleave8(p), deinterleave8(p.add(24))) };
        [[lo[0], hi[0]], [lo[1], hi[1]], [lo[2], hi[2]]]
    }
}

/// AVX-512F: the sixteen lanes in one register.
struct Avx512;

impl SumLanes for Avx512 {
    type V = __m512;
    const REGISTERS_PER_VALUE: usize = 1;
    const REGISTERS: usize = 32;
    #[inline(always)]
    fn splat(x: f32) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_set1_ps(x) }
    }
    #[inline(always)]
    fn load(x: &Lane) -> Self::V {
        // SAFETY: after CPU detection only (module docs); the pointers span whole Lanes.
        unsafe { _mm512_loadu_ps(x.as_ptr()) }
    }
    #[inline(always)]
    fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_fmadd_ps(a, b, c) }
    }
    type Index = __m512i;
    #[inline(always)]
    fn index(span: Self::V, plus: u32) -> __m512i {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_add_epi32(_mm512_cvttps_epi32(span), _mm512_set1_epi32(plus as i32)) }
    }
    #[inline(always)]
    fn lookup(table: &Lane, idx: __m512i) -> Self::V {
        // One permute across the whole register.
        // SAFETY: after CPU detection only (module docs); the pointers span whole Lanes.
        unsafe { _mm512_permutexvar_ps(idx, _mm512_loadu_ps(table.as_ptr())) }
    }
}

impl Simd for Avx512 {
    type Halves = Whole;
    #[inline(always)]
    fn store(v: Self::V) -> Lane {
        let mut out = [0.0; LANES];
        // SAFETY: after CPU detection only (module docs); the pointers span whole Lanes.
        unsafe { _mm512_storeu_ps(out.as_mut_ptr(), v) };
        out
    }
    #[inline(always)]
    fn add(a: Self::V, b: Self::V) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_add_ps(a, b) }
    }
    #[inline(always)]
    fn sub(a: Self::V, b: Self::V) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_sub_ps(a, b) }
    }
    #[inline(always)]
    fn mul(a: Self::V, b: Self::V) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_mul_ps(a, b) }
    }
    #[inline(always)]
    fn div(a: Self::V, b: Self::V) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_div_ps(a, b) }
    }
    #[inline(always)]
    fn clamp01(a: Self::V) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_min_ps(_mm512_max_ps(a, _mm512_setzero_ps()), _mm512_set1_ps(1.0)) }
    }
    #[inline(always)]
    fn span_floor(a: Self::V, last: f32) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe {
            let f = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(a);
            _mm512_min_ps(f, _mm512_set1_ps(last))
        }
    }
    #[inline(always)]
    fn sqrt(a: Self::V) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_sqrt_ps(a) }
    }
    #[inline(always)]
    fn not_normalizable(len2: Self::V) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe {
            let ok = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(len2, _mm512_set1_ps(f32::MIN_POSITIVE))
                & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(len2, _mm512_set1_ps(f32::INFINITY));
            // All-ones in the lanes that are not ok.
            _mm512_castsi512_ps(_mm512_maskz_set1_epi32(!ok, -1))
        }
    }
    #[inline(always)]
    fn select(mask: Self::V, if_true: Self::V, if_false: Self::V) -> Self::V {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe {
            let m = _mm512_castps_si512(mask);
            _mm512_mask_blend_ps(_mm512_test_epi32_mask(m, m), if_false, if_true)
        }
    }
    #[inline(always)]
    fn any_nonzero(a: Self::V) -> bool {
        // SAFETY: runs only under the trampolines, after CPU detection (module docs).
        unsafe { _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(a, _mm512_setzero_ps()) != 0 }
    }
    #[inline(always)]
    fn store_xyz(v: &[Self::V; 3], out: &mut [f32; 3 * LANES]) {
        let p = out.as_mut_ptr();
        // SAFETY: `out` holds 48 floats, two runs of 24.
        unsafe {
            let lo = [
                _mm512_castps512_ps256(v[0]),
                _mm512_castps512_ps256(v[1]),
                _mm512_castps512_ps256(v[2]),
            ];
            interleave8(lo, p);
            interleave8(
                [upper_half(v[0]), upper_half(v[1]), upper_half(v[2])],
                p.add(24),
            );
        }
    }
    #[inline(always)]
    fn load_xyz(src: &[f32; 3 * LANES]) -> [Self::V; 3] {
        let p = src.as_ptr();
        // SAFETY: `src` holds 48 floats, two runs of 24.
        unsafe {
            let (lo, hi) = (deinterleave8(p), deinterleave8(p.add(24)));
            [join(lo[0], hi[0]), join(lo[1], hi[1]), join(lo[2], hi[2])]
        }
    }
}

/// The register whose lanes 0..8 are `lo` and 8..16 are `hi`.
#[inline(always)]
unsafe fn join(lo: __m256, hi: __m256) -> __m512 {
    // SAFETY: runs only under the trampolines, after CPU detection (module docs).
    unsafe {
        _mm512_castpd_ps(_mm512_insertf64x4::<1>(
            _mm512_castps_pd(_mm512_castps256_ps512(lo)),
            _mm256_castps_pd(hi),
        ))
    }
}

/// Lanes 8..16 of `x`.
#[inline(always)]
unsafe fn upper_half(x: __m512) -> __m256 {
    // SAFETY: runs only under the trampolines, after CPU detection (module docs).
    unsafe { _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(x))) }
}

/// Eight (x, y, z) triples from SoA registers to 24 interleaved floats at `out`.
///
/// # Safety
/// AVX2; `out` valid for 24 writes.
#[inline(always)]
unsafe fn interleave8([x, y, z]: [__m256; 3], out: *mut f32) {
    // Output register r holds interleaved elements 8r..8r+8; element e is component
    // e % 3 of point e / 3. Permute each input so its points land on their slots,
    // then blend the three.
    // SAFETY: runs only under the trampolines, after CPU detection (module docs).
    unsafe {
        let o0 = _mm256_blend_ps::<0b0010_0100>(
            _mm256_blend_ps::<0b1001_0010>(
                perm8(x, [0, 0, 0, 1, 0, 0, 2, 0]),
                perm8(y, [0, 0, 0, 0, 1, 0, 0, 2]),
            ),
            perm8(z, [0, 0, 0, 0, 0, 1, 0, 0]),
        );
        let o1 = _mm256_blend_ps::<0b0010_0100>(
            _mm256_blend_ps::<0b1001_0010>(
                perm8(z, [2, 0, 0, 3, 0, 0, 4, 0]),
                perm8(x, [0, 3, 0, 0, 4, 0, 0, 5]),
            ),
            perm8(y, [0, 0, 3, 0, 0, 4, 0, 0]),
        );
        let o2 = _mm256_blend_ps::<0b0010_0100>(
            _mm256_blend_ps::<0b1001_0010>(
                perm8(y, [5, 0, 0, 6, 0, 0, 7, 0]),
                perm8(z, [0, 5, 0, 0, 6, 0, 0, 7]),
            ),
            perm8(x, [0, 0, 6, 0, 0, 7, 0, 0]),
        );
        _mm256_storeu_ps(out, o0);
        _mm256_storeu_ps(out.add(8), o1);
        _mm256_storeu_ps(out.add(16), o2);
    }
}

/// The inverse of [`interleave8`]: 24 interleaved floats at `src` into SoA registers.
///
/// # Safety
/// AVX2; `src` valid for 24 reads.
#[inline(always)]
unsafe fn deinterleave8(src: *const f32) -> [__m256; 3] {
    // Blend the slots of one component out of the three registers, then permute them
    // into order.
    // SAFETY: after CPU detection only (module docs); the pointers span whole Lanes.
    unsafe {
        let (r0, r1, r2) = (
            _mm256_loadu_ps(src),
            _mm256_loadu_ps(src.add(8)),
            _mm256_loadu_ps(src.add(16)),
        );
        // x sits at slots 0,3,6 of r0, 1,4,7 of r1, 2,5 of r2.
        let x = _mm256_blend_ps::<0b0010_0100>(_mm256_blend_ps::<0b1001_0010>(r0, r1), r2);
        // y: 1,4,7 of r0, 2,5 of r1, 0,3,6 of r2.
        let y = _mm256_blend_ps::<0b0100_1001>(_mm256_blend_ps::<0b0010_0100>(r0, r1), r2);
        // z: 2,5 of r0, 0,3,6 of r1, 1,4,7 of r2.
        let z = _mm256_blend_ps::<0b1001_0010>(_mm256_blend_ps::<0b0100_1001>(r0, r1), r2);
        [
            perm8(x, [0, 3, 6, 1, 4, 7, 2, 5]),
            perm8(y, [1, 4, 7, 2, 5, 0, 3, 6]),
            perm8(z, [2, 5, 0, 3, 6, 1, 4, 7]),
        ]
    }
}

/// Lane i of the result is lane `idx[i]` of `x`.
#[inline(always)]
fn perm8(x: __m256, idx: [i32; 8]) -> __m256 {
    // SAFETY: only reached from the implementations above, see the module docs.
    unsafe {
        let i = _mm256_setr_epi32(
            idx[0], idx[1], idx[2], idx[3], idx[4], idx[5], idx[6], idx[7],
        );
        _mm256_permutevar8x32_ps(x, i)
    }
}

/// [`WithSimd::run`] with [`Avx512`], compiled for AVX-512F (with AVX2 and FMA, which
/// the interleaving and the scalar tail use).
///
/// # Safety
/// The CPU must support AVX2, FMA and AVX-512F.
#[target_feature(enable = "avx2,fma,avx512f")]
pub(super) unsafe fn run_avx512<W: WithSimd>(task: W) -> W::Output {
    task.run::<Avx512>()
}

/// [`WithSimd::run`] with [`Avx2`], compiled for AVX2 + FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn run_avx2<W: WithSimd>(task: W) -> W::Output {
    task.run::<Avx2>()
}
