//! Draws the figures of `docs/theory.md` from `ffd_core` itself, so the pictures cannot
//! drift from the code: `cargo run -p ffd_figures` writes `docs/figures/*.png` (run by
//! `docs/make_figures.sh`). The worked examples live in `scenes.rs`, which
//! `tests/theory.rs` shares through this crate's library.

use ffd_core::{AxisBasis, Lattice};
use ffd_figures::canvas::{BLACK, Canvas, GREY, PALETTE, Rgb};
use ffd_figures::scenes;
use glam::{UVec3, Vec2, Vec3};

mod bend_plots;
mod conics;
mod curve_plots;

const TICKS: [f32; 6] = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
const BLUE: Rgb = [31, 119, 180];
const RED: Rgb = [214, 39, 40];
const ORANGE: Rgb = [255, 127, 14];

/// Every basis function of one axis on [0, 1], with the rest parameters and (B-splines)
/// the knots.
fn plot_basis(name: &str, basis: AxisBasis, divisions: u32, title: &str) {
    let mut c =
        Canvas::new(700, 380, Vec2::new(0.0, -0.14), Vec2::new(1.0, 1.05)).with_right_margin(90.0);
    let spline = matches!(basis, AxisBasis::BSpline { .. });
    c.grid(&TICKS, &[0.25, 0.5, 0.75, 1.0]);
    let n = divisions as usize + 1;
    let samples: Vec<(f32, Vec<f32>)> = (0..=400)
        .map(|k| {
            let s = k as f32 / 400.0;
            let mut v = vec![0.0; n];
            basis.evaluate(divisions, s, &mut v, None);
            (s, v)
        })
        .collect();
    let mut legend = Vec::new();
    for i in 0..n {
        let color = PALETTE[i % PALETTE.len()];
        let pts: Vec<Vec2> = samples.iter().map(|(s, v)| Vec2::new(*s, v[i])).collect();
        c.polyline(&pts, 2.5, color);
        let f = if spline { "N" } else { "B" };
        legend.push((format!("{f}{i}"), color));
    }
    // Rest parameters: i/l (Bernstein) or the Greville abscissae (B-splines), on a row of
    // their own below the axis (on the curves they would read as data points).
    let row = -0.08;
    c.line(Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), 1.0, BLACK);
    for i in 0..n {
        let x = basis.rest_parameter(divisions, i as u32);
        c.ring(Vec2::new(x, row), 4.5, BLACK);
    }
    if spline {
        // Knots: a tick up from the axis, with the multiplicity at the clamped ends.
        let p = basis.degree(divisions);
        let count = divisions + p + 2;
        let knots: Vec<f32> = (0..count).map(|k| basis.knot(divisions, k)).collect();
        let mut k = 0;
        while k < knots.len() {
            let t = knots[k];
            let mult = knots[k..].iter().take_while(|x| **x == t).count();
            let px = c.to_px(Vec2::new(t, 0.0));
            c.line_px(px, px - Vec2::new(0.0, 14.0), 3.0, BLACK);
            if mult > 1 {
                // Beside the bar, on the inner side (clear of the end rings below).
                let inward = if t < 0.5 { 6.0 } else { -6.0 };
                c.text(
                    px + Vec2::new(inward, -4.0),
                    &format!("×{mult}"),
                    13.0,
                    Vec2::new(if t < 0.5 { 0.0 } else { 1.0 }, 1.0),
                    BLACK,
                );
            }
            k += mult;
        }
    }
    let ylabel = if spline { "N_i,p(s)" } else { "B_i(s)" };
    c.axes(&TICKS, &[0.0, 0.25, 0.5, 0.75, 1.0], "s", ylabel, title);
    let at = c.beside(Vec2::new(86.0, 0.0));
    c.legend(at, &legend);
    c.save(name);
}

