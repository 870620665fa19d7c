//! The toolkit's shapes against a brute-force nearest-point search: where
//! docs/language.md calls a shape exact, |f| is the distance to its
//! surface; where it says "never above the distance", |f| is at most that.
//!
//! The surface is sampled by its sign alone (bisection of random segments
//! whose ends f puts on opposite sides), so the check does not trust the
//! distance it checks. The nearest sample is at least the true distance
//! away, and at most the true distance plus the samples' spacing.

use super::compile_source;
use crate::eval::BatchEval;
use crate::lipschitz::Rng;
use crate::tape::Tape;

/// The bounds box of every shape; its surface is sampled within
/// [`SAMPLED`] of the centre along each axis, and the queries lie within
/// [`QUERIED`], so that a query's nearest surface point is sampled (every
/// shape but the plane lies within 1 of the centre).
const HALF: f64 = 2.0;
const SAMPLED: f64 = 1.6;
const QUERIED: f64 = 0.6;
/// Random segments tried for sign changes.
const SEGMENTS: usize = 1_000_000;
/// Bisection steps: a sample within 4 / 2^40 of the surface.
const BISECTIONS: usize = 40;
/// Query points per shape.
const QUERIES: usize = 400;
/// Farther than this from every sample, a surface point is unsampled: the
/// slack an exact distance is allowed below the nearest sample.
const SPACING: f64 = 0.035;

/// Whether a shape is claimed exact, or only never above the distance.
#[derive(Clone, Copy, PartialEq)]
enum Claim {
    Exact,
    Below,
}

fn tape(expr: &str) -> Tape {
    let src = format!("bounds [-{HALF}, -{HALF}, -{HALF}] .. [{HALF}, {HALF}, {HALF}]; surface {expr};");
    compile_source(&src).unwrap_or_else(|e| panic!("{expr}: {e:?}")).tape
}

fn eval(tape: &Tape, points: &[[f64; 3]]) -> Vec<f64> {
    let [xs, ys, zs] = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).collect::<Vec<f64>>());
    let mut out = vec![0.0; points.len()];
    BatchEval::new(tape).eval(&xs, &ys, &zs, &mut out);
    out
}

fn lerp(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * t)
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// Points on the surface: the sign changes of random short segments in
/// the box, bisected.
fn surface_samples(tape: &Tape, rng: &mut Rng) -> Vec<[f64; 3]> {
    let ends: Vec<([f64; 3], [f64; 3])> = (0..SEGMENTS)
        .map(|_| {
            let a = rng.point([-SAMPLED; 3], [SAMPLED; 3]);
            let b = [0, 1, 2].map(|i| (a[i] + 0.4 * (rng.unit() - 0.5)).clamp(-SAMPLED, SAMPLED));
            (a, b)
        })
        .collect();
    let fa = eval(tape, &ends.iter().map(|e| e.0).collect::<Vec<_>>());
    let fb = eval(tape, &ends.iter().map(|e| e.1).collect::<Vec<_>>());
    let mut brackets: Vec<([f64; 3], [f64; 3], bool)> = ends
        .iter()
        .zip(fa.iter().zip(&fb))
        .filter(|(_, (a, b))| (**a < 0.0) != (**b < 0.0))
        .map(|(e, (a, _))| (e.0, e.1, *a < 0.0))
        .collect();
    for _ in 0..BISECTIONS {
        let mids: Vec<[f64; 3]> = brackets.iter().map(|b| lerp(b.0, b.1, 0.5)).collect();
        for (b, (m, f)) in brackets.iter_mut().zip(mids.iter().zip(eval(tape, &mids))) {
            if (f < 0.0) == b.2 {
                b.0 = *m;
            } else {
                b.1 = *m;
            }
        }
    }
    brackets.iter().map(|b| lerp(b.0, b.1, 0.5)).collect()
}

