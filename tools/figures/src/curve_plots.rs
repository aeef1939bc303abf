//! The curve figures of docs/theory.md §2–§3: a Bézier curve with de Casteljau's
//! construction, and a B-spline curve with its knots and its Bézier pieces.

use ffd_figures::canvas::{BLACK, Canvas, GREY, PALETTE};
use ffd_figures::curves::{
    BEZIER_POLYGON, CASTELJAU_T, SPLINE_DEGREE, SPLINE_POLYGON, bezier_pieces, casteljau,
    spline_knots, spline_point,
};
use glam::Vec2;

const TICKS: [f32; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];
const CURVE: [u8; 3] = [31, 119, 180];

/// The cubic Bézier curve, its control polygon and de Casteljau's triangle at t = 0.4:
/// each level's points on the segments of the level before, the last one on the curve.
pub fn plot_casteljau(name: &str) {
    let mut c = Canvas::new(620, 400, Vec2::new(-0.08, -0.1), Vec2::new(1.08, 1.12))
        .with_right_margin(210.0)
        .with_equal_aspect();
    c.grid(&TICKS, &TICKS);
    let curve: Vec<Vec2> = (0..=200)
        .map(|k| {
            let levels = casteljau(&BEZIER_POLYGON, k as f32 / 200.0);
            levels[levels.len() - 1][0]
        })
        .collect();
    c.polyline(&BEZIER_POLYGON, 1.5, GREY);
    c.polyline(&curve, 3.0, CURVE);
    let levels = casteljau(&BEZIER_POLYGON, CASTELJAU_T);
    let colors = [PALETTE[2], PALETTE[4], PALETTE[0]];
    for (r, level) in levels.iter().enumerate().skip(1) {
        let color = colors[(r - 1) % colors.len()];
        if level.len() > 1 {
            c.polyline(level, 1.5, color);
        }
        for q in level {
            c.dot(*q, 4.0, color);
        }
    }
    for (i, p) in BEZIER_POLYGON.iter().enumerate() {
        c.ring(*p, 5.0, BLACK);
        let below = if i == 0 || i == 3 { -0.05 } else { 0.05 };
        c.label(
            *p + Vec2::new(0.0, below),
            &format!("P{i}"),
            14.0,
            Vec2::new(0.5, 0.5),
            BLACK,
        );
    }
    let point = levels[levels.len() - 1][0];
    c.ring(point, 8.0, BLACK);
    c.label(
        point + Vec2::new(0.04, -0.04),
        "C(0.4)",
        14.0,
        Vec2::new(0.0, 0.5),
        BLACK,
    );
    c.axes(
        &TICKS,
        &TICKS,
        "x",
        "y",
        "Cubic Bézier curve, de Casteljau at s = 0.4",
    );
    let at = c.beside(Vec2::new(206.0, 0.0));
    c.legend(
        at,
        &[
            ("curve C(s)".into(), CURVE),
            ("control polygon".into(), GREY),
            ("level 1 (3 points)".into(), colors[0]),
            ("level 2 (2 points)".into(), colors[1]),
            ("level 3: C(0.4)".into(), colors[2]),
        ],
    );
    c.save(name);
}

/// The clamped cubic B-spline curve on seven points: its polygon, the points C(t_k) at
/// the knots, each span in its own colour, and each span's Bézier net (from knot
/// insertion) as squares.
pub fn plot_bspline_curve(name: &str) {
    let mut c = Canvas::new(700, 400, Vec2::new(-0.08, -0.08), Vec2::new(1.14, 1.12))
        .with_right_margin(250.0)
        .with_equal_aspect();
    c.grid(&TICKS, &TICKS);
    let p = SPLINE_DEGREE;
    let knots = spline_knots(SPLINE_POLYGON.len(), p);
    let mut interior: Vec<f32> = knots.clone();
    interior.dedup();
    c.polyline(&SPLINE_POLYGON, 1.5, GREY);
    let pieces = bezier_pieces(&SPLINE_POLYGON, p);
    for (k, (net, w)) in pieces.iter().zip(interior.windows(2)).enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let span: Vec<Vec2> = (0..=80)
            .map(|n| spline_point(&SPLINE_POLYGON, p, w[0] + (w[1] - w[0]) * n as f32 / 80.0))
            .collect();
        c.polyline(&span, 3.0, color);
        c.polyline(net, 1.0, color);
        for q in net {
            let px = c.to_px(*q);
            for d in [Vec2::new(-3.5, -3.5), Vec2::new(3.5, 3.5)] {
                c.line_px(px + Vec2::new(d.x, -d.y), px + d, 1.0, color);
                c.line_px(px + Vec2::new(-d.x, d.y), px + d, 1.0, color);
            }
        }
    }
    for t in &interior {
        let q = spline_point(&SPLINE_POLYGON, p, *t);
        c.dot(q, 5.0, BLACK);
        c.label(
            q + Vec2::new(0.025, -0.03),
            &format!("s = {t}"),
            12.0,
            Vec2::new(0.0, 0.0),
            BLACK,
        );
    }
    for (i, q) in SPLINE_POLYGON.iter().enumerate() {
        c.ring(*q, 5.0, BLACK);
        // Left of the point, but the last one right of it (clear of the curve's end).
        let last = i + 1 == SPLINE_POLYGON.len();
        c.label(
            *q + Vec2::new(if last { 0.03 } else { -0.03 }, 0.0),
            &format!("P{i}"),
            13.0,
            Vec2::new(if last { 0.0 } else { 1.0 }, 0.5),
            BLACK,
        );
    }
    c.axes(
        &TICKS,
        &TICKS,
        "x",
        "y",
        "Clamped cubic B-spline, 7 points, 4 spans",
    );
    let at = c.beside(Vec2::new(246.0, 0.0));
    let mut legend = vec![("control polygon".into(), GREY)];
    for k in 0..pieces.len() {
        legend.push((
            format!("span {k} and its Bézier net"),
            PALETTE[k % PALETTE.len()],
        ));
    }
    legend.push(("C at the knots".into(), BLACK));
    c.legend(at, &legend);
    c.save(name);
}
