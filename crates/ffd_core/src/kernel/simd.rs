//! The SIMD layer: eight `f32`s in one register and the few operations the kernel needs,
//! as AVX2 + FMA intrinsics or plain arrays, and the one place that picks between them.

use std::sync::atomic::{AtomicU8, Ordering};

use super::{LANES, Lane};

/// Eight `f32`s in one register, and the handful of operations the kernel needs.
///
/// Two implementations: AVX2 + FMA intrinsics, and plain arrays for other CPUs. The
/// kernel is written once, generic over this trait, and monomorphized for each.
pub(crate) trait Simd {
    type V: Copy;
    fn splat(x: f32) -> Self::V;
    fn load(x: &Lane) -> Self::V;
    fn store(v: Self::V) -> Lane;
    fn add(a: Self::V, b: Self::V) -> Self::V;
    fn sub(a: Self::V, b: Self::V) -> Self::V;
    fn mul(a: Self::V, b: Self::V) -> Self::V;
    /// a·b + c, fused where the CPU can.
    fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    fn div(a: Self::V, b: Self::V) -> Self::V;
    fn clamp01(a: Self::V) -> Self::V;
    fn sqrt(a: Self::V) -> Self::V;
    /// All-ones in lanes where a squared length is too small or not finite to divide by.
    fn not_normalizable(len2: Self::V) -> Self::V;
    /// `if_true` where `mask` is set, else `if_false`.
    fn select(mask: Self::V, if_true: Self::V, if_false: Self::V) -> Self::V;
    /// True if any lane of `a` is not zero.
    fn any_nonzero(a: Self::V) -> bool;
    /// Eight (x, y, z) triples from SoA registers to interleaved memory.
    fn store_xyz(v: &[Self::V; 3], out: &mut [f32; 3 * LANES]);
    /// Eight interleaved (x, y, z) triples into SoA registers.
    fn load_xyz(src: &[f32; 3 * LANES]) -> [Self::V; 3];
}

/// Plain arrays: for CPUs without AVX2 + FMA. Multiply and add stay separate, since
/// `mul_add` without hardware FMA is a slow library call.
pub(crate) struct Portable;

macro_rules! lanewise {
    ($a:ident, $b:ident, $e:expr) => {{
        let mut out = [0.0; LANES];
        for l in 0..LANES {
            let ($a, $b) = ($a[l], $b[l]);
            out[l] = $e;
        }
        out
    }};
}

impl Simd for Portable {
    type V = Lane;
    #[inline(always)]
    fn splat(x: f32) -> Lane {
        [x; LANES]
    }
    #[inline(always)]
    fn load(x: &Lane) -> Lane {
        *x
    }
    #[inline(always)]
    fn store(v: Lane) -> Lane {
        v
    }
    #[inline(always)]
    fn add(a: Lane, b: Lane) -> Lane {
        lanewise!(a, b, a + b)
    }
    #[inline(always)]
    fn sub(a: Lane, b: Lane) -> Lane {
        lanewise!(a, b, a - b)
    }
    #[inline(always)]
    fn mul(a: Lane, b: Lane) -> Lane {
        lanewise!(a, b, a * b)
    }
    #[inline(always)]
    fn fma(a: Lane, b: Lane, c: Lane) -> Lane {
        let ab = Self::mul(a, b);
        Self::add(ab, c)
    }
    #[inline(always)]
    fn div(a: Lane, b: Lane) -> Lane {
        lanewise!(a, b, a / b)
    }
    #[inline(always)]
    fn clamp01(a: Lane) -> Lane {
        let mut out = a;
        for x in &mut out {
            *x = x.clamp(0.0, 1.0);
        }
        out
    }
    #[inline(always)]
    fn sqrt(a: Lane) -> Lane {
        let mut out = a;
        for x in &mut out {
            *x = x.sqrt();
        }
        out
    }
    #[inline(always)]
    fn not_normalizable(len2: Lane) -> Lane {
        let mut m = [0.0; LANES];
        for l in 0..LANES {
            let ok = len2[l] > f32::MIN_POSITIVE && len2[l] < f32::INFINITY;
            m[l] = if ok { 0.0 } else { f32::from_bits(u32::MAX) };
        }
        m
    }
    #[inline(always)]
    fn select(mask: Lane, if_true: Lane, if_false: Lane) -> Lane {
        let mut out = if_false;
        for l in 0..LANES {
            if mask[l].to_bits() != 0 {
                out[l] = if_true[l];
            }
        }
        out
    }
    #[inline(always)]
    fn any_nonzero(a: Lane) -> bool {
        a.iter().any(|x| *x != 0.0)
    }
    #[inline(always)]
    fn store_xyz(v: &[Lane; 3], out: &mut [f32; 3 * LANES]) {
        for l in 0..LANES {
            for c in 0..3 {
                out[3 * l + c] = v[c][l];
            }
        }
    }
    #[inline(always)]
    fn load_xyz(src: &[f32; 3 * LANES]) -> [Lane; 3] {
        let mut v = [[0.0; LANES]; 3];
        for l in 0..LANES {
            for c in 0..3 {
                v[c][l] = src[3 * l + c];
            }
        }
        v
    }
}

