//! Soft lattices (`ffd_core::soft`): rest, rigid motion, conservation, determinism,
//! impacts, plasticity against its prediction, and refused input.

use ffd_core::soft::{Plasticity, SoftError, SoftLattice, SoftSettings};
use glam::{Quat, UVec3, Vec3};

const H: f32 = 1.0 / 60.0;

/// A cube of `n`³ points spaced `s` apart, its lowest corner at `origin`.
fn grid(n: u32, s: f32, origin: Vec3) -> Vec<Vec3> {
    (0..n * n * n)
        .map(|i| origin + Vec3::new((i % n) as f32, (i / n % n) as f32, (i / (n * n)) as f32) * s)
        .collect()
}

fn body(n: u32, settings: SoftSettings) -> SoftLattice {
    let count = (n * n * n) as usize;
    SoftLattice::new(
        UVec3::splat(n),
        grid(n, 0.5, Vec3::ZERO),
        vec![1.0; count],
        settings,
    )
    .unwrap()
}

/// The largest change of a distance between two points: 0 for rigid motion alone.
fn shape_error(a: &[Vec3], b: &[Vec3]) -> f32 {
    let mut worst = 0.0f32;
    for i in 0..a.len() {
        for j in i + 1..a.len() {
            worst = worst.max((a[i].distance(a[j]) - b[i].distance(b[j])).abs());
        }
    }
    worst
}

/// A deterministic spread of small vectors (no rand dependency for one test).
fn jitter(i: usize, scale: f32) -> Vec3 {
    let f = |k: usize| (((i * 7919 + k * 104_729) % 1000) as f32 / 1000.0 - 0.5) * scale;
    Vec3::new(f(1), f(2), f(3))
}

#[test]
fn a_body_at_rest_stays_at_rest() {
    let mut b = body(4, SoftSettings::default());
    for _ in 0..300 {
        b.step(H, Vec3::ZERO, |_, _, _| {}).unwrap();
    }
    let worst = b
        .positions()
        .iter()
        .zip(b.original_rest())
        .map(|(x, r)| x.distance(*r))
        .fold(0.0, f32::max);
    assert!(worst < 1e-5, "{worst}");
}

/// A body turned, moved and flying keeps its shape to rounding (the goals are where the
/// points are); spinning, it keeps its angular momentum and stretches only as a soft
/// body does under its centripetal load (bounded here by a tenth of a spacing).
#[test]
fn rigid_motion_stays_rigid() {
    let turn = Quat::from_euler(glam::EulerRot::XYZ, 0.3, 1.2, -0.7);
    for spin in [Vec3::ZERO, Vec3::new(0.5, 2.0, -1.0)] {
        let mut b = body(4, SoftSettings::default());
        let centre = b.centre_of_mass();
        let placed: Vec<Vec3> = b
            .positions()
            .iter()
            .map(|x| turn * (*x - centre) + Vec3::new(3.0, 1.0, -2.0))
            .collect();
        b.positions_mut().copy_from_slice(&placed);
        let c = b.centre_of_mass();
        for i in 0..placed.len() {
            b.velocities_mut()[i] = Vec3::new(1.0, 0.0, 0.5) + spin.cross(placed[i] - c);
        }
        let l0 = b.angular_momentum();
        for _ in 0..600 {
            b.step(H, Vec3::ZERO, |_, _, _| {}).unwrap();
        }
        let err = shape_error(b.positions(), b.original_rest());
        let l = b.angular_momentum();
        if spin == Vec3::ZERO {
            assert!(err < 1e-4 * b.spacing(), "{err}");
        } else {
            assert!(err < 0.1 * b.spacing(), "{err}");
            assert!(l.distance(l0) < 1e-3 * l0.length(), "{l0} -> {l}");
        }
    }
}

/// Free flight: a deformed, spinning body's linear and angular momentum are what they
/// were, through elastic and plastic motion and damping.
#[test]
fn free_flight_conserves_momentum() {
    let settings = SoftSettings {
        stiffness: 0.3,
        damping: 3.0,
        region: 1,
        plasticity: Some(Plasticity {
            yield_strain: 0.05,
            creep: 2.0,
            max: 0.5,
        }),
    };
    let mut b = body(4, settings);
    let n = b.positions().len();
    for i in 0..n {
        b.positions_mut()[i] += jitter(i, 0.3);
        b.velocities_mut()[i] = jitter(i + 500, 4.0) + Vec3::new(0.0, 0.0, 2.0);
    }
    let (p0, l0) = (b.linear_momentum(), b.angular_momentum());
    // Scales: the momentum of the motion, and its moment at the body's size.
    let p_scale = b.mass() * 2.0;
    let l_scale = p_scale * 2.0;
    for _ in 0..1000 {
        b.step(H, Vec3::ZERO, |_, _, _| {}).unwrap();
    }
    let (p1, l1) = (b.linear_momentum(), b.angular_momentum());
    assert!(p1.distance(p0) < 1e-4 * p_scale, "{p0} -> {p1}");
    assert!(l1.distance(l0) < 1e-3 * l_scale, "{l0} -> {l1}");
    // (It did deform, and came to a rigid spin.)
    assert!(b.rest() != b.original_rest());
}