/// The influence of the corner control point along the diagonal (s, s, s) of two
/// 8 × 8 × 8 lattices: the weight B₇(s)³ (Bernstein) against N₇,₃(s)³ (cubic B-spline), on
/// a log scale, where Bernstein's tiny but non-zero reach (4.8e-7 at the centre) shows and
/// the B-spline's exact zeros sit on the floor.
fn plot_corner_influence(name: &str) {
    let floor = -24.0;
    let mut c = Canvas::new(680, 380, Vec2::new(0.0, floor), Vec2::new(1.0, 1.0));
    let yticks = [-24.0, -20.0, -16.0, -12.0, -8.0, -4.0, 0.0];
    c.grid(&TICKS, &yticks);
    for (basis, color) in [
        (AxisBasis::Bernstein, BLUE),
        (AxisBasis::CUBIC_BSPLINE, RED),
    ] {
        let l = scenes::cube(7, basis);
        let corner = l.index_of(UVec3::splat(7)).expect("in range");
        let mut r = vec![0.0f64; l.point_count()];
        let pts: Vec<Vec2> = (0..=400)
            .filter_map(|k| {
                let s = k as f32 / 400.0;
                // Lifting the corner by 1 lifts (s, s, s) by its weight there, R_corner, which
                // `influence` gives in f64 (an f32 difference of positions would lose it).
                l.influence(Vec3::splat(s), &mut r)
                    .expect("one entry per point");
                let lift = r[corner];
                // The B-spline's exact zeros on the floor; a non-zero lift below the plot
                // is left out (the curve leaves through the bottom edge), and so is
                // Bernstein's one zero, at s = 0 itself, so that no line joins it.
                if lift <= 0.0 {
                    (basis != AxisBasis::Bernstein).then_some(Vec2::new(s, floor))
                } else {
                    let y = lift.log10() as f32;
                    (y > floor + 0.5).then_some(Vec2::new(s, y))
                }
            })
            .collect();
        c.polyline(&pts, 2.5, color);
    }
    for (s, what) in [(0.5, "s = 0.5: the centre"), (0.9, "s = 0.9")] {
        c.dashed(Vec2::new(s, floor), Vec2::new(s, 1.0), 1.0, GREY);
        c.label(
            Vec2::new(s - 0.01, -20.0),
            what,
            12.0,
            Vec2::new(1.0, 0.0),
            GREY,
        );
    }
    c.axes(
        &TICKS,
        &yticks,
        "s: the point (s, s, s)",
        "log10 of the lift",
        "P777 lifted by 1: rise of (s, s, s), l = m = n = 7",
    );
    let at = c.to_px(Vec2::new(0.0, 1.0)) + Vec2::new(300.0, 4.0);
    c.legend(
        at,
        &[
            ("Bernstein, degree 7".into(), BLUE),
            ("cubic B-spline (exact 0: on the floor)".into(), RED),
        ],
    );
    c.save(name);
}

/// Draws the slice u = ½ of a lattice: the image of a regular 20 × 20 grid (blue), the
/// control net (grey lines between the red control points).
fn slice(c: &mut Canvas, lattice: &Lattice) {
    let f = lattice.frame();
    let to2 = |p: Vec3| Vec2::new(p.x, p.y);
    let lines = 20;
    for k in 0..=lines {
        let a = k as f32 / lines as f32;
        let row: Vec<Vec2> = (0..=100)
            .map(|i| to2(lattice.deform_point(f.world(Vec3::new(i as f32 / 100.0, a, 0.5)))))
            .collect();
        let col: Vec<Vec2> = (0..=100)
            .map(|i| to2(lattice.deform_point(f.world(Vec3::new(a, i as f32 / 100.0, 0.5)))))
            .collect();
        c.polyline(&row, 1.3, [120, 170, 215]);
        c.polyline(&col, 1.3, [120, 170, 215]);
    }
    let d = lattice.point_dims();
    for i in 0..d.x {
        for j in 0..d.y {
            let p = to2(lattice.point(UVec3::new(i, j, 0)));
            if i + 1 < d.x {
                c.line(p, to2(lattice.point(UVec3::new(i + 1, j, 0))), 1.5, GREY);
            }
            if j + 1 < d.y {
                c.line(p, to2(lattice.point(UVec3::new(i, j + 1, 0))), 1.5, GREY);
            }
        }
    }
    for i in 0..d.x {
        for j in 0..d.y {
            c.dot(to2(lattice.point(UVec3::new(i, j, 0))), 4.5, RED);
        }
    }
}

/// A slice figure: the deformed grid and net, the pulled point's rest position (ring)
/// and move (arrow), the weight if any.
fn deformed_grid(name: &str, lattice: &Lattice, pulled: UVec3, title: &str, weight: Option<f32>) {
    deformed_grid_over(name, lattice, pulled, title, weight, false);
}

