//! Steps 1–3 and 7's sums region by region, as the module docs write them: the
//! reference the box-sum step (`step.rs`) is compared with.

use glam::{Mat3, Quat, UVec3, Vec3};

use super::SoftLattice;
use super::rotation::extract_rotation;
use super::step::ROTATION_TURNS;

/// Region r: the points within `w` index steps of point r along every axis.
fn region(dims: UVec3, w: u32, r: usize) -> Vec<usize> {
    let (nz, ny) = (dims.z as usize, dims.y as usize);
    let (i, j, k) = (r / (ny * nz), (r / nz) % ny, r % nz);
    let span =
        |c: usize, n: u32| c.saturating_sub(w as usize)..=(c + w as usize).min(n as usize - 1);
    let mut members = Vec::new();
    for a in span(i, dims.x) {
        for b in span(j, dims.y) {
            for c in span(k, dims.z) {
                members.push((a * ny + b) * nz + c);
            }
        }
    }
    members
}

/// (goals gᵢ, unrotated places, rotations R_r) from `rotations` as the searches' starts:
/// c_r = Σ m̃ x / M_r, c̄_r likewise, A_r = Σ m̃ (x − c_r)(x̄ − c̄_r)ᵀ, R_r its rotation,
/// gᵢ = (1/Nᵢ) Σ_r∋i [R_r (x̄ᵢ − c̄_r) + c_r], and (1/Nᵢ) Σ_r∋i [R_rᵀ (xᵢ − c_r) + c̄_r].
fn literal_match(body: &SoftLattice, aligned: f32) -> (Vec<Vec3>, Vec<Vec3>, Vec<Quat>) {
    let n = body.positions.len();
    let w = body.settings.region;
    let (mut goals, mut unrotated) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
    let mut held = vec![0u32; n];
    let mut rotations = Vec::new();
    for r in 0..n {
        let members = region(body.dims, w, r);
        let share = |i: usize| body.masses[i] / region(body.dims, w, i).len() as f32;
        let mass: f32 = members.iter().map(|&i| share(i)).sum();
        let c = members
            .iter()
            .map(|&i| body.positions[i] * share(i))
            .sum::<Vec3>()
            / mass;
        let c_rest = members
            .iter()
            .map(|&i| body.rest[i] * share(i))
            .sum::<Vec3>()
            / mass;
        let a = members.iter().fold(Mat3::ZERO, |a, &i| {
            let p = (body.positions[i] - c) * share(i);
            let q = body.rest[i] - c_rest;
            a + Mat3::from_cols(p * q.x, p * q.y, p * q.z)
        });
        let q = extract_rotation(a, body.rotations[r], ROTATION_TURNS, aligned);
        rotations.push(q);
        let rot = Mat3::from_quat(q);
        for &i in &members {
            goals[i] += rot * (body.rest[i] - c_rest) + c;
            unrotated[i] += rot.transpose() * (body.positions[i] - c) + c_rest;
            held[i] += 1;
        }
    }
    for i in 0..n {
        goals[i] /= held[i] as f32;
        unrotated[i] /= held[i] as f32;
    }
    (goals, unrotated, rotations)
}

/// About half the angle between two rotations (|a − b| or |a + b|, for the same
/// rotation's two quaternions), without `acos`'s loss of precision near 1.
fn turned_apart(a: Quat, b: Quat) -> f32 {
    (a - b).length().min((a + b).length())
}

/// The box sums give the literal step's goals, unrotated places and rotations, on a
/// deformed, turned, plastically dented body of 3 × 4 × 5 points with unequal masses, far
/// from the origin (the searches started at the body's turn), for regions of half-width 1, 2 and 3.
#[test]
fn box_sums_match_the_regions_written_out() {
    use super::{Plasticity, SoftSettings};
    let dims = UVec3::new(3, 4, 5);
    let q = Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.8, 1.9);
    let turn = Mat3::from_quat(q);
    let rest: Vec<Vec3> = (0..60)
        .map(|p| Vec3::new((p / 20) as f32, (p / 5 % 4) as f32, (p % 5) as f32) * 0.5)
        .collect();
    let masses: Vec<f32> = (0..60).map(|p| 0.5 + (p % 7) as f32 * 0.25).collect();
    // Near the origin and far from it, where the literal sums lose digits of their own
    // (f32 positions near 120 m, summed over up to 60 members): a looser tolerance there.
    for (far, tolerance) in [(Vec3::ZERO, 1e-5), (Vec3::new(120.0, -40.0, 75.0), 5e-4)] {
        for w in 1..=3 {
            let settings = SoftSettings {
                region: w,
                plasticity: Some(Plasticity {
                    yield_strain: 0.1,
                    creep: 5.0,
                    max: 0.5,
                }),
                ..SoftSettings::default()
            };
            let mut body = SoftLattice::new(dims, rest.clone(), masses.clone(), settings).unwrap();
            for (p, x) in body.rest.iter_mut().enumerate() {
                *x += Vec3::new((p % 3) as f32, (p % 5) as f32, (p % 2) as f32) * 0.02;
            }
            for (p, x) in body.positions.iter_mut().enumerate() {
                let wobble = Vec3::new((p % 5) as f32, (p % 3) as f32, (p % 7) as f32) * 0.04;
                *x = turn * (rest[p] + wobble) + far;
            }
            // Warm-started near the answer, as a step's searches are (from the last step's),
            // so that both searches converge within their turns.
            body.rotations.fill(q);
            let (goals, unrotated, rotations) = literal_match(&body, 1e-6);
            let centre = body.centre_of_mass();
            body.match_regions(1e-6, centre);
            for r in 0..60 {
                assert!(
                    turned_apart(body.rotations[r], rotations[r]) < tolerance,
                    "w = {w}, region {r}: {:?} vs {:?}",
                    body.rotations[r],
                    rotations[r]
                );
                assert!(
                    body.goals[r].distance(goals[r]) < tolerance,
                    "w = {w}, goal {r}: {} vs {}",
                    body.goals[r],
                    goals[r]
                );
                assert!(
                    body.unrotated[r].distance(unrotated[r]) < tolerance,
                    "w = {w}, unrotated {r}: {} vs {}",
                    body.unrotated[r],
                    unrotated[r]
                );
            }
        }
    }
}
