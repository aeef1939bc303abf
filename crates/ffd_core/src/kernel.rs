//! The batch evaluator: eq. (3) for eight points at a time.
//!
//! Every quantity is a [`Lane`] of eight `f32`s, one per point, and every loop over lanes
//! is a fixed-length loop that the compiler turns into one SIMD instruction. The tensor
//! product of eq. (3) is contracted one axis at a time (k, then j, then i), so a 4×4×4
//! lattice costs 64 + 16 + 4 multiply-adds per component instead of 64 triple products.
//! All eight points of a chunk share the same B-spline cell (the binding sorts them so),
//! which lets each control point be broadcast to all lanes.

use glam::{Mat3, Vec3};

use crate::basis::{AxisBasis, MAX_BSPLINE_DEGREE, MAX_DIVISIONS};
use crate::lattice::{Lattice, OutsidePolicy};

/// Points evaluated together.
pub(crate) const LANES: usize = 8;
/// One value per point of a chunk.
pub(crate) type Lane = [f32; LANES];
const MAX_TERMS: usize = MAX_DIVISIONS as usize + 1;
const MAX_KNOTS: usize = (MAX_DIVISIONS + MAX_BSPLINE_DEGREE + 2) as usize;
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

/// AVX2 + FMA. Only instantiated inside functions compiled with
/// `#[target_feature(enable = "avx2,fma")]` and called after a runtime check, which is
/// what makes the intrinsic calls below sound.
#[cfg(target_arch = "x86_64")]
pub(crate) struct Avx2;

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

/// `[f(0), f(1), f(2)]`. Unlike `array::map`, always inlined, which matters: a SIMD value
/// passed through a non-inlined call leaves the AVX2 code path.
#[inline(always)]
pub(crate) fn arr3<T>(mut f: impl FnMut(usize) -> T) -> [T; 3] {
    [f(0), f(1), f(2)]
}

/// [`arr3`] for a 3×3 block.
#[inline(always)]
pub(crate) fn arr33<T>(mut f: impl FnMut(usize, usize) -> T) -> [[T; 3]; 3] {
    arr3(|a| arr3(|b| f(a, b)))
}

/// What one axis needs to evaluate its basis.
pub(crate) struct AxisPlan {
    basis: AxisBasis,
    divisions: u32,
    degree: usize,
    knots: [f32; MAX_KNOTS],
    /// C(n, i) and C(n−1, i) for the Bernstein basis of degree n.
    binomial: [f32; MAX_TERMS],
    binomial_lower: [f32; MAX_TERMS],
}

impl AxisPlan {
    fn new(basis: AxisBasis, divisions: u32) -> Self {
        let mut knots = [0.0; MAX_KNOTS];
        let count = (divisions + basis.degree(divisions) + 2) as usize;
        for (i, k) in knots.iter_mut().enumerate().take(count) {
            *k = basis.knot(divisions, i as u32);
        }
        let degree = basis.degree(divisions) as usize;
        // Computed in f64: C(64, 32) ≈ 1.8·10¹⁸ is exact enough there and fits an f32.
        let binom = |n: usize, i: usize| -> f32 {
            (0..i).fold(1.0f64, |c, r| c * (n - r) as f64 / (r + 1) as f64) as f32
        };
        let mut binomial = [0.0; MAX_TERMS];
        let mut binomial_lower = [0.0; MAX_TERMS];
        for i in 0..=degree {
            binomial[i] = binom(degree, i);
            if i < degree {
                binomial_lower[i] = binom(degree - 1, i);
            }
        }
        Self {
            basis,
            divisions,
            degree,
            knots,
            binomial,
            binomial_lower,
        }
    }

    #[inline(always)]
    pub(crate) fn cell(&self, s: f32) -> u32 {
        self.basis.cell(self.divisions, s)
    }
}

/// Basis values and derivatives along one axis for a chunk: entry `r` belongs to control
/// index `first + r`.
pub(crate) struct AxisLanes {
    first: usize,
    count: usize,
    val: [Lane; MAX_TERMS],
    der: [Lane; MAX_TERMS],
}

/// Reusable per-thread buffers (about 12 KiB, too big to rebuild per chunk).
pub(crate) struct Scratch {
    axes: [AxisLanes; 3],
    /// Powers t^i and (1−t)^i for the Bernstein basis.
    pow: [[Lane; MAX_TERMS]; 2],
}