/// How far each rest point moved, on a log scale: pale yellow at 1e-8, dark red at 0.1,
/// white where it did not move at all.
fn move_color(d: f32) -> Rgb {
    if d <= 0.0 {
        return [255, 255, 255];
    }
    let t = ((d.log10() + 8.0) / 7.0).clamp(0.0, 1.0);
    let mix = |a: f32, b: f32| (a + (b - a) * t) as u8;
    [mix(255.0, 140.0), mix(245.0, 20.0), mix(200.0, 20.0)]
}

/// [`deformed_grid`], optionally over a map of how far each rest point of the slice
/// moved (log scale, with its colour bar): where the point is that small moves are not
/// zero.
fn deformed_grid_over(
    name: &str,
    lattice: &Lattice,
    pulled: UVec3,
    title: &str,
    weight: Option<f32>,
    moves: bool,
) {
    let mut c = Canvas::new(520, 560, Vec2::splat(-0.2), Vec2::splat(1.3)).with_equal_aspect();
    if moves {
        c = c.with_right_margin(90.0);
        paint_slice(&mut c, lattice, 160, |p| {
            move_color(lattice.deform_point(p).distance(p))
        });
        let top = c.beside(Vec2::ZERO);
        // Every decade, evenly spaced on the log scale.
        let ticks: Vec<(f32, String)> = (-8..=-1).map(|e| (e as f32, format!("1e{e}"))).collect();
        c.colorbar(
            top + Vec2::new(14.0, 28.0),
            top + Vec2::new(30.0, 308.0),
            (-8.0, -1.0),
            &ticks,
            "|move|",
            |e| move_color(10f32.powf(e)),
        );
    }
    slice(&mut c, lattice);
    let to2 = |p: Vec3| Vec2::new(p.x, p.y);
    let rest = to2(lattice.rest_point(pulled));
    let moved = to2(lattice.point(pulled));
    c.ring(rest, 7.0, BLACK);
    c.arrow(rest, moved, 2.0, BLACK);
    if let Some(w) = weight {
        c.ring(moved, 10.0, [148, 103, 189]);
        c.label(
            moved + Vec2::new(0.06, 0.0),
            &format!("w = {w}"),
            15.0,
            Vec2::new(0.0, 0.5),
            [148, 103, 189],
        );
    }
    let ticks = [0.0, 0.25, 0.5, 0.75, 1.0];
    c.axes(&ticks, &ticks, "x", "y", title);
    let at = c.beside(Vec2::new(-4.0, 4.0));
    c.legend(
        at,
        &[
            ("control net".into(), GREY),
            ("image of a regular grid".into(), [120, 170, 215]),
            (
                format!("P{}{}: rest (ring) → moved", pulled.x, pulled.y),
                BLACK,
            ),
        ],
    );
    c.save(name);
}

/// The volume view's colours: white at 1, blue below, red above (log2 scale, full blue at
/// `lo` and full red at `hi`, the data's range), black at or below 0.
fn det_color(det: f32, (lo, hi): (f32, f32)) -> Rgb {
    if det <= 0.0 {
        return [0, 0, 0];
    }
    let l = det.log2();
    let t = if l < 0.0 {
        -(l / lo.log2().min(-1e-6))
    } else {
        l / hi.log2().max(1e-6)
    }
    .clamp(-1.0, 1.0);
    if t < 0.0 {
        [(255.0 * (1.0 + t)) as u8, (255.0 * (1.0 + t)) as u8, 255]
    } else {
        [255, (255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - t)) as u8]
    }
}

/// Paints the rest slice u = ½ of `lattice` (a lattice on the unit cube, so that (s, t)
/// are the plot's coordinates) in `n` × `n` cells, each by `color` of its centre's rest
/// point.
fn paint_slice(c: &mut Canvas, lattice: &Lattice, n: u32, color: impl Fn(Vec3) -> Rgb) {
    let f = lattice.frame();
    let cell = 1.0 / n as f32;
    for y in 0..n {
        for x in 0..n {
            let lo = Vec2::new(x as f32, y as f32) * cell;
            let stu = Vec3::new(lo.x + 0.5 * cell, lo.y + 0.5 * cell, 0.5);
            c.fill(lo, lo + Vec2::splat(cell), color(f.world(stu)));
        }
    }
}