/// Two runs from the same inputs, 1,000 steps with gravity, a floor and plasticity:
/// identical to the bit.
#[test]
fn the_same_inputs_give_the_same_result() {
    let run = || {
        let mut b = body(4, dentable(0.02));
        b.positions_mut().iter_mut().for_each(|p| p.y += 1.0);
        for _ in 0..1000 {
            b.step(H, Vec3::new(0.0, -9.81, 0.0), floor).unwrap();
        }
        (b.positions().to_vec(), b.rest().to_vec())
    };
    let (a, b) = (run(), run());
    let bits = |v: &[Vec3]| {
        v.iter()
            .flat_map(|p| p.to_array().map(f32::to_bits))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a.0), bits(&b.0));
    assert_eq!(bits(&a.1), bits(&b.1));
}

fn dentable(yield_strain: f32) -> SoftSettings {
    SoftSettings {
        stiffness: 0.4,
        damping: 4.0,
        region: 1,
        plasticity: Some(Plasticity {
            yield_strain,
            creep: 30.0,
            max: 0.6,
        }),
    }
}

/// The floor y = 0: a point below it goes back onto it, stops falling and slides with
/// friction.
fn floor(_: usize, x: &mut Vec3, v: &mut Vec3) {
    if x.y < 0.0 {
        x.y = 0.0;
        v.y = v.y.max(0.0);
        v.x *= 0.8;
        v.z *= 0.8;
    }
}

/// Dropped onto the floor at speed `speed`: (the largest squash, as the fraction of its
/// height it lost, the body).
fn drop(speed: f32, settings: SoftSettings) -> (f32, SoftLattice) {
    let mut b = body(4, settings);
    let height = 1.5; // 4 points 0.5 apart
    b.positions_mut().iter_mut().for_each(|p| p.y += 0.01);
    b.velocities_mut().fill(Vec3::new(0.0, -speed, 0.0));
    let mut squash = 0.0f32;
    for _ in 0..240 {
        b.step(H, Vec3::new(0.0, -9.81, 0.0), floor).unwrap();
        let (lo, hi) = b
            .positions()
            .iter()
            .fold((f32::MAX, f32::MIN), |(lo, hi), p| {
                (lo.min(p.y), hi.max(p.y))
            });
        squash = squash.max(1.0 - (hi - lo) / height);
        assert!(lo >= 0.0, "a point is below the floor");
    }
    (squash, b)
}

/// Lifted off the floor and left without gravity, the body takes its rest shape (up to
/// rigid motion): what is left of a hit is only its dent.
fn relaxed(mut b: SoftLattice) -> SoftLattice {
    for _ in 0..1200 {
        b.step(H, Vec3::ZERO, |_, _, _| {}).unwrap();
    }
    b
}

#[test]
fn squash_grows_with_impact_speed() {
    let elastic = SoftSettings {
        stiffness: 0.4,
        damping: 4.0,
        ..SoftSettings::default()
    };
    let squashes: Vec<f32> = [1.0, 2.0, 4.0, 8.0, 16.0]
        .iter()
        .map(|s| drop(*s, elastic).0)
        .collect();
    for w in squashes.windows(2) {
        assert!(w[1] > w[0], "{squashes:?}");
    }
    assert!(squashes[4] > 0.1, "{squashes:?}");
}

/// Below the yield, a hit leaves no trace: the rest shape is untouched and the body goes
/// back to it within 1e-4 of a spacing. Above it, a dent stays: the rest shape moved,
/// by at most `max` spacings, and the relaxed body shows it.
#[test]
fn a_soft_hit_wobbles_and_a_hard_hit_dents() {
    let (_, soft) = drop(1.0, dentable(0.3));
    assert_eq!(soft.rest(), soft.original_rest());
    let soft = relaxed(soft);
    let err = shape_error(soft.positions(), soft.original_rest());
    assert!(err < 1e-4 * soft.spacing(), "{err}");

    let (_, hard) = drop(12.0, dentable(0.3));
    let dent = hard
        .rest()
        .iter()
        .zip(hard.original_rest())
        .map(|(r, o)| r.distance(*o))
        .fold(0.0, f32::max);
    assert!(dent > 0.05 * hard.spacing(), "{dent}");
    assert!(dent <= 0.6 * hard.spacing() * (1.0 + 1e-5), "{dent}");
    let hard = relaxed(hard);
    assert!(shape_error(hard.positions(), hard.original_rest()) > 0.05 * hard.spacing());
    let err = shape_error(hard.positions(), hard.rest());
    assert!(err < 1e-4 * hard.spacing(), "{err}");
}