impl Scratch {
    pub(crate) fn new() -> Box<Self> {
        let axis = || AxisLanes {
            first: 0,
            count: 0,
            val: [[0.0; LANES]; MAX_TERMS],
            der: [[0.0; LANES]; MAX_TERMS],
        };
        Box::new(Self {
            axes: [axis(), axis(), axis()],
            pow: [[[0.0; LANES]; MAX_TERMS]; 2],
        })
    }
}

/// A lattice flattened for evaluation: the control net as displacements from the rest
/// grid (non-rational) or as homogeneous points (w·P, w) (NURBS).
pub(crate) struct Plan {
    axes: [AxisPlan; 3],
    /// Flat index of control point (i, j, k) is i·stride_i + j·stride_j + k.
    stride_i: usize,
    stride_j: usize,
    /// P_ijk − rest_ijk. Σ B·P_rest = X exactly (linear precision), so
    /// X_ffd = X + Σ B·(P − P_rest): an undeformed lattice moves nothing, bit for bit.
    displacements: Vec<[f32; 3]>,
    /// (w·P, w) for rational lattices, empty otherwise.
    homogeneous: Vec<[f32; 4]>,
    axes_matrix: Mat3,
    gradients: Mat3,
    outside: OutsidePolicy,
    /// Local coordinates this far outside [0, 1] still count as inside
    /// ([`Frame::inside_tolerance`](crate::Frame::inside_tolerance)).
    inside_tolerance: f32,
}

/// Positions and Jacobian columns of a chunk.
pub(crate) struct ChunkResult<S: Simd> {
    pub(crate) pos: [S::V; 3],
    /// Columns of J = dX_ffd/dX (only computed when derivatives were asked for).
    pub(crate) jac: [[S::V; 3]; 3],
}

impl Plan {
    pub(crate) fn new(lattice: &Lattice) -> Self {
        let d = lattice.divisions();
        let bases = lattice.bases();
        let (m1, n1) = (d.y as usize + 1, d.z as usize + 1);
        let points = lattice.points();
        let rest = lattice.rest_points();
        // Equal weights cancel in Σ w·B·P / Σ w·B, so such a lattice takes the
        // non-rational path and gives exactly the non-rational result.
        let weights = lattice.weights().filter(|w| w.iter().any(|&x| x != w[0]));
        let (displacements, homogeneous) = match weights {
            None => (
                points
                    .iter()
                    .zip(rest)
                    .map(|(p, r)| (*p - *r).to_array())
                    .collect(),
                Vec::new(),
            ),
            Some(w) => {
                // Only ratios matter: divide by the largest weight so w·P cannot overflow
                // and tiny weights (1e-39) are not subnormal.
                let max = w.iter().fold(0.0f32, |m, w| m.max(*w));
                (
                    Vec::new(),
                    points
                        .iter()
                        .zip(w)
                        .map(|(p, w)| {
                            let w = w / max;
                            [p.x * w, p.y * w, p.z * w, w]
                        })
                        .collect(),
                )
            }
        };
        let frame = lattice.frame();
        Self {
            axes: [
                AxisPlan::new(bases[0], d.x),
                AxisPlan::new(bases[1], d.y),
                AxisPlan::new(bases[2], d.z),
            ],
            stride_i: m1 * n1,
            stride_j: n1,
            displacements,
            homogeneous,
            axes_matrix: frame.axes(),
            gradients: frame.inverse_axes(),
            outside: lattice.outside_policy(),
            inside_tolerance: lattice.frame().inside_tolerance(),
        }
    }

    #[inline]
    pub(crate) fn axes(&self) -> &[AxisPlan; 3] {
        &self.axes
    }

    #[inline]
    pub(crate) fn is_rational(&self) -> bool {
        !self.homogeneous.is_empty()
    }

