//! The SIMD layer: sixteen `f32`s (one per point of a chunk) and the few operations the
//! kernel needs, as AVX-512 (one register), AVX2 + FMA (two registers; the sums of eq. 3
//! with derivatives one register at a time) or plain arrays,
//! and the one place that picks between them.

use std::sync::atomic::{AtomicU8, Ordering};

use super::{LANES, Lane};

#[cfg(target_arch = "x86_64")]
mod x86;

/// The lanes of a chunk as the sums of eq. (3) see them: all sixteen (every [`Simd`]), or
/// one half at a time where a value of sixteen takes two registers ([`Simd::Halves`]).
pub(crate) trait SumLanes {
    /// One value per lane.
    type V: Copy;
    /// Vector registers one `V` takes.
    const REGISTERS_PER_VALUE: usize;
    /// Vector registers the instruction set has.
    const REGISTERS: usize;
    fn splat(x: f32) -> Self::V;
    /// This type's lanes of `x`.
    fn load(x: &Lane) -> Self::V;
    /// a·b + c, fused where the CPU can.
    fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// Per-lane indices into a [`Lane`] (0..16), ready for [`SumLanes::lookup`].
    type Index: Copy + 'static;
    /// `span + plus` as indices, from whole numbers held as `f32`s; each must be below
    /// [`LANES`].
    fn index(span: Self::V, plus: u32) -> Self::Index;
    /// `table[idx[l]]` in lane `l`: one entry of a row of sixteen per point, for chunks
    /// whose points lie in different cells along an axis.
    fn lookup(table: &Lane, idx: Self::Index) -> Self::V;

    /// How many sums of `coords` values (twice that with derivatives) can run side by
    /// side in registers, leaving four for operands: 1 to 4.
    #[inline(always)]
    fn interleaved_sums(coords: usize, derivs: bool) -> usize {
        let per_sum = Self::REGISTERS_PER_VALUE * coords * if derivs { 2 } else { 1 };
        ((Self::REGISTERS - 4) / per_sum).clamp(1, 4)
    }
}

/// Sixteen `f32`s, one per point of a chunk, and the handful of operations the kernel needs.
///
/// Three implementations: AVX-512, AVX2 + FMA, and plain arrays for other CPUs. The
/// kernel is written once, generic over this trait, and monomorphized for each.
pub(crate) trait Simd: SumLanes {
    /// How the sums of eq. (3) with derivatives see a chunk: whole ([`Whole`]) or as two
    /// halves, one after the other. AVX2 halves it: a value of sixteen lanes takes two
    /// of its sixteen registers, and a row's sums with their derivatives would not fit.
    type Halves: Halves<Self>;
    fn store(v: Self::V) -> Lane;
    fn add(a: Self::V, b: Self::V) -> Self::V;
    fn sub(a: Self::V, b: Self::V) -> Self::V;
    fn mul(a: Self::V, b: Self::V) -> Self::V;
    fn div(a: Self::V, b: Self::V) -> Self::V;
    fn clamp01(a: Self::V) -> Self::V;
    /// min(⌊a⌋, last): the knot span of a parameter scaled by the number of spans.
    fn span_floor(a: Self::V, last: f32) -> Self::V;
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

/// A chunk as two halves for the sums of eq. (3) ([`Simd::Halves`]).
pub(crate) trait Halves<S: SumLanes + ?Sized> {
    /// False where a chunk is summed whole (the types below are then unused).
    const SPLIT: bool;
    /// Lanes 0..8.
    type Lower: SumLanes;
    /// Lanes 8..16.
    type Upper: SumLanes<V = <Self::Lower as SumLanes>::V>;
    /// The chunk's value from its halves' values.
    fn join(lower: <Self::Lower as SumLanes>::V, upper: <Self::Lower as SumLanes>::V) -> S::V;
    /// A chunk's value as its halves' values, lower first.
    fn split(v: S::V) -> [<Self::Lower as SumLanes>::V; 2];
}

/// A chunk summed whole.
pub(crate) struct Whole;

impl<S: SumLanes> Halves<S> for Whole {
    const SPLIT: bool = false;
    type Lower = S;
    type Upper = S;
    #[inline(always)]
    fn join(lower: S::V, _: S::V) -> S::V {
        lower
    }
    #[inline(always)]
    fn split(v: S::V) -> [S::V; 2] {
        [v, v]
    }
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

impl SumLanes for Portable {
    type V = Lane;
    // Sixteen lanes are four SSE registers, of sixteen.
    const REGISTERS_PER_VALUE: usize = 4;
    const REGISTERS: usize = 16;
    #[inline(always)]
    fn splat(x: f32) -> Lane {
        [x; LANES]
    }
    #[inline(always)]
    fn load(x: &Lane) -> Lane {
        *x
    }
    #[inline(always)]
    fn fma(a: Lane, b: Lane, c: Lane) -> Lane {
        let ab = Self::mul(a, b);
        Self::add(ab, c)
    }
    type Index = [u32; LANES];
    #[inline(always)]
    fn index(span: Lane, plus: u32) -> [u32; LANES] {
        span.map(|x| x as u32 + plus)
    }
    #[inline(always)]
    fn lookup(table: &Lane, idx: [u32; LANES]) -> Lane {
        idx.map(|i| table[i as usize % LANES])
    }
}

impl Simd for Portable {
    type Halves = Whole;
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
    fn span_floor(a: Lane, last: f32) -> Lane {
        a.map(|x| x.floor().min(last))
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
    /// AVX2 + FMA: a chunk of sixteen points in two 8-lane registers.
    Avx2,
    /// AVX-512F: a chunk in one 16-lane register, 32 registers.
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
        if std::is_x86_feature_detected!("avx512f") && limit >= SimdLevel::Avx512 as u8 {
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
        // SAFETY: `simd_level` returns Avx512 only where the CPU has AVX2, FMA and
        // AVX-512F.
        SimdLevel::Avx512 => unsafe { x86::run_avx512(task) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `simd_level` returns Avx2 only where the CPU has AVX2 and FMA.
        SimdLevel::Avx2 => unsafe { x86::run_avx2(task) },
        _ => task.run::<Portable>(),
    }
}
