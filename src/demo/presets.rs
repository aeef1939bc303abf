//! Deformations that show what FFD can do, as target positions for the control points.

use bevy::math::{Quat, Vec3};
use ffd_core::Lattice;

/// A named deformation of the lattice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Preset {
    /// Rotate each layer about the vertical axis, more towards the top.
    Twist,
    /// Shrink the top, keep the bottom.
    Taper,
    /// Bend the lattice along its first axis.
    Bend,
    /// Push the middle outwards.
    Bulge,
    /// The paper's figure: l = 1, m = 2, n = 3, with the middle of the lattice pulled
    /// out sideways and its top pushed in.
    Paper,
    /// Half the twist on the ball's lattice, and a second layer over its top: a lattice
    /// masked by a sphere, stacked after the first, its top pulled up (`demo::layers`).
    Layers,
}

impl Preset {
    /// All presets, in menu order.
    pub const ALL: [Preset; 6] = [
        Self::Twist,
        Self::Taper,
        Self::Bend,
        Self::Bulge,
        Self::Paper,
        Self::Layers,
    ];

    /// The lower-case name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Twist => "twist",
            Self::Taper => "taper",
            Self::Bend => "bend",
            Self::Bulge => "bulge",
            Self::Paper => "paper",
            Self::Layers => "layers",
        }
    }

    /// The preset called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Divisions the preset needs, if it needs particular ones.
    pub fn divisions(self) -> Option<bevy::math::UVec3> {
        (self == Self::Paper).then_some(bevy::math::UVec3::new(1, 2, 3))
    }

    /// Where every control point of `lattice` goes (by flat index), computed from the
    /// rest grid in lattice coordinates (s, t, u) so it works for any frame.
    pub fn targets(self, lattice: &Lattice) -> Vec<Vec3> {
        let f = lattice.frame();
        let axes = f.axes();
        let centre = f.world(Vec3::splat(0.5));
        let up = axes.y_axis.normalize_or(Vec3::Y);
        lattice
            .rest_points()
            .iter()
            .map(|&p| {
                let stu = f.local(p);
                let rel = p - centre;
                match self {
                    Self::Twist => Quat::from_axis_angle(up, 1.6 * (stu.y - 0.5)) * rel + centre,
                    Self::Layers => Quat::from_axis_angle(up, 0.8 * (stu.y - 0.5)) * rel + centre,
                    Self::Taper => {
                        let along = up * rel.dot(up);
                        along + (rel - along) * (1.25 - 0.8 * stu.y) + centre
                    }
                    Self::Bend => {
                        let x = stu.x - 0.5;
                        p + up * (0.9 * axes.y_axis.length() * x * x) - axes.x_axis * 0.1 * x
                    }
                    Self::Bulge => {
                        let along = up * rel.dot(up);
                        let side = rel - along;
                        let k = 1.0 + 0.7 * (std::f32::consts::PI * stu.y).sin();
                        along + side * k + centre
                    }
                    Self::Paper => {
                        // Middle layer (j = 1 of m = 2) pulled out along S, top layer pinched.
                        let mut q = p;
                        if (stu.y - 0.5).abs() < 1e-3 {
                            q += axes.x_axis * 0.45 * (stu.x - 0.5).signum();
                        }
                        if stu.y > 0.999 {
                            q -= axes.z_axis * 0.3 * (stu.z - 0.5);
                        }
                        q
                    }
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::UVec3;

    #[test]
    fn every_preset_moves_some_points_and_keeps_the_count() {
        let l =
            Lattice::from_aabb(Vec3::splat(-1.0), Vec3::splat(1.0), UVec3::new(1, 2, 3)).unwrap();
        for p in Preset::ALL {
            let t = p.targets(&l);
            assert_eq!(t.len(), l.point_count());
            assert!(
                t.iter()
                    .zip(l.rest_points())
                    .any(|(a, b)| (*a - *b).length() > 0.05),
                "{p:?}"
            );
            assert_eq!(Preset::from_name(p.name()), Some(p));
        }
    }

    /// Control points of the box [−1, 1]³ against each preset's formula worked by hand.
    #[test]
    fn presets_move_points_by_their_closed_forms() {
        let cube = |d| Lattice::from_aabb(Vec3::splat(-1.0), Vec3::splat(1.0), d).unwrap();
        let l = cube(UVec3::splat(2));
        let at = |p: Preset, ijk: UVec3| p.targets(&l)[l.index_of(ijk).unwrap()];
        let near = |a: Vec3, b: Vec3| assert!(a.abs_diff_eq(b, 1e-5), "{a} vs {b}");
        // Twist: layer t turns by 1.6 (t − ½) rad about +Y through the centre.
        let (c, s) = (0.8f32.cos(), 0.8f32.sin());
        near(
            at(Preset::Twist, UVec3::new(2, 2, 2)),
            Vec3::new(c + s, 1.0, c - s),
        );
        near(
            at(Preset::Twist, UVec3::new(2, 0, 2)),
            Vec3::new(c - s, -1.0, s + c),
        );
        near(
            at(Preset::Twist, UVec3::new(2, 1, 0)),
            Vec3::new(1.0, 0.0, -1.0),
        );
        // Taper: sideways × (1.25 − 0.8 t).
        near(
            at(Preset::Taper, UVec3::new(2, 2, 2)),
            Vec3::new(0.45, 1.0, 0.45),
        );
        near(
            at(Preset::Taper, UVec3::new(0, 0, 2)),
            Vec3::new(-1.25, -1.0, 1.25),
        );
        // Bend: up by 0.9·|T|·(s − ½)², back along S by 0.1·|S|·(s − ½) (|S| = |T| = 2).
        near(
            at(Preset::Bend, UVec3::new(2, 1, 1)),
            Vec3::new(0.9, 0.45, 0.0),
        );
        near(
            at(Preset::Bend, UVec3::new(0, 0, 2)),
            Vec3::new(-0.9, -0.55, 1.0),
        );
        near(
            at(Preset::Bend, UVec3::new(1, 2, 0)),
            Vec3::new(0.0, 1.0, -1.0),
        );
        // Bulge: sideways × (1 + 0.7 sin πt).
        near(
            at(Preset::Bulge, UVec3::new(2, 1, 2)),
            Vec3::new(1.7, 0.0, 1.7),
        );
        near(
            at(Preset::Bulge, UVec3::new(0, 2, 2)),
            Vec3::new(-1.0, 1.0, 1.0),
        );
        // The paper's figure on l, m, n = 1, 2, 3: the middle layer out by 0.45 |S|, the top
        // layer pinched by 0.3 |U| (u − ½).
        let paper = cube(UVec3::new(1, 2, 3));
        let at = |ijk: UVec3| Preset::Paper.targets(&paper)[paper.index_of(ijk).unwrap()];
        near(at(UVec3::new(1, 1, 0)), Vec3::new(1.9, 0.0, -1.0));
        near(at(UVec3::new(0, 1, 3)), Vec3::new(-1.9, 0.0, 1.0));
        near(at(UVec3::new(0, 2, 3)), Vec3::new(-1.0, 1.0, 0.7));
        near(
            at(UVec3::new(1, 2, 1)),
            Vec3::new(1.0, 1.0, -1.0 / 3.0 + 0.1),
        );
        near(at(UVec3::new(1, 0, 1)), Vec3::new(1.0, -1.0, -1.0 / 3.0));
    }
}