    /// Evaluates eq. (3) for one chunk whose points all lie in B-spline cell `cell`.
    /// `stu` are the raw local coordinates (eq. 1), `x` the rest positions.
    #[inline(always)]
    pub(crate) fn evaluate<S: Simd, const D: bool>(
        &self,
        scratch: &mut Scratch,
        cell: [u32; 3],
        stu: &[Lane; 3],
        x: &[Lane; 3],
    ) -> ChunkResult<S> {
        // Points outside [0,1]³ are evaluated at the nearest parameter on the boundary.
        let stu_v = arr3(|a| S::load(&stu[a]));
        let c = arr3(|a| S::clamp01(stu_v[a]));
        let off_v = arr3(|a| S::sub(stu_v[a], c[a]));
        let any_outside =
            S::any_nonzero(off_v[0]) || S::any_nonzero(off_v[1]) || S::any_nonzero(off_v[2]);
        let offset = if any_outside {
            arr3(|a| S::store(off_v[a]))
        } else {
            [[0.0; LANES]; 3]
        };
        for a in 0..3 {
            let c = S::store(c[a]);
            eval_axis::<S, D>(
                &self.axes[a],
                cell[a],
                &c,
                &mut scratch.pow,
                &mut scratch.axes[a],
            );
        }

        // Eq. (3), then the columns M_a = ∂(X_ffd − X)/∂a for a = s, t, u.
        let zero = S::splat(0.0);
        let mut pos;
        let mut m = [[zero; 3]; 3];
        if self.is_rational() {
            let sums = if D {
                contract::<S, 4, D, 2>(&scratch.axes, &self.homogeneous, self.strides())
            } else {
                contract::<S, 4, D, 3>(&scratch.axes, &self.homogeneous, self.strides())
            };
            // Rational eq. (3): X = Σ w·B·P / Σ w·B.
            let inv_w = S::div(S::splat(1.0), sums.v[3]);
            let f = arr3(|r| S::mul(sums.v[r], inv_w));
            pos = f;
            if any_outside {
                // Points outside keep their offset from the boundary: X' = F(c) + A·(stu − c).
                for (a, off) in offset.iter().enumerate() {
                    let col = self.axes_matrix.col(a);
                    let off = S::load(off);
                    for r in 0..3 {
                        pos[r] = S::fma(S::splat(col[r]), off, pos[r]);
                    }
                }
            }
            if D {
                for (a, ds) in sums.d.iter().enumerate() {
                    let col = self.axes_matrix.col(a);
                    for r in 0..3 {
                        // Quotient rule: ∂F/∂a = (∂N/∂a − F·∂W/∂a) / W, minus the rest map's A.
                        let df = S::mul(S::sub(ds[r], S::mul(f[r], ds[3])), inv_w);
                        m[a][r] = S::sub(df, S::splat(col[r]));
                    }
                }
            }
        } else {
            let sums = if D {
                contract::<S, 3, D, 2>(&scratch.axes, &self.displacements, self.strides())
            } else {
                contract::<S, 3, D, 4>(&scratch.axes, &self.displacements, self.strides())
            };
            // X_ffd = X + Σ B·(P − P_rest); outside, the boundary point's displacement.
            pos = arr3(|r| S::add(S::load(&x[r]), sums.v[r]));
            if D {
                m = sums.d;
            }
        }

        let unaffected = self.outside == OutsidePolicy::Unaffected;
        if any_outside {
            // Per-lane fix-ups, rare enough to do on arrays.
            let mut p = arr3(|r| S::store(pos[r]));
            let mut mm = arr33(|a, r| S::store(m[a][r]));
            for l in 0..LANES {
                let out = offset.iter().any(|o| o[l].abs() > self.inside_tolerance);
                for a in 0..3 {
                    // A clamped axis does not vary with X, so its column drops out; within
                    // the inside tolerance the point is on the (closed) box and keeps it.
                    if offset[a][l].abs() > self.inside_tolerance || (unaffected && out) {
                        for r in 0..3 {
                            mm[a][r][l] = 0.0;
                        }
                    }
                }
                if unaffected && out {
                    for r in 0..3 {
                        p[r][l] = x[r][l];
                    }
                }
            }
            pos = arr3(|r| S::load(&p[r]));
            m = arr33(|a, r| S::load(&mm[a][r]));
        }
        let mut jac = [[zero; 3]; 3];
        if D {
            // J = I + Σ_a M_a ⊗ ∇a, with ∇s = (T×U)/((T×U)·S) etc. (rows of the inverse frame).
            for (col, jc) in jac.iter_mut().enumerate() {
                for r in 0..3 {
                    let mut v = S::splat(if r == col { 1.0 } else { 0.0 });
                    for (a, ma) in m.iter().enumerate() {
                        v = S::fma(ma[r], S::splat(self.gradients.row(a)[col]), v);
                    }
                    jc[r] = v;
                }
            }
        }
        ChunkResult { pos, jac }
    }

