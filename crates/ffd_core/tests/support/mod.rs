//! What ffd_core's integration tests share: a reproducible generator, test meshes, and
//! (from `ffd_core::reference::literal`) the textbook formulas in f64.

#![allow(dead_code)] // each test file takes what it needs

use glam::Vec3;

/// A small deterministic generator (xorshift), so failures reproduce.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
    pub fn vec(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }
}

#[allow(unused_imports)] // each test file takes what it needs
pub use ffd_core::reference::literal::*;

/// A closed UV sphere (radius `r`), outward-facing triangles.
pub fn sphere(r: f32, rings: u32, segments: u32) -> (Vec<Vec3>, Vec<u32>) {
    let mut p = vec![Vec3::Y * r];
    for i in 1..rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            p.push(
                Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.cos(),
                    theta.sin() * phi.sin(),
                ) * r,
            );
        }
    }
    p.push(-Vec3::Y * r);
    let ring = |i: u32, j: u32| 1 + (i - 1) * segments + j % segments;
    let mut t = Vec::new();
    for j in 0..segments {
        t.extend([0, ring(1, j + 1), ring(1, j)]);
        let last = p.len() as u32 - 1;
        t.extend([last, ring(rings - 1, j), ring(rings - 1, j + 1)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            t.extend([a, b, d, a, d, c]);
        }
    }
    (p, t)
}

/// `n` points of a low-discrepancy sequence in the unit cube.
pub fn cloud(n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let f = i as f32;
            Vec3::new(
                (f * 0.618).fract(),
                (f * 0.414).fract(),
                (f * 0.732).fract(),
            )
        })
        .collect()
}

/// A binding's positions and Jacobians for `points` (one batch, as a mesh is deformed).
pub fn deform_batch(l: &ffd_core::Lattice, points: &[Vec3]) -> (Vec<Vec3>, Vec<glam::Mat3>) {
    let binding = ffd_core::Binding::new(l, points).unwrap();
    let mut batch = vec![Vec3::ZERO; points.len()];
    let mut jac = vec![glam::Mat3::ZERO; points.len()];
    let mut targets = ffd_core::DeformTargets::positions(&mut batch);
    targets.jacobians = Some(&mut jac);
    binding.deform(l, targets).unwrap();
    (batch, jac)
}

/// |j − want| relative to |want|, by the largest column norm.
pub fn relative_error(j: glam::Mat3, want: glam::DMat3) -> f64 {
    let norm = |m: glam::DMat3| {
        m.x_axis
            .length()
            .max(m.y_axis.length())
            .max(m.z_axis.length())
    };
    norm(j.as_dmat3() - want) / norm(want)
}

/// A skewed frame with its origin away from the origin: every test of the kernel runs on it.
pub fn skewed() -> ffd_core::Frame {
    ffd_core::Frame::new(
        Vec3::new(3.0, -2.0, 1.5),
        Vec3::new(2.0, 0.3, -0.1),
        Vec3::new(0.4, 1.5, 0.2),
        Vec3::new(-0.2, 0.3, 1.7),
    )
    .unwrap()
}

/// The bases a binding lays out differently, each with its divisions: a Bézier box (one
/// cell, in power form), a cubic B-spline of many cells (mixed along u where AVX-512 is
/// there), and a mix of degrees and bases per axis.
pub fn binding_cases() -> [(&'static str, [ffd_core::AxisBasis; 3], glam::UVec3); 3] {
    use ffd_core::AxisBasis;
    use glam::UVec3;
    [
        ("Bézier", [AxisBasis::Bernstein; 3], UVec3::new(3, 2, 4)),
        (
            "cubic B-spline",
            [AxisBasis::CUBIC_BSPLINE; 3],
            UVec3::new(6, 5, 7),
        ),
        (
            "mixed",
            [
                AxisBasis::BSpline { degree: 2 },
                AxisBasis::Bernstein,
                AxisBasis::BSpline { degree: 1 },
            ],
            UVec3::new(4, 3, 5),
        ),
    ]
}

/// A binding's deformed positions and Jacobians on `l`.
pub fn outputs(b: &ffd_core::Binding, l: &ffd_core::Lattice) -> (Vec<Vec3>, Vec<glam::Mat3>) {
    let (mut p, mut j) = (vec![Vec3::ZERO; b.len()], vec![glam::Mat3::ZERO; b.len()]);
    let mut t = ffd_core::DeformTargets::positions(&mut p);
    t.jacobians = Some(&mut j);
    b.deform(l, t).unwrap();
    (p, j)
}
