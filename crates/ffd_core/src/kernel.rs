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
/// Points whose local coordinates leave [0, 1] by less than this count as inside, so
/// that points on faces, edges and corners are deformed despite rounding.
pub(crate) const INSIDE_TOLERANCE: f32 = 1e-5;

/// Multiply-add, fused where the CPU has FMA (one rounding, twice the throughput).
pub(crate) trait Arith {
    fn fma(a: f32, b: f32, c: f32) -> f32;
}

/// Separate multiply and add: for CPUs without FMA, where `mul_add` would be a libm call.
pub(crate) struct Plain;
impl Arith for Plain {
    #[inline(always)]
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// Fused multiply-add; only used inside functions compiled with the `fma` target feature.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct Fused;
impl Arith for Fused {
    #[inline(always)]
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// What one axis needs to evaluate its basis.
#[derive(Clone)]
pub(crate) struct AxisPlan {
    basis: AxisBasis,
    divisions: u32,
    degree: usize,
    knots: [f32; MAX_KNOTS],
}

impl AxisPlan {
    fn new(basis: AxisBasis, divisions: u32) -> Self {
        let mut knots = [0.0; MAX_KNOTS];
        let count = (divisions + basis.degree(divisions) + 2) as usize;
        for (i, k) in knots.iter_mut().enumerate().take(count) {
            *k = basis.knot(divisions, i as u32);
        }
        Self {
            basis,
            divisions,
            degree: basis.degree(divisions) as usize,
            knots,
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
}

/// Positions and Jacobian columns of a chunk.
pub(crate) struct ChunkResult {
    pub(crate) pos: [Lane; 3],
    /// Columns of J = dX_ffd/dX, each a vector of lanes.
    pub(crate) jac: [[Lane; 3]; 3],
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
        let weights = lattice
            .weights()
            .filter(|w| w.iter().any(|&x| x != w[0]));
        let (displacements, homogeneous) = match weights {
            None => (
                points
                    .iter()
                    .zip(rest)
                    .map(|(p, r)| (*p - *r).to_array())
                    .collect(),
                Vec::new(),
            ),
            Some(w) => (
                Vec::new(),
                points
                    .iter()
                    .zip(w)
                    .map(|(p, w)| [p.x * w, p.y * w, p.z * w, *w])
                    .collect(),
            ),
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
    pub(crate) fn evaluate<A: Arith, const D: bool>(
        &self,
        scratch: &mut Scratch,
        cell: [u32; 3],
        stu: &[Lane; 3],
        x: &[Lane; 3],
    ) -> ChunkResult {
        // Points outside [0,1]³ are evaluated at the nearest parameter on the boundary.
        let mut c = [[0.0; LANES]; 3];
        let mut outside = [false; LANES];
        for a in 0..3 {
            for l in 0..LANES {
                c[a][l] = stu[a][l].clamp(0.0, 1.0);
                outside[l] |= (stu[a][l] - c[a][l]).abs() > INSIDE_TOLERANCE;
            }
        }
        for a in 0..3 {
            eval_axis::<A, D>(&self.axes[a], cell[a], &c[a], &mut scratch.axes[a]);
        }

        // Eq. (3), then the columns M_a = ∂(X_ffd − X)/∂a for a = s, t, u.
        let mut pos = [[0.0; LANES]; 3];
        let mut m = [[[0.0; LANES]; 3]; 3];
        if self.is_rational() {
            let sums = contract::<A, 4, D>(&scratch.axes, &self.homogeneous, self.strides());
            let mut f = [[0.0; LANES]; 3];
            let mut inv_w = [0.0; LANES];
            for l in 0..LANES {
                // Rational eq. (3): X = Σ w·B·P / Σ w·B.
                inv_w[l] = 1.0 / sums.v[3][l];
                for r in 0..3 {
                    f[r][l] = sums.v[r][l] * inv_w[l];
                }
            }
            // Points outside keep their offset from the boundary: X' = F(c) + A·(stu − c).
            for r in 0..3 {
                for l in 0..LANES {
                    let mut off = 0.0;
                    for a in 0..3 {
                        off += self.axes_matrix.col(a)[r] * (stu[a][l] - c[a][l]);
                    }
                    pos[r][l] = f[r][l] + off;
                }
            }
            if D {
                for (a, ds) in sums.d.iter().enumerate() {
                    let col = self.axes_matrix.col(a);
                    for r in 0..3 {
                        for l in 0..LANES {
                            // Quotient rule: ∂F/∂a = (∂N/∂a − F·∂W/∂a) / W.
                            let df = (ds[r][l] - f[r][l] * ds[3][l]) * inv_w[l];
                            m[a][r][l] = df - col[r];
                        }
                    }
                }
            }
        } else {
            let sums = contract::<A, 3, D>(&scratch.axes, &self.displacements, self.strides());
            for r in 0..3 {
                for l in 0..LANES {
                    // X_ffd = X + Σ B·(P − P_rest); outside, the boundary's displacement.
                    pos[r][l] = x[r][l] + sums.v[r][l];
                }
            }
            if D {
                m = sums.d;
            }
        }

        let unaffected = self.outside == OutsidePolicy::Unaffected;
        for l in 0..LANES {
            if unaffected && outside[l] {
                for r in 0..3 {
                    pos[r][l] = x[r][l];
                }
            }
        }
        let mut jac = [[[0.0; LANES]; 3]; 3];
        if D {
            // A clamped axis does not vary with X, so its column drops out.
            for a in 0..3 {
                for l in 0..LANES {
                    let frozen = stu[a][l] != c[a][l] || (unaffected && outside[l]);
                    if frozen {
                        for r in 0..3 {
                            m[a][r][l] = 0.0;
                        }
                    }
                }
            }
            // J = I + Σ_a M_a ⊗ ∇a, with ∇s = (T×U)/((T×U)·S) etc. (rows of the inverse frame).
            for (col, jc) in jac.iter_mut().enumerate() {
                for r in 0..3 {
                    for l in 0..LANES {
                        let mut v = if r == col { 1.0 } else { 0.0 };
                        for (a, ma) in m.iter().enumerate() {
                            v = A::fma(ma[r][l], self.gradients.row(a)[col], v);
                        }
                        jc[r][l] = v;
                    }
                }
            }
        }
        ChunkResult { pos, jac }
    }

    #[inline(always)]
    fn strides(&self) -> [usize; 2] {
        [self.stride_i, self.stride_j]
    }
}

/// Basis values (and derivatives, if `D`) along one axis at the clamped parameters `s`.
#[inline(always)]
fn eval_axis<A: Arith, const D: bool>(plan: &AxisPlan, cell: u32, s: &Lane, out: &mut AxisLanes) {
    let p = plan.degree;
    out.count = p + 1;
    match plan.basis {
        AxisBasis::Bernstein => {
            out.first = 0;
            bernstein_lanes::<A, D>(p, s, &mut out.val, &mut out.der);
        }
        AxisBasis::BSpline { .. } => {
            out.first = cell as usize;
            bspline_lanes::<A, D>(p, cell as usize + p, &plan.knots, s, &mut out.val, &mut out.der);
        }
    }
}

/// The de Casteljau triangle of [`crate::basis::bernstein_all`], eight points at a time.
#[inline(always)]
fn bernstein_lanes<A: Arith, const D: bool>(
    n: usize,
    t: &Lane,
    b: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    let mut t1 = [0.0; LANES];
    for l in 0..LANES {
        t1[l] = 1.0 - t[l];
    }
    b[0] = [1.0; LANES];
    for j in 1..=n {
        if D && j == n {
            // B_i^n' = n·(B_(i−1)^(n−1) − B_i^(n−1)).
            let nf = n as f32;
            for i in 0..=n {
                for l in 0..LANES {
                    let left = if i > 0 { b[i - 1][l] } else { 0.0 };
                    let right = if i < n { b[i][l] } else { 0.0 };
                    d[i][l] = nf * (left - right);
                }
            }
        }
        let mut saved = [0.0; LANES];
        for k in 0..j {
            for l in 0..LANES {
                let tmp = b[k][l];
                b[k][l] = A::fma(t1[l], tmp, saved[l]);
                saved[l] = t[l] * tmp;
            }
        }
        b[j] = saved;
    }
}

/// Cox–de Boor (see [`crate::basis::bspline_nonzero`]) at knot span `span`, shared by all
/// lanes.
#[inline(always)]
fn bspline_lanes<A: Arith, const D: bool>(
    p: usize,
    span: usize,
    knots: &[f32; MAX_KNOTS],
    s: &Lane,
    n: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    const P1: usize = MAX_BSPLINE_DEGREE as usize + 1;
    let mut left = [[0.0; LANES]; P1];
    let mut right = [[0.0; LANES]; P1];
    n[0] = [1.0; LANES];
    for j in 1..=p {
        if D && j == p {
            let pf = p as f32;
            for r in 0..=p {
                let den_l = if r > 0 { knots[span + r] - knots[span + r - p] } else { 0.0 };
                let den_r = if r < p { knots[span + r + 1] - knots[span + r + 1 - p] } else { 0.0 };
                let cl = if den_l > 0.0 { pf / den_l } else { 0.0 };
                let cr = if den_r > 0.0 { pf / den_r } else { 0.0 };
                for l in 0..LANES {
                    let lo = if r > 0 { n[r - 1][l] } else { 0.0 };
                    let hi = if r < p { n[r][l] } else { 0.0 };
                    d[r][l] = cl * lo - cr * hi;
                }
            }
        }
        for l in 0..LANES {
            left[j][l] = s[l] - knots[span + 1 - j];
            right[j][l] = knots[span + j] - s[l];
        }
        let mut saved = [0.0; LANES];
        for r in 0..j {
            for l in 0..LANES {
                let tmp = n[r][l] / (right[r + 1][l] + left[j - r][l]);
                n[r][l] = A::fma(right[r + 1][l], tmp, saved[l]);
                saved[l] = left[j - r][l] * tmp;
            }
        }
        n[j] = saved;
    }
}

/// Σ_i B_i(s) Σ_j B_j(t) Σ_k B_k(u) Q_ijk (eq. 3) and, if `D`, its three partial
/// derivatives, contracted one axis at a time.
struct Sums<const C: usize> {
    v: [Lane; C],
    d: [[Lane; C]; 3],
}

#[inline(always)]
fn contract<A: Arith, const C: usize, const D: bool>(
    ax: &[AxisLanes; 3],
    q: &[[f32; C]],
    [stride_i, stride_j]: [usize; 2],
) -> Sums<C> {
    let zero = [[0.0; LANES]; C];
    let mut out = Sums {
        v: zero,
        d: [zero; 3],
    };
    let (si, sj, sk) = (&ax[0], &ax[1], &ax[2]);
    for i in 0..si.count {
        // Σ_j B_j(t) (Σ_k B_k(u) Q_ijk), and its t and u derivatives.
        let (mut aj, mut aj_t, mut aj_u) = (zero, zero, zero);
        for j in 0..sj.count {
            let start = (si.first + i) * stride_i + (sj.first + j) * stride_j + sk.first;
            let row = &q[start..start + sk.count];
            // Σ_k B_k(u) Q_ijk: the innermost sum of eq. (3).
            let (mut ak, mut ak_u) = (zero, zero);
            for (qk, (bv, bd)) in row.iter().zip(sk.val.iter().zip(sk.der.iter())) {
                for c in 0..C {
                    for l in 0..LANES {
                        ak[c][l] = A::fma(bv[l], qk[c], ak[c][l]);
                        if D {
                            ak_u[c][l] = A::fma(bd[l], qk[c], ak_u[c][l]);
                        }
                    }
                }
            }
            let (bv, bd) = (&sj.val[j], &sj.der[j]);
            for c in 0..C {
                for l in 0..LANES {
                    aj[c][l] = A::fma(bv[l], ak[c][l], aj[c][l]);
                    if D {
                        aj_t[c][l] = A::fma(bd[l], ak[c][l], aj_t[c][l]);
                        aj_u[c][l] = A::fma(bv[l], ak_u[c][l], aj_u[c][l]);
                    }
                }
            }
        }
        let (bv, bd) = (&si.val[i], &si.der[i]);
        for c in 0..C {
            for l in 0..LANES {
                out.v[c][l] = A::fma(bv[l], aj[c][l], out.v[c][l]);
                if D {
                    out.d[0][c][l] = A::fma(bd[l], aj[c][l], out.d[0][c][l]);
                    out.d[1][c][l] = A::fma(bv[l], aj_t[c][l], out.d[1][c][l]);
                    out.d[2][c][l] = A::fma(bv[l], aj_u[c][l], out.d[2][c][l]);
                }
            }
        }
    }
    out
}

/// n' ∝ cof(J)·n = (J₁×J₂)·n_x + (J₂×J₀)·n_y + (J₀×J₁)·n_z, normalized; the rest normal
/// where J is singular. Correct under non-uniform stretch, unlike J·n.
#[inline(always)]
pub(crate) fn transform_normals(jac: &[[Lane; 3]; 3], n: &[Lane; 3]) -> [Lane; 3] {
    let cross = |a: &[Lane; 3], b: &[Lane; 3], l: usize| {
        [
            a[1][l] * b[2][l] - a[2][l] * b[1][l],
            a[2][l] * b[0][l] - a[0][l] * b[2][l],
            a[0][l] * b[1][l] - a[1][l] * b[0][l],
        ]
    };
    let mut out = [[0.0; LANES]; 3];
    for l in 0..LANES {
        let c0 = cross(&jac[1], &jac[2], l);
        let c1 = cross(&jac[2], &jac[0], l);
        let c2 = cross(&jac[0], &jac[1], l);
        let v = [
            c0[0] * n[0][l] + c1[0] * n[1][l] + c2[0] * n[2][l],
            c0[1] * n[0][l] + c1[1] * n[1][l] + c2[1] * n[2][l],
            c0[2] * n[0][l] + c1[2] * n[1][l] + c2[2] * n[2][l],
        ];
        write_normalized(&mut out, l, v, [n[0][l], n[1][l], n[2][l]]);
    }
    out
}

/// t' ∝ J·t, normalized; the rest tangent where J·t vanishes.
#[inline(always)]
pub(crate) fn transform_tangents(jac: &[[Lane; 3]; 3], t: &[Lane; 3]) -> [Lane; 3] {
    let mut out = [[0.0; LANES]; 3];
    for l in 0..LANES {
        let mut v = [0.0; 3];
        for (r, vr) in v.iter_mut().enumerate() {
            *vr = jac[0][r][l] * t[0][l] + jac[1][r][l] * t[1][l] + jac[2][r][l] * t[2][l];
        }
        write_normalized(&mut out, l, v, [t[0][l], t[1][l], t[2][l]]);
    }
    out
}

#[inline(always)]
fn write_normalized(out: &mut [Lane; 3], l: usize, v: [f32; 3], fallback: [f32; 3]) {
    let len2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    let ok = len2 > f32::MIN_POSITIVE && len2.is_finite();
    let inv = if ok { 1.0 / len2.sqrt() } else { 1.0 };
    for r in 0..3 {
        out[r][l] = if ok { v[r] * inv } else { fallback[r] };
    }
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

/// Column `col` of a chunk's Jacobian for lane `l`, as a `Mat3`.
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