    /// The weight B_i(s)·B_j(t)·B_k(u) of control point `ijk` for one chunk (eq. 3's
    /// coefficient of P_ijk), zero where the point lies outside its support or is left
    /// alone by [`OutsidePolicy::Unaffected`].
    #[inline(always)]
    pub(crate) fn weight<S: Simd>(
        &self,
        scratch: &mut Scratch,
        cell: [u32; 3],
        stu: &[Lane; 3],
        ijk: [usize; 3],
    ) -> S::V {
        let mut w = S::splat(1.0);
        let mut any_outside = false;
        let mut offset = [[0.0; LANES]; 3];
        for a in 0..3 {
            let s = S::load(&stu[a]);
            let c = S::clamp01(s);
            let off = S::sub(s, c);
            if S::any_nonzero(off) {
                any_outside = true;
                offset[a] = S::store(off);
            }
            let c = S::store(c);
            let axis = &mut scratch.axes[a];
            eval_axis::<S, false>(&self.axes[a], cell[a], &c, &mut scratch.pow, axis);
            let Some(r) = ijk[a].checked_sub(axis.first).filter(|r| *r < axis.count) else {
                return S::splat(0.0);
            };
            w = S::mul(w, S::load(&axis.val[r]));
        }
        if any_outside && self.outside == OutsidePolicy::Unaffected {
            let mut wl = S::store(w);
            for l in 0..LANES {
                if offset.iter().any(|o| o[l].abs() > self.inside_tolerance) {
                    wl[l] = 0.0;
                }
            }
            w = S::load(&wl);
        }
        w
    }

    /// True if control point `ijk` can influence B-spline cell `cell` (its support is
    /// the cells i−p..=i on each axis).
    #[inline]
    pub(crate) fn influences(&self, cell: [u32; 3], ijk: [usize; 3]) -> bool {
        (0..3).all(|a| {
            let p = self.axes[a].degree;
            let c = cell[a] as usize;
            c <= ijk[a] && ijk[a] <= c + p
        })
    }

    #[inline(always)]
    fn strides(&self) -> [usize; 2] {
        [self.stride_i, self.stride_j]
    }
}

/// Basis values (and derivatives, if `D`) along one axis at the clamped parameters `s`.
#[inline(always)]
fn eval_axis<S: Simd, const D: bool>(
    plan: &AxisPlan,
    cell: u32,
    s: &Lane,
    pow: &mut [[Lane; MAX_TERMS]; 2],
    out: &mut AxisLanes,
) {
    let p = plan.degree;
    out.count = p + 1;
    match plan.basis {
        AxisBasis::Bernstein => {
            out.first = 0;
            // Low degrees (the common case) keep every power in registers.
            match p {
                1 => bernstein_fixed::<S, D, 2>(plan, s, &mut out.val, &mut out.der),
                2 => bernstein_fixed::<S, D, 3>(plan, s, &mut out.val, &mut out.der),
                3 => bernstein_fixed::<S, D, 4>(plan, s, &mut out.val, &mut out.der),
                4 => bernstein_fixed::<S, D, 5>(plan, s, &mut out.val, &mut out.der),
                5 => bernstein_fixed::<S, D, 6>(plan, s, &mut out.val, &mut out.der),
                _ => bernstein_lanes::<S, D>(plan, s, pow, &mut out.val, &mut out.der),
            }
        }
        AxisBasis::BSpline { .. } => {
            out.first = cell as usize;
            bspline_lanes::<S, D>(
                p,
                cell as usize + p,
                &plan.knots,
                s,
                &mut out.val,
                &mut out.der,
            );
        }
    }
}

/// B_i^n(t) = C(n, i) t^i (1−t)^(n−i) for eight points at a time, and, if `D`,
/// B_i^n'(t) = n·(B_(i−1)^(n−1)(t) − B_i^(n−1)(t)).
///
/// The products of powers have no cancellation, so this is as accurate as the
/// de Casteljau triangle of [`crate::basis::bernstein_all`] (relative error ~n·ε), and its
/// terms are independent, which pipelines far better than the triangle's chain.
#[inline(always)]
fn bernstein_lanes<S: Simd, const D: bool>(
    plan: &AxisPlan,
    t: &Lane,
    pow: &mut [[Lane; MAX_TERMS]; 2],
    b: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    let n = plan.degree;
    let t = S::load(t);
    let t1 = S::sub(S::splat(1.0), t);
    let [pt, pu] = pow;
    // pt[i] = t^i, pu[i] = (1−t)^i.
    let (mut a, mut c) = (S::splat(1.0), S::splat(1.0));
    for i in 0..=n {
        pt[i] = S::store(a);
        pu[i] = S::store(c);
        a = S::mul(a, t);
        c = S::mul(c, t1);
    }
    let term = |coef: f32, i: usize, j: usize| {
        S::mul(S::splat(coef), S::mul(S::load(&pt[i]), S::load(&pu[j])))
    };
    for i in 0..=n {
        b[i] = S::store(term(plan.binomial[i], i, n - i));
        if D {
            let left = if i > 0 {
                term(plan.binomial_lower[i - 1], i - 1, n - i)
            } else {
                S::splat(0.0)
            };
            let right = if i < n {
                term(plan.binomial_lower[i], i, n - 1 - i)
            } else {
                S::splat(0.0)
            };
            d[i] = S::store(S::mul(S::splat(n as f32), S::sub(left, right)));
        }
    }
}