/// Held stretched by 1 + e along x for long, with one region covering the body (so every
/// point sees the same fit, which the symmetry keeps unrotated and centred): a point at
/// rest offset q from the centre is held e·|qₓ| from its rest place along x, so its rest
/// place creeps out by (e·|qₓ| − yield·s)⁺, at most max·s. Released, the body keeps
/// exactly that shape.
#[test]
fn a_held_stretch_leaves_the_dent_plasticity_predicts() {
    let (e, yield_strain) = (0.4, 0.1);
    for max in [1.0, 0.2] {
        let settings = SoftSettings {
            stiffness: 0.5,
            damping: 5.0,
            region: 10,
            plasticity: Some(Plasticity {
                yield_strain,
                creep: 5.0,
                max,
            }),
        };
        let mut b = body(3, settings);
        let s = b.spacing();
        let centre = Vec3::splat(0.5);
        let held: Vec<Vec3> = b
            .original_rest()
            .iter()
            .map(|p| centre + (*p - centre) * Vec3::new(1.0 + e, 1.0, 1.0))
            .collect();
        let pin = |i: usize, x: &mut Vec3, v: &mut Vec3| {
            *x = held[i];
            *v = Vec3::ZERO;
        };
        b.positions_mut().copy_from_slice(&held);
        for _ in 0..600 {
            b.step(H, Vec3::ZERO, pin).unwrap();
        }
        let want: Vec<Vec3> = b
            .original_rest()
            .iter()
            .map(|p| {
                let q = *p - centre;
                let creep = (e * q.x.abs() - yield_strain * s).max(0.0).min(max * s);
                *p + Vec3::X * creep * q.x.signum() * f32::from(q.x != 0.0)
            })
            .collect();
        for (got, want) in b.rest().iter().zip(&want) {
            assert!(got.distance(*want) < 1e-5, "max {max}: {got} vs {want}");
        }
        // Released, elastically (no more creep while it springs back), it keeps it.
        b.set_settings(SoftSettings {
            plasticity: None,
            ..settings
        })
        .unwrap();
        let b = relaxed(b);
        let err = shape_error(b.positions(), &want);
        assert!(err < 1e-4 * s, "max {max}: {err}");
    }
}

#[test]
fn bad_input_is_refused_with_what_is_wrong() {
    let n = 8;
    let rest = grid(2, 1.0, Vec3::ZERO);
    let ok = SoftSettings::default();
    let make =
        |rest: Vec<Vec3>, masses: Vec<f32>, s| SoftLattice::new(UVec3::splat(2), rest, masses, s);
    let plastic = |yield_strain, creep, max| SoftSettings {
        plasticity: Some(Plasticity {
            yield_strain,
            creep,
            max,
        }),
        ..ok
    };
    for (settings, named) in [
        (
            SoftSettings {
                stiffness: f32::NAN,
                ..ok
            },
            "stiffness",
        ),
        (
            SoftSettings {
                stiffness: 1.5,
                ..ok
            },
            "stiffness",
        ),
        (
            SoftSettings {
                damping: -1.0,
                ..ok
            },
            "damping",
        ),
        (SoftSettings { region: 0, ..ok }, "region"),
        (plastic(-0.1, 1.0, 0.5), "plasticity.yield_strain"),
        (plastic(0.1, -2.0, 0.5), "plasticity.creep"),
        (plastic(0.1, 1.0, f32::INFINITY), "plasticity.max"),
    ] {
        match make(rest.clone(), vec![1.0; n], settings) {
            Err(SoftError::BadSetting { what, .. }) => assert_eq!(what, named),
            other => panic!("{settings:?}: {other:?}"),
        }
    }
    let mut masses = vec![1.0; n];
    masses[3] = 0.0;
    assert_eq!(
        make(rest.clone(), masses, ok).unwrap_err(),
        SoftError::BadMass {
            index: 3,
            value: 0.0
        }
    );
    let mut bad_rest = rest.clone();
    bad_rest[5].z = f32::NAN;
    assert_eq!(
        make(bad_rest, vec![1.0; n], ok).unwrap_err(),
        SoftError::BadRest { index: 5 }
    );
    assert!(matches!(
        make(vec![Vec3::ONE; n], vec![1.0; n], ok),
        Err(SoftError::BadRest { .. })
    ));
    assert!(matches!(
        make(rest.clone(), vec![1.0; 7], ok),
        Err(SoftError::Counts { masses: 7, .. })
    ));
    // A bad step or setting changes nothing.
    let mut b = make(rest.clone(), vec![1.0; n], ok).unwrap();
    b.velocities_mut()[0] = Vec3::X;
    for h in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        assert!(matches!(
            b.step(h, Vec3::ZERO, |_, _, _| {}),
            Err(SoftError::BadStep(_))
        ));
    }
    assert_eq!(b.positions(), &rest[..]);
    assert!(
        b.set_settings(SoftSettings {
            damping: f32::NAN,
            ..ok
        })
        .is_err()
    );
    assert_eq!(b.settings(), &ok);
    assert!(
        SoftError::BadMass {
            index: 3,
            value: 0.0
        }
        .to_string()
        .contains("point 3")
    );
}

