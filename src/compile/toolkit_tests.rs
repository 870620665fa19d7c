//! The domain operations and primitives of the modelling toolkit: values
//! against direct formulas, automatic bounds against sampled gradients,
//! continuity across cell faces.

use super::compile_source;
use crate::eval::{GradEval, PointEval};
use crate::lipschitz::{global_bound, Rng, SearchOptions};
use crate::tape::Tape;

fn tape(src: &str) -> Tape {
    compile_source(src)
        .unwrap_or_else(|e| panic!("{src}: {}", e.locate("t.imp", src)))
        .tape
}

/// The rendered error of a source that must not compile.
fn err(src: &str) -> String {
    match compile_source(src) {
        Ok(_) => panic!("compiled but should not: {src}"),
        Err(e) => e.locate("t.imp", src).to_string(),
    }
}

fn len(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Mirrored repetition by the direct formula: the nearest copy `j` (of
/// those from `lo` to `hi`) about the first copy's centre `o`, mirrored on
/// odd `j`.
fn folded(a: f64, m: f64, o: f64, lo: f64, hi: f64) -> f64 {
    let j = ((a - o) / m).round().clamp(lo, hi);
    let sign = if j.rem_euclid(2.0) == 0.0 { 1.0 } else { -1.0 };
    sign * (a - o - j * m)
}

/// `n` copies of period `m` centred on the origin, by [`folded`].
fn limited(a: f64, m: f64, n: f64) -> f64 {
    let o = if n % 2.0 == 0.0 { 0.5 * m } else { 0.0 };
    let e = 0.5 * (n - 1.0) * m;
    folded(a, m, o, (-e - o) / m, (e - o) / m)
}

/// The dihedral fold of `(x, z)` by its definition in angles.
fn polar_ref(x: f64, z: f64, n: f64) -> (f64, f64) {
    let w = std::f64::consts::TAU / n;
    let t = z.atan2(x);
    let t = (t - w * (t / w).round()).abs();
    let r = x.hypot(z);
    (r * t.cos(), r * t.sin())
}

/// Each surface's value at random points against its formula.
/// f as a Rust function of the point, the reference a case is checked against.
type Reference = fn([f64; 3]) -> f64;
/// Each case's tape equals its reference within 1e-9 (relative) at 2 000
/// random points of [-3, 3]^3, drawn from the seed `seed`.
fn agree_with_references(cases: &[(&str, Reference)], seed: u64) {
    let mut rng = Rng::new(seed);
    for &(src, reference) in cases {
        let t = tape(&format!("surface {src};"));
        let mut ev = PointEval::new(&t);
        for _ in 0..2000 {
            let p = rng.point([-3.0; 3], [3.0; 3]);
            let (got, want) = (ev.eval(p), reference(p));
            assert!(
                (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                "{src} at {p:?}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn domain_operations_and_primitives_match_their_formulas() {
    let cases: &[(&str, Reference)] = &[
        ("repeat(p, 1.5).x + 10 * repeat(p, 1.5).y", |p| {
            folded(p[0], 1.5, 0.0, f64::NEG_INFINITY, f64::INFINITY)
                + 10.0 * folded(p[1], 1.5, 0.0, f64::NEG_INFINITY, f64::INFINITY)
        }),
        ("repeat(x, 0.7)", |p| {
            folded(p[0], 0.7, 0.0, f64::NEG_INFINITY, f64::INFINITY)
        }),
        ("repeat(p, [1, 0, 2]).y", |p| p[1]),
        ("repeat(p, 0.5, 3).x", |p| limited(p[0], 0.5, 3.0)),
        ("repeat(p, 0.5, 4).z", |p| limited(p[2], 0.5, 4.0)),
        ("repeat(p, 0.3, [1, 2, 5]).x + 10 * repeat(p, 0.3, [1, 2, 5]).y", |p| {
            p[0] + 10.0 * limited(p[1], 0.3, 2.0)
        }),
        ("repeat(p, 0.3, [1, 2, 5]).z", |p| limited(p[2], 0.3, 5.0)),
        ("polar(p, 6).x + 10 * polar(p, 6).z + 100 * polar(p, 6).y", |p| {
            let (a, b) = polar_ref(p[0], p[2], 6.0);
            a + 10.0 * b + 100.0 * p[1]
        }),
        ("polar(p, 7).x + 10 * polar(p, 7).z", |p| {
            let (a, b) = polar_ref(p[0], p[2], 7.0);
            a + 10.0 * b
        }),
        ("polar(p, 1).x + 10 * polar(p, 1).z", |p| p[0] + 10.0 * p[2].abs()),
        ("mirror(p, [0, -2, 0]).y + 10 * mirror(p, [0, -2, 0]).x", |p| {
            -p[1].abs() + 10.0 * p[0]
        }),
        ("dot(mirror(p, [1, 1, 0]), [1, 2, 3])", |p| {
            let k = [0.5f64.sqrt(), 0.5f64.sqrt(), 0.0];
            let d = (p[0] * k[0] + p[1] * k[1]).min(0.0);
            let q = [0, 1, 2].map(|i| p[i] - 2.0 * d * k[i]);
            q[0] + 2.0 * q[1] + 3.0 * q[2]
        }),
        ("dot(twist(p, 0.8), [1, 2, 3])", |p| {
            let (s, c) = (0.8 * p[1]).sin_cos();
            (p[0] * c + p[2] * s) + 2.0 * p[1] + 3.0 * (p[2] * c - p[0] * s)
        }),
        ("dot(bend(p, 0.6), [1, 2, 3])", |p| {
            let (s, c) = (0.6 * p[0]).sin_cos();
            (c * p[0] + s * p[1]) + 2.0 * (c * p[1] - s * p[0]) + 3.0 * p[2]
        }),
        ("cone(p, 0.8, 0.3, 0.6)", |p| {
            let rho = p[0].hypot(p[2]);
            let l = (1.2f64).hypot(0.3 - 0.8);
            let side = ((rho - 0.8) * 1.2 - (p[1] + 0.6) * (0.3 - 0.8)) / l;
            side.max(p[1].abs() - 0.6)
        }),
        ("ellipsoid(p, [1, 0.5, 0.8])", |p| {
            (len([p[0] / 1.0, p[1] / 0.5, p[2] / 0.8]) - 1.0) * 0.5
        }),
        ("hex_prism(p, 0.5, 0.7)", |p| {
            let hex = p[1].abs().max(0.75f64.sqrt() * p[0].abs() + 0.5 * p[1].abs()) - 0.5;
            let dz = p[2].abs() - 0.7;
            hex.max(dz).min(0.0) + hex.max(0.0).hypot(dz.max(0.0))
        }),
        ("link(p, 0.4, 0.6, 0.15)", |p| {
            let qy = (p[1].abs() - 0.4).max(0.0);
            (p[0].hypot(qy) - 0.6).hypot(p[2]) - 0.15
        }),
    ];
    agree_with_references(cases, 21);
    // The edges: the faces of the cells, the axes of polar, its origin.
    let at = |src: &str, p: [f64; 3]| PointEval::new(&tape(&format!("surface {src};"))).eval(p);
    assert_eq!(at("repeat(x, 2)", [1.0, 0.0, 0.0]), 1.0);
    assert_eq!(at("repeat(x, 2)", [3.0, 0.0, 0.0]), -1.0);
    assert_eq!(at("repeat(x, 2)", [-2.0, 0.0, 0.0]), 0.0);
    assert_eq!(at("repeat(x, 1, 3)", [7.0, 0.0, 0.0]), -6.0);
    assert_eq!(at("polar(p, 4).x", [0.0; 3]), 0.0);
    assert!((at("polar(p, 4).z", [-2.0, 0.0, 0.0])).abs() < 1e-15);
    assert!((at("polar(p, 4).x", [0.0, 0.0, -3.0]) - 3.0).abs() < 1e-15);
}

/// The automatic bound of `src` over `[-r, r]^3`, after checking that it
/// holds |grad f| at sampled points.
fn sound_bound(src: &str, r: f64, rng: &mut Rng) -> (f64, f64) {
    let t = tape(&format!("surface {src};"));
    let (lo, hi) = ([-r; 3], [r; 3]);
    let b = global_bound(&t, lo, hi, SearchOptions::default());
    let l = b.value.unwrap_or_else(|| panic!("{src}: unbounded ({:?})", b.culprit));
    let mut g = GradEval::new(&t);
    let mut most: f64 = 0.0;
    for _ in 0..4000 {
        let n = g.eval(rng.point(lo, hi)).norm();
        assert!(n.is_nan() || n <= l, "{src}: |grad| {n} above the bound {l}");
        most = most.max(n);
    }
    (l, most)
}

/// Every new rule's bound holds the sampled gradients, and is as tight as
/// claimed where the true bound is known.
#[test]
fn toolkit_bounds_hold_and_are_tight_where_known() {
    let mut rng = Rng::new(5);
    // (surface, half width of the box, most the bound may be)
    let cases: &[(&str, f64, f64)] = &[
        ("sphere(repeat(p, 1.5), 0.5)", 3.0, 1.0 + 1e-9),
        ("box(repeat(p, [1.5, 0, 1.5], 3), [0.4, 1, 0.3])", 3.0, 1.0 + 1e-9),
        ("sphere(repeat(p - [0.2, 0, 0], 0.9, [2, 3, 4]), 0.3)", 3.0, 1.0 + 1e-9),
        ("length(rotate_x(p, 100 * z)) - 1", 10.0, 1.0 + 1e-9),
        ("length(twist(p, 3)) - 1", 2.0, 1.0 + 1e-9),
        ("0.5 - blinn(rotate_x(p, z^7), 1.8)", 2.0, 1.0),
        ("sphere(mirror(p, [1, 0, 0]) - [1, 0, 0], 0.5)", 2.0, 1.0 + 1e-9),
        ("sphere(mirror(p, [1, 1, 0]) - [1, 1, 0], 0.5)", 2.0, 2.0),
        ("length(polar(p, 7)) - 1", 2.0, 1.5),
        ("torus(polar(p, 5) - [1, 0, 0], 0.4, 0.1)", 2.0, 1.8),
        ("box(twist(p, 0.8), [0.5, 1, 0.5])", 1.0, 3.0),
        ("box(bend(p, 0.5), [1, 0.2, 0.3])", 1.5, 3.0),
        ("cone(p, 0.8, 0.3, 0.6)", 2.0, 1.0 + 1e-9),
        ("ellipsoid(p, [1, 0.5, 0.8])", 2.0, 1.0 + 1e-9),
        ("hex_prism(p, 0.5, 0.7)", 2.0, 1.0 + 1e-9),
        ("link(p, 0.4, 0.6, 0.15)", 2.0, 1.0 + 1e-9),
    ];
    for &(src, r, most) in cases {
        let (l, sampled) = sound_bound(src, r, &mut rng);
        assert!(l <= most, "{src}: bound {l} above {most} (sampled {sampled})");
    }
}

/// A twist's true Lipschitz factor grows with |k| times the radius:
/// `twist(p, k).x` has |grad| `sqrt(1 + k^2 (z cos ky - x sin ky)^2)`, up to
/// `sqrt(1 + k^2 r^2)`. Over a wider box the bound must grow with it.
#[test]
fn a_twist_bound_grows_with_rate_and_radius() {
    let mut rng = Rng::new(8);
    let (narrow, _) = sound_bound("twist(p, 0.5).x", 0.5, &mut rng);
    let (wide, sampled) = sound_bound("twist(p, 0.5).x", 3.0, &mut rng);
    assert!(
        narrow < 1.3 && sampled > 2.0 && wide >= sampled,
        "{narrow} {wide} {sampled}"
    );
}

/// Repeated and polar-repeated fields are continuous across the faces of
/// their cells (where the copies meet), also for shapes that are not
/// symmetric in their cells.
#[test]
fn repeated_fields_are_continuous_across_faces() {
    let mut rng = Rng::new(13);
    let eps = 1e-9;
    for (src, face) in [
        (
            "box(repeat(p - [0.3, 0, 0.1], 1.3), [0.5, 0.2, 0.4])",
            [1.3 / 2.0 + 0.3, 0.0, 0.0],
        ),
        ("sphere(repeat(p, 1, 4) - [0.4, 0, 0], 0.3)", [1.5, 0.0, 0.0]),
        ("sphere(repeat(p, 1, 4) - [0.4, 0, 0], 0.3)", [0.0, 0.0, 0.0]),
        ("box(polar(p, 7) - [1, 0, 0.2], [0.3, 0.2, 0.1])", [0.0, 0.0, 0.0]),
    ] {
        let t = tape(&format!("surface {src};"));
        let mut ev = PointEval::new(&t);
        for _ in 0..500 {
            let q = rng.point([-2.0; 3], [2.0; 3]);
            // Along x across the face plane of repeat, or across the
            // sector faces of polar (angles k pi / 7).
            let (a, b) = if src.contains("polar") {
                let k = (rng.unit() * 14.0).floor();
                let t = k * std::f64::consts::PI / 7.0;
                let r = 0.2 + 2.0 * rng.unit();
                let d = [-t.sin(), 0.0, t.cos()];
                let c = [r * t.cos(), q[1], r * t.sin()];
                (
                    [0, 1, 2].map(|i| c[i] - eps * d[i]),
                    [0, 1, 2].map(|i| c[i] + eps * d[i]),
                )
            } else {
                ([face[0] - eps, q[1], q[2]], [face[0] + eps, q[1], q[2]])
            };
            let (fa, fb) = (ev.eval(a), ev.eval(b));
            assert!((fa - fb).abs() <= 4.0 * eps, "{src}: {fa} at {a:?}, {fb} at {b:?}");
        }
    }
}

/// Wrong arguments are errors with the place and the reason.
#[test]
fn toolkit_errors_say_what_is_wrong() {
    for (src, want) in [
        ("surface sphere(repeat(p, x), 1);", "the period must be a constant"),
        (
            "surface sphere(repeat(p, -1), 1);",
            "a period must be positive (or 0: no repetition), found -1",
        ),
        (
            "surface sphere(repeat(p, 1, 2.5), 1);",
            "a count must be a whole number from 1 to 65535, found 2.5",
        ),
        (
            "surface repeat(x, [1, 1, 1]);",
            "repeat of a scalar takes periods and counts of its size or scalars, found a vector",
        ),
        (
            "surface sphere(polar(p, 0), 1);",
            "the number of copies must be a whole number from 1 to 255, found 0",
        ),
        ("surface sphere(polar(x, 3), 1);", "the point of polar must be a vector"),
        (
            "surface sphere(mirror(p, [0, 0, 0]), 1);",
            "the normal of mirror must be a non-zero vector",
        ),
        (
            "surface ellipsoid(p, [1, 0, 1]);",
            "the radii of an ellipsoid must be positive",
        ),
        (
            "surface ellipsoid(p, 1e-320);",
            "the radii of an ellipsoid must be positive",
        ),
        (
            "surface cone(p, 1, 1, 1e308);",
            "a cone needs radii of at least 0 and a positive half height",
        ),
        (
            "surface cone(p, 1, 1, 0);",
            "a cone needs radii of at least 0 and a positive half height",
        ),
        ("surface hex_prism(p, y, 1);", "the apothem must be a constant"),
    ] {
        let e = err(src);
        assert!(e.contains(want) && e.starts_with("t.imp:1:"), "{src}: {e}");
    }
}

/// 2-vectors: literals, swizzles, arithmetic, and the profile built-ins
/// against their formulas.
#[test]
fn profiles_match_their_formulas() {
    let cases: &[(&str, Reference)] = &[
        ("length(p.xz - [1, 0.5]) + dot(p.zy, [2, 3])", |p| {
            (p[0] - 1.0).hypot(p[2] - 0.5) + 2.0 * p[2] + 3.0 * p[1]
        }),
        ("(2 * p.yx / 4 - [x, 1]).y + abs(-p.zz).x", |p| {
            p[0] / 2.0 - 1.0 + p[2].abs()
        }),
        ("circle(p.xz, 1)", |p| p[0].hypot(p[2]) - 1.0),
        ("rect(p.xy, [1, 0.5])", |p| {
            let d = [p[0].abs() - 1.0, p[1].abs() - 0.5];
            d[0].max(0.0).hypot(d[1].max(0.0)) + d[0].max(d[1]).min(0.0)
        }),
        ("circle(revolve(p, 1), 0.3)", |p| {
            (p[0].hypot(p[2]) - 1.0).hypot(p[1]) - 0.3
        }),
        ("extrude(circle(p.xy, 0.5), z, 0.3)", |p| {
            let (d, w) = (p[0].hypot(p[1]) - 0.5, p[2].abs() - 0.3);
            d.max(w).min(0.0) + d.max(0.0).hypot(w.max(0.0))
        }),
        ("polygon(p.xz, [1, -1], [1, 1], [-1, 0])", |p| {
            let edges: [([f64; 2], [f64; 2]); 3] = [
                ([1.0, -1.0], [1.0, 1.0]),
                ([1.0, 1.0], [-1.0, 0.0]),
                ([-1.0, 0.0], [1.0, -1.0]),
            ];
            edges
                .iter()
                .map(|(a, b)| {
                    let e = [b[0] - a[0], b[1] - a[1]];
                    let l = e[0].hypot(e[1]);
                    ((p[0] - a[0]) * e[1] - (p[2] - a[1]) * e[0]) / l
                })
                .fold(f64::NEG_INFINITY, f64::max)
        }),
        ("repeat(p.xz, 1.5).y", |p| {
            folded(p[2], 1.5, 0.0, f64::NEG_INFINITY, f64::INFINITY)
        }),
    ];
    agree_with_references(cases, 34);
    let mut rng = Rng::new(35);
    for (src, most) in [
        ("circle(p.xz, 1)", 1.0 + 1e-9),
        ("rect(p.xy, [1, 0.5])", 1.0 + 1e-9),
        ("circle(revolve(p, 1), 0.3)", 1.0 + 1e-9),
        ("max(polygon(p.xz, [1, -1], [1, 1], [-1, 0]), abs(y) - 0.2)", 1.0 + 1e-9),
        ("extrude(rect(p.xy, [0.8, 0.4]), z, 0.3)", 2.0 + 1e-9),
    ] {
        let (l, sampled) = sound_bound(src, 2.0, &mut rng);
        assert!(l <= most, "{src}: bound {l} above {most} (sampled {sampled})");
    }
    for (src, want) in [
        (
            "surface sphere(p, [1, 2]);",
            "t.imp:1:19: error: type mismatch: the radius must be a scalar, found a 2-vector",
        ),
        (
            "surface length(p.xy + p);",
            "t.imp:1:23: error: type mismatch: cannot add a 2-vector and a vector",
        ),
        (
            "surface length(p.xy.xz);",
            "t.imp:1:21: error: unknown component `.xz` of a 2-vector (it has .x and .y)",
        ),
        (
            "surface min(p.xy, p).x;",
            "t.imp:1:9: error: type mismatch: a vector and a 2-vector together",
        ),
        (
            "surface circle(p, 1);",
            "t.imp:1:16: error: type mismatch: the point of circle must be a 2-vector, found a vector",
        ),
        (
            "surface polygon(p.xz, [0, 0], [1, 0], [1, 1], [2, 0.5]);",
            "t.imp:1:39: error: a polygon's corners must go counter-clockwise",
        ),
        (
            "surface polygon(p.xz, [0, 0], [1, x], [1, 1]);",
            "t.imp:1:31: error: a corner of polygon must be a constant",
        ),
        (
            "surface [1] + x;",
            "t.imp:1:9: error: a vector has 2 or 3 components, this one has 1",
        ),
    ] {
        let e = err(src);
        assert!(e.starts_with(want), "{src}: {e}");
    }
}