/// [`bernstein_lanes`] for degree `N1 − 1`, known at compile time.
#[inline(always)]
fn bernstein_fixed<S: Simd, const D: bool, const N1: usize>(
    plan: &AxisPlan,
    t: &Lane,
    b: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    let n = N1 - 1;
    let t = S::load(t);
    let t1 = S::sub(S::splat(1.0), t);
    let mut pt = [S::splat(1.0); N1];
    let mut pu = [S::splat(1.0); N1];
    for i in 1..N1 {
        pt[i] = S::mul(pt[i - 1], t);
        pu[i] = S::mul(pu[i - 1], t1);
    }
    for i in 0..N1 {
        // B_i^n = C(n, i) t^i (1−t)^(n−i).
        b[i] = S::store(S::mul(S::splat(plan.binomial[i]), S::mul(pt[i], pu[n - i])));
        if D {
            // B_i^n' = n·(B_(i−1)^(n−1) − B_i^(n−1)).
            let lower = |k: usize| {
                S::mul(
                    S::splat(plan.binomial_lower[k]),
                    S::mul(pt[k], pu[n - 1 - k]),
                )
            };
            let left = if i > 0 { lower(i - 1) } else { S::splat(0.0) };
            let right = if i < n { lower(i) } else { S::splat(0.0) };
            d[i] = S::store(S::mul(S::splat(n as f32), S::sub(left, right)));
        }
    }
}

/// Cox–de Boor (see [`crate::basis::bspline_nonzero`]) at knot span `span`, shared by all
/// lanes.
#[inline(always)]
fn bspline_lanes<S: Simd, const D: bool>(
    p: usize,
    span: usize,
    knots: &[f32; MAX_KNOTS],
    s: &Lane,
    n: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    const P1: usize = MAX_BSPLINE_DEGREE as usize + 1;
    let s = S::load(s);
    let zero = S::splat(0.0);
    let mut left = [zero; P1];
    let mut right = [zero; P1];
    n[0] = [1.0; LANES];
    for j in 1..=p {
        if D && j == p {
            // N_i,p' = p/(t_(i+p) − t_i)·N_i,(p−1) − p/(t_(i+p+1) − t_(i+1))·N_(i+1),(p−1).
            let pf = p as f32;
            for r in 0..=p {
                let den_l = if r > 0 {
                    knots[span + r] - knots[span + r - p]
                } else {
                    0.0
                };
                let den_r = if r < p {
                    knots[span + r + 1] - knots[span + r + 1 - p]
                } else {
                    0.0
                };
                let cl = if den_l > 0.0 { pf / den_l } else { 0.0 };
                let cr = if den_r > 0.0 { pf / den_r } else { 0.0 };
                let lo = if r > 0 { S::load(&n[r - 1]) } else { zero };
                let hi = if r < p { S::load(&n[r]) } else { zero };
                d[r] = S::store(S::sub(S::mul(S::splat(cl), lo), S::mul(S::splat(cr), hi)));
            }
        }
        left[j] = S::sub(s, S::splat(knots[span + 1 - j]));
        right[j] = S::sub(S::splat(knots[span + j]), s);
        let mut saved = zero;
        for r in 0..j {
            let tmp = S::div(S::load(&n[r]), S::add(right[r + 1], left[j - r]));
            n[r] = S::store(S::fma(right[r + 1], tmp, saved));
            saved = S::mul(left[j - r], tmp);
        }
        n[j] = S::store(saved);
    }
}

