//! The one-variable examples of docs/theory.md §2–§3: a cubic Bézier curve and its de
//! Casteljau construction, and a clamped cubic B-spline curve cut into its Bézier pieces by
//! knot insertion. Shared by the figures (`src/main.rs`) and the checks (`tests/theory.rs`),
//! which compare these literal constructions with `ffd_core`'s basis functions.

use ffd_core::AxisBasis;
use glam::{DVec2, Vec2};

/// The Bézier example's control polygon (degree 3).
pub const BEZIER_POLYGON: [Vec2; 4] = [
    Vec2::new(0.0, 0.0),
    Vec2::new(0.25, 1.0),
    Vec2::new(0.8, 1.0),
    Vec2::new(1.0, 0.2),
];

/// Where the figure shows de Casteljau's construction.
pub const CASTELJAU_T: f32 = 0.4;

/// de Casteljau's triangle at `t`: level 0 is the polygon, level r has one point fewer,
/// P_i^r = (1 − t) P_i^{r−1} + t P_{i+1}^{r−1}; the last level is the single point C(t).
pub fn casteljau(points: &[Vec2], t: f32) -> Vec<Vec<Vec2>> {
    let mut levels = vec![points.to_vec()];
    while levels.last().map_or(0, Vec::len) > 1 {
        let prev = levels.last().expect("one level at least");
        let next = prev.windows(2).map(|w| w[0].lerp(w[1], t)).collect();
        levels.push(next);
    }
    levels
}

/// The B-spline example's control polygon: seven points, so that a cubic has four spans.
pub const SPLINE_POLYGON: [Vec2; 7] = [
    Vec2::new(0.0, 0.1),
    Vec2::new(0.12, 0.9),
    Vec2::new(0.4, 1.0),
    Vec2::new(0.5, 0.25),
    Vec2::new(0.7, 0.1),
    Vec2::new(0.9, 0.8),
    Vec2::new(1.0, 0.35),
];

/// The B-spline example's degree.
pub const SPLINE_DEGREE: u32 = 3;

/// The basis `ffd_core` gives a lattice axis of `points` control points with this degree:
/// clamped uniform knots.
fn spline_basis(degree: u32) -> AxisBasis {
    AxisBasis::BSpline { degree }
}

/// The clamped uniform knot vector of a curve on `points` control points: l + p + 2 knots.
pub fn spline_knots(points: usize, degree: u32) -> Vec<f32> {
    let l = points as u32 - 1;
    (0..l + degree + 2)
        .map(|k| spline_basis(degree).knot(l, k))
        .collect()
}

/// C(t) = Σ N_{i,p}(t) P_i, with the basis functions from `ffd_core` (the lattice axis).
pub fn spline_point(points: &[Vec2], degree: u32, t: f32) -> Vec2 {
    let l = points.len() as u32 - 1;
    let mut n = vec![0.0; points.len()];
    spline_basis(degree).evaluate(l, t, &mut n, None);
    points.iter().zip(&n).map(|(p, w)| *p * *w).sum()
}

/// Boehm's knot insertion, once: a knot `x` into `knots` (clamped, `x` inside the domain).
/// With x in [t_r, t_{r+1}), the new points are Q_i = P_i for i ≤ r − p,
/// Q_i = (1 − a_i) P_{i−1} + a_i P_i with a_i = (x − t_i)/(t_{i+p} − t_i) for
/// r − p < i ≤ r, and Q_i = P_{i−1} beyond: the curve is unchanged, one point more.
pub fn insert_knot(knots: &mut Vec<f64>, points: &mut Vec<DVec2>, p: usize, x: f64) {
    let r = knots
        .iter()
        .rposition(|&t| t <= x)
        .expect("x inside the domain");
    let mut q = Vec::with_capacity(points.len() + 1);
    for i in 0..=points.len() {
        q.push(if i + p <= r {
            points[i]
        } else if i > r {
            points[i - 1]
        } else {
            let a = (x - knots[i]) / (knots[i + p] - knots[i]);
            points[i - 1] * (1.0 - a) + points[i] * a
        });
    }
    knots.insert(r + 1, x);
    *points = q;
}

/// The Bézier pieces of a clamped B-spline curve: every interior knot inserted until it
/// is repeated p times, after which span k is the Bézier curve of degree p on the points
/// Q_{kp} … Q_{kp+p}.
pub fn bezier_pieces(points: &[Vec2], degree: u32) -> Vec<Vec<Vec2>> {
    let p = degree as usize;
    let mut knots: Vec<f64> = spline_knots(points.len(), degree)
        .into_iter()
        .map(f64::from)
        .collect();
    let interior: Vec<f64> = knots[p + 1..knots.len() - p - 1].to_vec();
    let mut q: Vec<DVec2> = points.iter().map(|v| v.as_dvec2()).collect();
    for x in interior {
        // Each interior knot of a uniform clamped vector is simple: p − 1 more copies.
        for _ in 1..p {
            insert_knot(&mut knots, &mut q, p, x);
        }
    }
    (0..(q.len() - 1) / p)
        .map(|k| q[k * p..=k * p + p].iter().map(|v| v.as_vec2()).collect())
        .collect()
}

/// The uniform cubic B-spline in matrix form (one span, u in [0, 1) on unit-spaced knots):
/// C(u) = [u³ u² u 1] · M · [P₀ P₁ P₂ P₃]ᵀ.
pub const UNIFORM_CUBIC: [[f64; 4]; 4] = [
    [-1.0 / 6.0, 3.0 / 6.0, -3.0 / 6.0, 1.0 / 6.0],
    [3.0 / 6.0, -6.0 / 6.0, 3.0 / 6.0, 0.0],
    [-3.0 / 6.0, 0.0, 3.0 / 6.0, 0.0],
    [1.0 / 6.0, 4.0 / 6.0, 1.0 / 6.0, 0.0],
];

/// The four weights of [`UNIFORM_CUBIC`] at `u`: [u³ u² u 1] · M.
pub fn uniform_cubic_weights(u: f64) -> [f64; 4] {
    let powers = [u * u * u, u * u, u, 1.0];
    let mut w = [0.0; 4];
    for (row, power) in UNIFORM_CUBIC.iter().zip(powers) {
        for (wi, m) in w.iter_mut().zip(row) {
            *wi += power * m;
        }
    }
    w
}