/// det(J) over the slice u = ½ of the rest domain, with a colour bar.
fn det_heat_map(name: &str, lattice: &Lattice) {
    let mut c = Canvas::new(600, 520, Vec2::splat(0.0), Vec2::splat(1.0))
        .with_right_margin(80.0)
        .with_equal_aspect();
    let range = scenes::det_range(lattice);
    paint_slice(&mut c, lattice, scenes::DET_CELLS, |p| {
        det_color(lattice.jacobian(p).determinant(), range)
    });
    let rest = lattice.rest_point(scenes::PULLED);
    let moved = lattice.point(scenes::PULLED);
    c.ring(Vec2::new(rest.x, rest.y), 7.0, BLACK);
    c.arrow(
        Vec2::new(rest.x, rest.y),
        Vec2::new(moved.x, moved.y),
        2.0,
        BLACK,
    );
    // At the arrow: left of its middle (the plot ends close on its right).
    c.label(
        Vec2::new(0.5 * (rest.x + moved.x) - 0.025, 0.5 * (rest.y + moved.y)),
        "P21: rest → moved",
        13.0,
        Vec2::new(1.0, 0.0),
        BLACK,
    );
    let ticks = [0.0, 0.25, 0.5, 0.75, 1.0];
    c.axes(
        &ticks,
        &ticks,
        "s",
        "t",
        "det J over the rest slice u = 1/2 (P21 pulled)",
    );
    let top = c.beside(Vec2::ZERO);
    // The colours are a log2 scale (see `det_color`): so is the bar, with its ticks at
    // their logarithms.
    let ticks: Vec<(f32, String)> = [range.0, 0.8, 0.9, 1.0, 1.1, 1.25, range.1]
        .iter()
        .filter(|v| (range.0..=range.1).contains(*v))
        .map(|v| (v.log2(), format!("{v:.2}")))
        .collect();
    c.colorbar(
        top + Vec2::new(14.0, 28.0),
        top + Vec2::new(30.0, 308.0),
        (range.0.log2(), range.1.log2()),
        &ticks,
        "det J",
        |l| det_color(l.exp2(), range),
    );
    c.save(name);
}

/// Direct manipulation: the object (a circle), the grabbed point and its target, the
/// least-norm control-point moves, with and without the left column pinned.
fn direct_manipulation(name: &str, pinned: bool) {
    let lattice = scenes::dragged(pinned);
    let rest = scenes::slice_lattice(scenes::BERNSTEIN, None, false);
    let mut c = Canvas::new(780, 560, Vec2::new(-0.2, -0.2), Vec2::new(1.45, 1.3))
        .with_right_margin(230.0)
        .with_equal_aspect();
    slice(&mut c, &lattice);
    let circle = |l: &Lattice| -> Vec<Vec2> {
        (0..=200)
            .map(|k| {
                let a = k as f32 / 200.0 * std::f32::consts::TAU;
                let p = l.deform_point(Vec3::new(0.5 + 0.3 * a.cos(), 0.5 + 0.3 * a.sin(), 0.5));
                Vec2::new(p.x, p.y)
            })
            .collect()
    };
    c.polyline(&circle(&rest), 2.0, ORANGE);
    c.polyline(&circle(&lattice), 3.0, [44, 160, 44]);
    for i in 0..lattice.point_count() {
        let ijk = lattice.ijk_of(i);
        if ijk.z != 0 {
            continue;
        }
        let (a, b) = (rest.points()[i], lattice.points()[i]);
        if a.distance(b) > 1e-3 {
            c.arrow(Vec2::new(a.x, a.y), Vec2::new(b.x, b.y), 1.5, RED);
        }
        if pinned && scenes::pinned_near().contains(&ijk) {
            c.ring(Vec2::new(a.x, a.y), 8.0, BLUE);
        }
    }
    let (p, q) = (scenes::GRAB, scenes::GRAB_TARGET);
    c.ring(Vec2::new(p.x, p.y), 6.0, BLACK);
    c.arrow(Vec2::new(p.x, p.y), Vec2::new(q.x, q.y), 2.0, BLACK);
    let title = if pinned {
        "Drag X to Y, P31 and P32 pinned (blue)"
    } else {
        "Drag X to Y: least-norm control-point moves"
    };
    let ticks = [0.0, 0.25, 0.5, 0.75, 1.0];
    c.axes(&ticks, &ticks, "x", "y", title);
    // Beside the plot, so that it covers neither the moved points nor their arrows.
    let at = c.beside(Vec2::new(226.0, 0.0));
    let mut entries = vec![
        ("object at rest".into(), ORANGE),
        ("object deformed".into(), [44, 160, 44]),
        ("X → Y (grabbed point)".into(), BLACK),
        ("control-point moves".into(), RED),
        ("control net (deformed)".into(), GREY),
        ("image of a regular grid".into(), [120, 170, 215]),
    ];
    if pinned {
        entries.push(("pinned control points".into(), BLUE));
    }
    c.legend(at, &entries);
    c.save(name);
}