/// Checks `expr` against its samples at random queries of the inner box,
/// and returns the largest amount by which |f| fell short of the nearest
/// sample.
fn check(expr: &str, claim: Claim, rng: &mut Rng) -> f64 {
    let tape = tape(expr);
    let samples = surface_samples(&tape, rng);
    assert!(samples.len() > 5_000, "{expr}: only {} surface samples", samples.len());
    let queries: Vec<[f64; 3]> = (0..QUERIES).map(|_| rng.point([-QUERIED; 3], [QUERIED; 3])).collect();
    let mut short = 0.0f64;
    for (q, f) in queries.iter().zip(eval(&tape, &queries)) {
        let nearest = samples.iter().map(|&s| dist(*q, s)).fold(f64::INFINITY, f64::min);
        assert!(
            f.abs() <= nearest + 1e-9,
            "{expr}: |f| = {} at {q:?}, above the distance to a surface point, {nearest}",
            f.abs()
        );
        if claim == Claim::Exact {
            assert!(
                f.abs() >= nearest - SPACING,
                "{expr}: |f| = {} at {q:?}, far below the nearest surface sample, {nearest}",
                f.abs()
            );
        }
        short = short.max(nearest - f.abs());
    }
    short
}

#[test]
fn shapes_are_distances_where_the_docs_say_so() {
    use Claim::{Below, Exact};
    let shapes = [
        ("sphere(p - [0.1, 0, 0], 0.7)", Exact),
        ("box(p, [0.6, 0.3, 0.45])", Exact),
        ("round_box(p, [0.6, 0.4, 0.5], 0.15)", Exact),
        ("torus(p, 0.6, 0.2)", Exact),
        ("cylinder(p, 0.4, 0.6)", Exact),
        ("capsule(p, [-0.5, -0.2, 0], [0.4, 0.3, 0.1], 0.25)", Exact),
        ("plane(p, [1, 2, 2], 0.3)", Exact),
        ("link(p, 0.3, 0.4, 0.12)", Exact),
        ("onion(sphere(p, 0.6), 0.1)", Exact),
        ("rounded(box(p, [0.4, 0.3, 0.3]), 0.1)", Exact),
        ("extrude(circle(p.xy, 0.5), p.z, 0.4)", Exact),
        ("extrude(rect(p.xz, [0.5, 0.3]), p.y, 0.35)", Exact),
        ("circle(revolve(p, 0.6), 0.2)", Exact),
        ("cone(p, 0.5, 0.2, 0.5)", Below),
        ("ellipsoid(p, [0.7, 0.4, 0.5])", Below),
        ("hex_prism(p, 0.4, 0.5)", Below),
        (
            "extrude(polygon(p.xy, [-0.5, -0.4], [0.6, -0.3], [0.1, 0.6]), p.z, 0.3)",
            Below,
        ),
    ];
    let mut rng = Rng::new(21);
    for (expr, claim) in shapes {
        let short = check(expr, claim, &mut rng);
        if claim == Exact {
            // The bound is tight, not just loose enough: the worst query is
            // within a few sample spacings.
            assert!(short < SPACING, "{expr}: |f| fell {short} short of the nearest sample");
        }
    }
}

#[test]
fn the_check_catches_a_shape_that_is_not_a_distance() {
    // The "cheap box" max(|x| - a, |y| - b, |z| - c) is exact inside and on
    // faces but below the distance off edges and corners: claimed exact it
    // must fail, claimed below it must pass.
    let cheap = "max(max(abs(x) - 0.6, abs(y) - 0.3), abs(z) - 0.45)";
    let mut rng = Rng::new(5);
    check(cheap, Claim::Below, &mut rng);
    let exact = std::panic::catch_unwind(|| check(cheap, Claim::Exact, &mut Rng::new(5)));
    assert!(exact.is_err(), "a bound below the distance passed as exact");
    // And twice a distance is above it.
    let above = std::panic::catch_unwind(|| check("2 * sphere(p, 0.6)", Claim::Below, &mut Rng::new(6)));
    assert!(above.is_err(), "a field above the distance passed");
}