/// An impulse shared by basis weights moves the body by J in all, most where it lands.
#[test]
fn an_impulse_gives_its_momentum_by_the_weights() {
    let mut b = body(2, SoftSettings::default());
    let j = Vec3::new(0.0, -3.0, 1.0);
    b.apply_impulse(&[(0, 0.5), (1, 0.25), (2, 0.25)], j);
    assert!(b.linear_momentum().distance(j) < 1e-6);
    assert_eq!(b.velocities()[0], j * 0.5);
    assert_eq!(b.velocities()[7], Vec3::ZERO);
}

/// In a rigid body's frame: after a hit on one corner and `remove_rigid_motion`, no
/// momentum or angular momentum is left, and what is left is the hit corner moving
/// against the rest (the squash); points moved as a whole go back onto the rest shape's
/// centre of mass.
#[test]
fn removing_the_rigid_motion_leaves_the_squash() {
    let mut b = body(3, SoftSettings::default());
    let c0 = b.centre_of_mass();
    let turn = Quat::from_rotation_y(0.05);
    for x in b.positions_mut() {
        *x = turn * (*x - c0) + c0 + Vec3::new(0.1, -0.2, 0.05);
    }
    b.positions_mut()[5] += turn * Vec3::X * 0.3;
    let j = Vec3::new(0.0, 2.7, 0.0);
    b.apply_impulse(&[(0, 1.0)], j);
    b.remove_rigid_motion();
    assert!(
        b.linear_momentum().length() < 1e-5,
        "{}",
        b.linear_momentum()
    );
    let c = b.centre_of_mass();
    let l = b
        .positions()
        .iter()
        .zip(b.velocities())
        .fold(Vec3::ZERO, |s, (x, v)| s + (*x - c).cross(*v));
    assert!(l.length() < 1e-5, "{l}");
    // Point 0 is the corner (0, 0, 0): it moves against the others.
    let (v0, others) = (b.velocities()[0], b.velocities()[13]);
    assert!(v0.y > 2.0 && (v0 - others).y > 2.0, "{v0} {others}");
    assert!(b.centre_of_mass().distance(c0) < 1e-6);
    // The whole was moved and turned back; point 5 keeps (nearly: it pulls the best fit
    // its way a little) its own offset from the others, turned back too.
    let d = b.positions()[5] - b.positions()[4] - (b.rest()[5] - b.rest()[4]);
    assert!(d.distance(Vec3::X * 0.3) < 0.02, "{d}");
    let far = b.positions()[26] - b.rest()[26];
    assert!(far.length() < 0.02, "{far}");
}

/// Points are in `Lattice::points` order, k fastest: on a 2×3×5 lattice the regions of
/// half-width 1 hold exactly the index-space neighbours of that order (a wrong order
/// would pair points that are far apart, and a pulled corner would drag the far side).
#[test]
fn points_are_in_the_lattices_order() {
    let dims = UVec3::new(2, 3, 5);
    let lattice = ffd_core::Lattice::new(
        ffd_core::Frame::from_aabb(Vec3::ZERO, Vec3::new(1.0, 2.0, 4.0)).unwrap(),
        dims - UVec3::ONE,
    )
    .unwrap();
    let rest = lattice.points().to_vec();
    let mut b =
        SoftLattice::new(dims, rest.clone(), vec![1.0; 30], SoftSettings::default()).unwrap();
    // The rest spacing is the lattice's (1 along every axis), which only the right order
    // gives (the wrong one measures neighbours across rows).
    assert!((b.spacing() - 1.0).abs() < 1e-6, "{}", b.spacing());
    // Pull the corner (0, 0, 0) and step once: the far corner (1, 2, 4) shares no region
    // with it, so it only takes the body's rigid share (damping leaves rigid motion be):
    // a hundred-thousandth of the corner's speed here.
    b.positions_mut()[0] -= Vec3::splat(0.3);
    b.step(H, Vec3::ZERO, |_, _, _| {}).unwrap();
    let far = lattice.index_of(UVec3::new(1, 2, 4)).unwrap();
    let (corner, far) = (b.velocities()[0].length(), b.velocities()[far].length());
    assert!(corner > 1.0 && far < 1e-3 * corner, "{corner} {far}");
}
