//! The side views of the demo's `bend` (docs/theory.md, "The demo's bend under the three
//! bases"): the lattice seen along U, where the bend, which moves every control point by a
//! function of s alone, projects every layer u onto the same picture.

use ffd_core::Lattice;
use ffd_figures::canvas::{BLACK, Canvas, GREY, Rgb};
use ffd_figures::scenes;
use glam::{UVec3, Vec2, Vec3};

const GRID: Rgb = [120, 170, 215];
const BALL: Rgb = [255, 127, 14];
const RED: Rgb = [214, 39, 40];
const PURPLE: Rgb = [148, 103, 189];

/// One side view: the rest box (dashed), the image of a regular grid of the rest slice
/// u = ½ (blue), the ball's outline (orange: the image of its silhouette, the unit circle),
/// the control net (grey, red points), where each control point's rest position goes
/// (rings), and the largest gap between the two (black, labelled). With a weight, the
/// weighted top layer is marked (purple).
pub fn plot_bend_side(name: &str, lattice: &Lattice, title: &str, top_weight: Option<f32>) {
    let mut c = Canvas::new(760, 600, Vec2::new(-1.45, -1.4), Vec2::new(1.45, 1.95))
        .with_right_margin(260.0)
        .with_equal_aspect();
    let f = lattice.frame();
    let to2 = |p: Vec3| Vec2::new(p.x, p.y);
    let (lo, hi) = (to2(f.world(Vec3::ZERO)), to2(f.world(Vec3::ONE)));
    for (a, b) in [
        (lo, Vec2::new(hi.x, lo.y)),
        (Vec2::new(hi.x, lo.y), hi),
        (hi, Vec2::new(lo.x, hi.y)),
        (Vec2::new(lo.x, hi.y), lo),
    ] {
        c.dashed(a, b, 1.0, GREY);
    }
    let lines = 12;
    for k in 0..=lines {
        let a = k as f32 / lines as f32;
        let along = |stu: &dyn Fn(f32) -> Vec3| -> Vec<Vec2> {
            (0..=100)
                .map(|i| to2(lattice.deform_point(f.world(stu(i as f32 / 100.0)))))
                .collect()
        };
        c.polyline(&along(&|x| Vec3::new(x, a, 0.5)), 1.2, GRID);
        c.polyline(&along(&|x| Vec3::new(a, x, 0.5)), 1.2, GRID);
    }
    let ball: Vec<Vec2> = (0..=200)
        .map(|k| {
            let a = k as f32 / 200.0 * std::f32::consts::TAU;
            to2(lattice.deform_point(Vec3::new(a.cos(), a.sin(), 0.0)))
        })
        .collect();
    c.polyline(&ball, 3.0, BALL);
    let d = lattice.point_dims();
    let at = |i: u32, j: u32| to2(lattice.point(UVec3::new(i, j, 0)));
    for i in 0..d.x {
        for j in 0..d.y {
            if i + 1 < d.x {
                c.line(at(i, j), at(i + 1, j), 1.5, GREY);
            }
            if j + 1 < d.y {
                c.line(at(i, j), at(i, j + 1), 1.5, GREY);
            }
        }
    }
    for i in 0..d.x {
        for j in 0..d.y {
            let ijk = UVec3::new(i, j, 0);
            c.dot(at(i, j), 4.5, RED);
            c.ring(
                to2(lattice.deform_point(lattice.rest_point(ijk))),
                4.0,
                BLACK,
            );
            if top_weight.is_some() && j == d.y - 1 {
                c.ring(at(i, j), 9.0, PURPLE);
            }
        }
    }
    let (worst, gap) = scenes::largest_gap(lattice);
    let (p, image) = (
        to2(lattice.points()[worst]),
        to2(lattice.deform_point(lattice.rest_points()[worst])),
    );
    c.line(p, image, 3.0, BLACK);
    let ticks = [-1.0, -0.5, 0.0, 0.5, 1.0, 1.5];
    c.axes(&ticks, &ticks, "x (along S)", "y (up, along T)", title);
    // Beside the plot, so that it covers nothing drawn.
    let at = c.beside(Vec2::new(256.0, 0.0));
    let mut legend = vec![
        ("control net (red points)".to_string(), GREY),
        ("image of the rest grid".into(), GRID),
        ("the ball's outline".into(), BALL),
        ("rings: rest points' images".into(), BLACK),
        (format!("largest gap: {gap:.3}"), BLACK),
    ];
    if let Some(w) = top_weight {
        legend.push((format!("weight {w} (top layer)"), PURPLE));
    }
    c.legend(at, &legend);
    c.save(name);
}

/// The three side views, on the lattices the demo's `--basis` gives.
pub fn plot_bend_sides() {
    use ffd_core::AxisBasis;
    let cases = [
        (
            "bernstein",
            3,
            AxisBasis::Bernstein,
            None,
            "bend, Bernstein 4x4x4",
        ),
        (
            "bspline",
            5,
            AxisBasis::CUBIC_BSPLINE,
            None,
            "bend, cubic B-spline 6x6x6",
        ),
        (
            "nurbs",
            3,
            AxisBasis::Bernstein,
            Some(3.0),
            "bend, top layer weight 3",
        ),
    ];
    for (name, divisions, basis, weight, title) in cases {
        let l = scenes::bend_lattice(divisions, basis, weight);
        plot_bend_side(&format!("demo_bend_side_{name}"), &l, title, weight);
    }
}