/// Σ_i B_i(s) Σ_j B_j(t) Σ_k B_k(u) Q_ijk (eq. 3) and, if `D`, its three partial
/// derivatives.
struct Sums<S: Simd, const C: usize> {
    v: [S::V; C],
    d: [[S::V; C]; 3],
}

/// Eq. (3) contracted one axis at a time: k innermost, then j, then i.
///
/// `JB` rows (j values) are summed over k together: each sum is a chain of dependent
/// multiply-adds, and interleaving several keeps the FMA units busy instead of waiting
/// out each one's latency.
#[inline(always)]
fn contract<S: Simd, const C: usize, const D: bool, const JB: usize>(
    ax: &[AxisLanes; 3],
    q: &[[f32; C]],
    [stride_i, stride_j]: [usize; 2],
) -> Sums<S, C> {
    let zero = [S::splat(0.0); C];
    let mut out = Sums::<S, C> {
        v: zero,
        d: [zero; 3],
    };
    let (si, sj, sk) = (&ax[0], &ax[1], &ax[2]);
    for i in 0..si.count {
        let mut acc = [zero; 3];
        let row = (si.first + i) * stride_i + sj.first * stride_j + sk.first;
        let mut j = 0;
        while j + JB <= sj.count {
            let (ak, ak_u) = sum_k::<S, C, D, JB>(sk, q, row + j * stride_j, stride_j);
            add_rows::<S, C, D>(sj, j, &ak, &ak_u, &mut acc);
            j += JB;
        }
        while j < sj.count {
            let (ak, ak_u) = sum_k::<S, C, D, 1>(sk, q, row + j * stride_j, stride_j);
            add_rows::<S, C, D>(sj, j, &ak, &ak_u, &mut acc);
            j += 1;
        }
        let [aj, aj_t, aj_u] = acc;
        // Σ_i B_i(s) (…), and all three derivatives.
        let bv = S::load(&si.val[i]);
        let bd = if D { S::load(&si.der[i]) } else { bv };
        for c in 0..C {
            out.v[c] = S::fma(bv, aj[c], out.v[c]);
            if D {
                out.d[0][c] = S::fma(bd, aj[c], out.d[0][c]);
                out.d[1][c] = S::fma(bv, aj_t[c], out.d[1][c]);
                out.d[2][c] = S::fma(bv, aj_u[c], out.d[2][c]);
            }
        }
    }
    out
}

/// Adds rows j.. of Σ_j B_j(t) (Σ_k B_k(u) Q_ijk) into `acc` = [sum, ∂/∂t, ∂/∂u].
#[inline(always)]
fn add_rows<S: Simd, const C: usize, const D: bool>(
    sj: &AxisLanes,
    j: usize,
    ak: &[[S::V; C]],
    ak_u: &[[S::V; C]],
    acc: &mut [[S::V; C]; 3],
) {
    for (jj, (akj, akj_u)) in ak.iter().zip(ak_u).enumerate() {
        let bv = S::load(&sj.val[j + jj]);
        let bd = if D { S::load(&sj.der[j + jj]) } else { bv };
        for c in 0..C {
            acc[0][c] = S::fma(bv, akj[c], acc[0][c]);
            if D {
                acc[1][c] = S::fma(bd, akj[c], acc[1][c]);
                acc[2][c] = S::fma(bv, akj_u[c], acc[2][c]);
            }
        }
    }
}

/// Σ_k B_k(u) Q_ijk for `JB` consecutive rows j (the innermost sum of eq. 3), and its
/// u-derivative if `D`.
#[allow(clippy::type_complexity)]
#[inline(always)]
fn sum_k<S: Simd, const C: usize, const D: bool, const JB: usize>(
    sk: &AxisLanes,
    q: &[[f32; C]],
    start: usize,
    stride_j: usize,
) -> ([[S::V; C]; JB], [[S::V; C]; JB]) {
    let zero = [[S::splat(0.0); C]; JB];
    let (mut ak, mut ak_u) = (zero, zero);
    let count = sk.count.min(MAX_TERMS);
    // One bounds check for the whole block, none in the loop.
    let rows = &q[start..start + (JB - 1) * stride_j + count];
    for k in 0..count {
        let bv = S::load(&sk.val[k]);
        let bd = if D { S::load(&sk.der[k]) } else { bv };
        for jj in 0..JB {
            let qk = rows[jj * stride_j + k];
            for c in 0..C {
                let qc = S::splat(qk[c]);
                ak[jj][c] = S::fma(bv, qc, ak[jj][c]);
                if D {
                    ak_u[jj][c] = S::fma(bd, qc, ak_u[jj][c]);
                }
            }
        }
    }
    (ak, ak_u)
}