/// AVX2 + FMA.
///
/// Its methods are safe functions that execute AVX2 and FMA instructions, which is sound
/// only on a CPU that has them. So the type is private to this module, and the only code
/// that ever runs with it is [`dispatch`], after checking the CPU: nothing elsewhere can
/// name it, let alone call it.
#[cfg(target_arch = "x86_64")]
struct Avx2;

#[cfg(target_arch = "x86_64")]
impl Simd for Avx2 {
    type V = core::arch::x86_64::__m256;
    #[inline(always)]
    fn splat(x: f32) -> Self::V {
        // SAFETY (all methods): see the type's docs.
        unsafe { core::arch::x86_64::_mm256_set1_ps(x) }
    }
    #[inline(always)]
    fn load(x: &Lane) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_loadu_ps(x.as_ptr()) }
    }
    #[inline(always)]
    fn store(v: Self::V) -> Lane {
        let mut out = [0.0; LANES];
        unsafe { core::arch::x86_64::_mm256_storeu_ps(out.as_mut_ptr(), v) };
        out
    }
    #[inline(always)]
    fn add(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_add_ps(a, b) }
    }
    #[inline(always)]
    fn sub(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_sub_ps(a, b) }
    }
    #[inline(always)]
    fn mul(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_mul_ps(a, b) }
    }
    #[inline(always)]
    fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_fmadd_ps(a, b, c) }
    }
    #[inline(always)]
    fn div(a: Self::V, b: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_div_ps(a, b) }
    }
    #[inline(always)]
    fn clamp01(a: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        // max then min, as f32::clamp does; a NaN input gives 0 here and NaN there,
        // but bindings hold no NaN.
        unsafe { _mm256_min_ps(_mm256_max_ps(a, _mm256_setzero_ps()), _mm256_set1_ps(1.0)) }
    }
    #[inline(always)]
    fn sqrt(a: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_sqrt_ps(a) }
    }
    #[inline(always)]
    fn not_normalizable(len2: Self::V) -> Self::V {
        use core::arch::x86_64::*;
        unsafe {
            // !(len2 > MIN_POSITIVE && len2 < ∞), true for NaN too.
            let ok = _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GT_OQ>(len2, _mm256_set1_ps(f32::MIN_POSITIVE)),
                _mm256_cmp_ps::<_CMP_LT_OQ>(len2, _mm256_set1_ps(f32::INFINITY)),
            );
            _mm256_xor_ps(ok, _mm256_castsi256_ps(_mm256_set1_epi32(-1)))
        }
    }
    #[inline(always)]
    fn select(mask: Self::V, if_true: Self::V, if_false: Self::V) -> Self::V {
        unsafe { core::arch::x86_64::_mm256_blendv_ps(if_false, if_true, mask) }
    }
    #[inline(always)]
    fn any_nonzero(a: Self::V) -> bool {
        use core::arch::x86_64::*;
        unsafe { _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_NEQ_UQ>(a, _mm256_setzero_ps())) != 0 }
    }
    #[inline(always)]
    fn store_xyz(v: &[Self::V; 3], out: &mut [f32; 3 * LANES]) {
        use core::arch::x86_64::*;
        // Output register r holds interleaved elements 8r..8r+8; element e is component
        // e % 3 of point e / 3. Permute each input so its points land on their slots,
        // then blend the three.
        unsafe {
            let perm = perm8;
            let (x, y, z) = (v[0], v[1], v[2]);
            let o0 = _mm256_blend_ps::<0b0010_0100>(
                _mm256_blend_ps::<0b1001_0010>(
                    perm(x, [0, 0, 0, 1, 0, 0, 2, 0]),
                    perm(y, [0, 0, 0, 0, 1, 0, 0, 2]),
                ),
                perm(z, [0, 0, 0, 0, 0, 1, 0, 0]),
            );
            let o1 = _mm256_blend_ps::<0b0010_0100>(
                _mm256_blend_ps::<0b1001_0010>(
                    perm(z, [2, 0, 0, 3, 0, 0, 4, 0]),
                    perm(x, [0, 3, 0, 0, 4, 0, 0, 5]),
                ),
                perm(y, [0, 0, 3, 0, 0, 4, 0, 0]),
            );
            let o2 = _mm256_blend_ps::<0b0010_0100>(
                _mm256_blend_ps::<0b1001_0010>(
                    perm(y, [5, 0, 0, 6, 0, 0, 7, 0]),
                    perm(z, [0, 5, 0, 0, 6, 0, 0, 7]),
                ),
                perm(x, [0, 0, 6, 0, 0, 7, 0, 0]),
            );
            let p = out.as_mut_ptr();
            _mm256_storeu_ps(p, o0);
            _mm256_storeu_ps(p.add(8), o1);
            _mm256_storeu_ps(p.add(16), o2);
        }
    }
    #[inline(always)]
    fn load_xyz(src: &[f32; 3 * LANES]) -> [Self::V; 3] {
        use core::arch::x86_64::*;
        // The inverse of `store_xyz`: blend the slots of one component out of the three
        // registers, then permute them into order.
        unsafe {
            let p = src.as_ptr();
            let (r0, r1, r2) = (
                _mm256_loadu_ps(p),
                _mm256_loadu_ps(p.add(8)),
                _mm256_loadu_ps(p.add(16)),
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
}

/// Lane i of the result is lane `idx[i]` of `x`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn perm8(x: core::arch::x86_64::__m256, idx: [i32; 8]) -> core::arch::x86_64::__m256 {
    use core::arch::x86_64::*;
    // SAFETY: only reached from `Avx2`, see its docs.
    unsafe {
        let i = _mm256_setr_epi32(
            idx[0], idx[1], idx[2], idx[3], idx[4], idx[5], idx[6], idx[7],
        );
        _mm256_permutevar8x32_ps(x, i)
    }
}

/// Code generic over the SIMD layer, which [`dispatch`] runs with the best one this CPU
/// has. Implementations mark `run` `#[inline(always)]`, so that it is compiled inside
/// the AVX2 trampoline with that instruction set.
pub(crate) trait WithSimd {
    /// What the task returns.
    type Output;
    /// Runs the task with SIMD layer `S`.
    fn run<S: Simd>(self) -> Self::Output;
}

/// The instruction sets the batch kernel can run with, narrowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SimdLevel {
    /// Plain arrays (any CPU).
    Portable,
    /// AVX2 + FMA, eight lanes.
    Avx2,
    /// The AVX2 kernel compiled for AVX-512F/VL: eight lanes with 32 vector registers.
    Avx512,
}