/// The sphere's enclosed volume as its lattice corner is pulled, free and with
/// `preserve_volume` (the pulled corner pinned).
fn volume_plot(name: &str) {
    let (p, t) = scenes::sphere(scenes::SPHERE_RINGS, scenes::SPHERE_SEGMENTS);
    let rest = ffd_core::mesh_volume(&p, &t);
    let mut c = Canvas::new(680, 360, Vec2::new(0.0, 97.5), Vec2::new(1.0, 120.0));
    let xt = TICKS;
    let yt = [100.0, 105.0, 110.0, 115.0, 120.0];
    c.grid(&xt, &yt);
    let mut free = Vec::new();
    let mut kept = Vec::new();
    for k in 0..=40 {
        let d = k as f32 * 0.025;
        let mut l = scenes::sphere_lattice(d);
        free.push(Vec2::new(
            d,
            scenes::deformed_volume(&l, &p, &t) / rest * 100.0,
        ));
        l.preserve_volume(&p, &t, rest, &scenes::bulged()).unwrap();
        kept.push(Vec2::new(
            d,
            scenes::deformed_volume(&l, &p, &t) / rest * 100.0,
        ));
    }
    c.polyline(&free, 2.5, RED);
    c.polyline(&kept, 2.5, BLUE);
    c.axes(
        &xt,
        &yt,
        "d: the 8 interior points pushed out by the factor 1 + d",
        "volume, % of rest",
        "Unit sphere in a 4x4x4 lattice: enclosed volume",
    );
    let at = c.to_px(Vec2::new(0.0, 120.0)) + Vec2::new(300.0, 4.0);
    c.legend(
        at,
        &[
            ("free".into(), RED),
            ("preserve_volume (those 8 pinned)".into(), BLUE),
        ],
    );
    c.save(name);
}

fn main() {
    std::fs::create_dir_all("docs/figures").expect("docs/figures");
    plot_basis(
        "bernstein_basis_3",
        AxisBasis::Bernstein,
        3,
        "Bernstein basis, degree 3 (rings: rest parameters i/3)",
    );
    plot_basis(
        "bernstein_basis_6",
        AxisBasis::Bernstein,
        6,
        "Bernstein basis, degree 6 (rings: i/6)",
    );
    plot_basis(
        "bspline_basis_cubic_7",
        AxisBasis::CUBIC_BSPLINE,
        7,
        "Cubic B-spline, 8 functions (bars: knots; rings: Greville)",
    );
    plot_corner_influence("corner_influence_7");
    curve_plots::plot_casteljau("bezier_casteljau");
    curve_plots::plot_bspline_curve("bspline_curve");
    bend_plots::plot_bend_sides();
    conics::plot_conics("conics");
    deformed_grid(
        "grid_bernstein",
        &scenes::slice_lattice(scenes::BERNSTEIN, None, true),
        scenes::PULLED,
        "Bernstein 4x4",
        None,
    );
    deformed_grid(
        "grid_bspline",
        &scenes::slice_lattice(scenes::QUADRATIC, None, true),
        scenes::PULLED,
        "Quadratic B-spline 4x4",
        None,
    );
    deformed_grid(
        "grid_nurbs",
        &scenes::slice_lattice(scenes::BERNSTEIN, Some(scenes::SLICE_WEIGHT), true),
        scenes::PULLED,
        "Rational Bernstein, w = 4",
        Some(scenes::SLICE_WEIGHT),
    );
    deformed_grid_over(
        "grid_local_bernstein",
        &scenes::local_lattice(AxisBasis::Bernstein),
        UVec3::new(2, 2, 0),
        "Bernstein 8x8: P22 moves everything",
        None,
        true,
    );
    deformed_grid_over(
        "grid_local_bspline",
        &scenes::local_lattice(AxisBasis::CUBIC_BSPLINE),
        UVec3::new(2, 2, 0),
        "Cubic B-spline 8x8: only near P22",
        None,
        true,
    );
    det_heat_map(
        "det_bernstein",
        &scenes::slice_lattice(scenes::BERNSTEIN, None, true),
    );
    direct_manipulation("direct_free", false);
    direct_manipulation("direct_pinned", true);
    volume_plot("volume_sphere");
}