#[inline(always)]
fn cross<S: Simd>(a: &[S::V; 3], b: &[S::V; 3]) -> [S::V; 3] {
    [
        S::sub(S::mul(a[1], b[2]), S::mul(a[2], b[1])),
        S::sub(S::mul(a[2], b[0]), S::mul(a[0], b[2])),
        S::sub(S::mul(a[0], b[1]), S::mul(a[1], b[0])),
    ]
}

/// n' ∝ cof(J)·n = (J₁×J₂)·n_x + (J₂×J₀)·n_y + (J₀×J₁)·n_z, normalized; the rest normal
/// where J is singular. Correct under non-uniform stretch, unlike J·n.
#[inline(always)]
pub(crate) fn transform_normals<S: Simd>(jac: &[[S::V; 3]; 3], n: &[Lane; 3]) -> [Lane; 3] {
    let out = transform_normals_v::<S>(jac, arr3(|a| S::load(&n[a])));
    arr3(|a| S::store(out[a]))
}

/// [`transform_normals`] on registers.
#[inline(always)]
pub(crate) fn transform_normals_v<S: Simd>(jac: &[[S::V; 3]; 3], nv: [S::V; 3]) -> [S::V; 3] {
    let (c0, c1, c2) = (
        cross::<S>(&jac[1], &jac[2]),
        cross::<S>(&jac[2], &jac[0]),
        cross::<S>(&jac[0], &jac[1]),
    );
    let v = arr3(|r| S::fma(c0[r], nv[0], S::fma(c1[r], nv[1], S::mul(c2[r], nv[2]))));
    normalize_v::<S>(v, nv)
}

/// t' ∝ J·t, normalized; the rest tangent where J·t vanishes.
#[inline(always)]
pub(crate) fn transform_tangents<S: Simd>(jac: &[[S::V; 3]; 3], t: &[Lane; 3]) -> [Lane; 3] {
    let tv = arr3(|a| S::load(&t[a]));
    let v = arr3(|r| {
        S::fma(
            jac[0][r],
            tv[0],
            S::fma(jac[1][r], tv[1], S::mul(jac[2][r], tv[2])),
        )
    });
    normalize::<S>(v, t)
}

#[inline(always)]
fn normalize<S: Simd>(v: [S::V; 3], fallback: &[Lane; 3]) -> [Lane; 3] {
    let out = normalize_v::<S>(v, arr3(|a| S::load(&fallback[a])));
    arr3(|a| S::store(out[a]))
}

/// v / |v|, or `fallback` in lanes where |v| is zero or not finite (a fold of the
/// lattice: keep the rest direction rather than write NaN).
#[inline(always)]
fn normalize_v<S: Simd>(v: [S::V; 3], fallback: [S::V; 3]) -> [S::V; 3] {
    let len2 = S::fma(v[0], v[0], S::fma(v[1], v[1], S::mul(v[2], v[2])));
    let inv = S::div(S::splat(1.0), S::sqrt(len2));
    let out = arr3(|r| S::mul(v[r], inv));
    let bad = S::not_normalizable(len2);
    arr3(|r| S::select(bad, fallback[r], out[r]))
}

/// Loads up to eight `Vec3`s into lanes, repeating the last one to fill the chunk.
#[inline(always)]
pub(crate) fn lanes_from_vec3(v: impl Fn(usize) -> Vec3, count: usize) -> [Lane; 3] {
    let mut out = [[0.0; LANES]; 3];
    for l in 0..LANES {
        let p = v(l.min(count - 1));
        out[0][l] = p.x;
        out[1][l] = p.y;
        out[2][l] = p.z;
    }
    out
}

/// Lane `l` of a chunk's Jacobian (columns of lanes), as a `Mat3`.
#[inline(always)]
pub(crate) fn jacobian_of_lane(jac: &[[Lane; 3]; 3], l: usize) -> Mat3 {
    let col = |c: usize| Vec3::new(jac[c][0][l], jac[c][1][l], jac[c][2][l]);
    Mat3::from_cols(col(0), col(1), col(2))
}

/// True where this CPU runs the AVX2 + FMA build of the kernel.
#[inline]
pub(crate) fn has_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