/// The widest level [`dispatch`] may use, as a `SimdLevel` discriminant.
static LIMIT: AtomicU8 = AtomicU8::new(SimdLevel::Avx512 as u8);

/// Caps the instruction set of the batch kernel at `level` for the whole process (the
/// default is the best this CPU has), so that tests and benchmarks can run every path on
/// the same inputs. Results agree across levels to rounding (FMA versus separate
/// multiply and add).
pub fn set_simd_limit(level: SimdLevel) {
    LIMIT.store(level as u8, Ordering::Relaxed);
}

/// The level the batch kernel runs with now: the best this CPU has, within
/// [`set_simd_limit`].
pub fn simd_level() -> SimdLevel {
    let limit = LIMIT.load(Ordering::Relaxed);
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        let avx512 =
            std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512vl");
        if avx512 && limit >= SimdLevel::Avx512 as u8 {
            return SimdLevel::Avx512;
        }
        if limit >= SimdLevel::Avx2 as u8 {
            return SimdLevel::Avx2;
        }
    }
    let _ = limit;
    SimdLevel::Portable
}

/// Runs `task` with the best instruction set this CPU has (checked at run time, see
/// [`simd_level`]): the one place that chooses, for every kernel entry point.
#[inline]
pub(crate) fn dispatch<W: WithSimd>(task: W) -> W::Output {
    match simd_level() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `simd_level` returns Avx512 only where the CPU has AVX2, FMA,
        // AVX-512F and AVX-512VL.
        SimdLevel::Avx512 => unsafe { run_avx512(task) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `simd_level` returns Avx2 only where the CPU has AVX2 and FMA.
        SimdLevel::Avx2 => unsafe { run_avx2(task) },
        _ => task.run::<Portable>(),
    }
}

/// [`WithSimd::run`] with [`Avx2`], compiled for AVX-512VL as well: the same 8-lane code
/// with 32 vector registers instead of 16, so the sums of eq. (3) spill less.
///
/// # Safety
/// The CPU must support AVX2, FMA, AVX-512F and AVX-512VL.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
unsafe fn run_avx512<W: WithSimd>(task: W) -> W::Output {
    task.run::<Avx2>()
}

/// [`WithSimd::run`] with [`Avx2`], compiled for AVX2 + FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2<W: WithSimd>(task: W) -> W::Output {
    task.run::<Avx2>()
}
