//! One test suite, written once, run against every evaluator: each case is
//! a surface in the language and the same function written in Rust.
//! Property tests then do the same over random expressions.

use super::{
    eval_grads_with_registers, run, BatchEval, GradEval, GradRegisters, IntervalEval, PointEval, SoundInterval,
};
use crate::compile::{compile_source, compile_source_with, Inputs, RangeBound};
use crate::interval::Interval;
use crate::lipschitz::{global_bound, Jet, JetEval, Rng, SearchOptions};
use crate::tape::{BinaryOp, Tape, UnaryOp};
use proptest::prelude::*;

type Reference = fn([f64; 3]) -> f64;

fn smin(a: f64, b: f64, k: f64) -> f64 {
    let h = (k - (a - b).abs()).max(0.0);
    a.min(b) - h * h / (4.0 * k)
}

fn len(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Surfaces and their reference implementations.
const CASES: &[(&str, &str, Reference)] = &[
    ("sphere", "surface x^2 + y^2 + z^2 - 1;", |p| {
        p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - 1.0
    }),
    ("length", "surface length(p) - 1.2;", |p| len(p) - 1.2),
    ("torus", "surface torus(p, 1, 0.25);", |p| {
        ((p[0] * p[0] + p[2] * p[2]).sqrt() - 1.0).hypot(p[1]) - 0.25
    }),
    (
        "csg",
        "surface smin(max(abs(x) - 1, abs(y) - 0.5), sphere(p - [0.5, 0, 0], 0.7), 0.3);",
        |p| {
            let b = (p[0].abs() - 1.0).max(p[1].abs() - 0.5);
            smin(b, len([p[0] - 0.5, p[1], p[2]]) - 0.7, 0.3)
        },
    ),
    ("trig", "surface sin(3 * x) * cos(2 * y) + exp(z / 2) - 1.5;", |p| {
        (3.0 * p[0]).sin() * (2.0 * p[1]).cos() + (p[2] / 2.0).exp() - 1.5
    }),
    ("rational", "surface (x * y - z) / (2 + x * x) + 0.1;", |p| {
        (p[0] * p[1] - p[2]) / (2.0 + p[0] * p[0]) + 0.1
    }),
    ("rotated_box", "surface box(rotate_y(p, 30), [0.5, 0.7, 0.9]);", |p| {
        let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
        let q = [p[0] * c + p[2] * s, p[1], -p[0] * s + p[2] * c];
        let d = [q[0].abs() - 0.5, q[1].abs() - 0.7, q[2].abs() - 0.9];
        len(d.map(|v| v.max(0.0))) + d[0].max(d[1]).max(d[2]).min(0.0)
    }),
    (
        "smax_mix_clamp",
        "surface smax(mix(x, y, 0.25), clamp(z, -0.5, 0.5), 0.2) - 0.1;",
        |p| -smin(-(p[0] + (p[1] - p[0]) * 0.25), -p[2].clamp(-0.5, 0.5), 0.2) - 0.1,
    ),
];

fn compiled(src: &str) -> Tape {
    compile_source(src).unwrap_or_else(|e| panic!("{src}: {e:?}")).tape
}

/// The tape of a `.vm` source.
fn vm(src: &str) -> Tape {
    crate::compile::compile_vm(src).expect("compiles").tape
}

/// Every evaluator against the point form, intervals and jets against
/// samples, gradients against finite differences (and the batch form).
fn check_evaluators(tape: &Tape, rng: &mut Rng) {
    // Batches of every register width the batch evaluator picks, and a
    // long one that ends in a narrower chunk.
    for n in [1, 3, 7, 13, 300] {
        check_batch_equals_point(tape, rng, n);
    }
    check_interval_and_jet(tape, rng);
    check_grad(tape, rng, 1e-4);
}

/// The automatic bound of `tape` over `lo..hi`, after checking that it
/// holds |grad f| at 2 000 sampled points.
fn bound_holding_samples(tape: &Tape, lo: [f64; 3], hi: [f64; 3], rng: &mut Rng) -> f64 {
    let l = global_bound(tape, lo, hi, SearchOptions::default())
        .value
        .expect("bounded");
    let mut g = GradEval::new(tape);
    for _ in 0..2000 {
        let n = g.eval(rng.point(lo, hi)).norm();
        assert!(n <= l, "|grad| {n} above the bound {l}");
    }
    l
}

/// The op the automatic bound of `tape` over `lo..hi` names as unbounded.
fn unbounded_culprit(tape: &Tape, lo: [f64; 3], hi: [f64; 3]) -> String {
    let b = global_bound(tape, lo, hi, SearchOptions::default());
    assert!(b.value.is_none(), "{b:?}");
    tape.ops()[b.culprit.expect("a culprit").0].to_string()
}

fn box_of(rng: &mut Rng) -> ([f64; 3], [f64; 3]) {
    let c = rng.point([-1.8; 3], [1.8; 3]);
    let w = 0.01 + rng.unit() * 0.5;
    (c.map(|v| v - w), c.map(|v| v + w))
}

#[test]
fn point_eval_matches_reference() {
    let mut rng = Rng::new(3);
    for &(name, src, f) in CASES {
        let tape = compiled(src);
        let mut ev = PointEval::new(&tape);
        for _ in 0..500 {
            let p = rng.point([-2.0; 3], [2.0; 3]);
            let (a, b) = (ev.eval(p), f(p));
            assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{name} at {p:?}: {a} vs {b}");
        }
    }
}

/// An undefined operand (a square root of a negative number) makes min, max,
/// the blends and the box distance undefined, in every evaluator: the
/// interval bounds, which enclose f where it is defined, would not enclose
/// the other operand that `f64::max` would give.
#[test]
fn undefined_operands_stay_undefined() {
    for src in [
        "max(sqrt(-1 - x * x), 2)",
        "min(2, sqrt(-1 - x * x))",
        "smax(sqrt(-1 - x * x), x, 0.3)",
        "smin(x, sqrt(-1 - x * x), 0.3)",
        "box([sqrt(-1 - x * x), y, z], [0.4, 0.6, 0.8])",
        "wyvill([sqrt(-1 - x * x), y, z], 1.2)",
        "blinn([x, sqrt(-1 - x * x), z], 0.9) + 1",
    ] {
        let tape = compiled(&format!("surface {src};"));
        let p = [0.3, 0.2, 0.1];
        assert!(PointEval::new(&tape).eval(p).is_nan(), "{src}");
        assert!(GradEval::new(&tape).eval(p).v.is_nan(), "{src}");
        let mut out = [0.0];
        BatchEval::new(&tape).eval(&[p[0]], &[p[1]], &[p[2]], &mut out);
        assert!(out[0].is_nan(), "{src}: batch");
        // Over a box (here a point) where the operand is undefined all
        // over: undefined too, or no finite enclosure (a blob set's over a
        // NaN box is the whole line), never a number for the other operand.
        let unknown = |i: Interval| i.is_nan() || !i.is_finite();
        assert!(unknown(IntervalEval::new(&tape).eval(p, p)), "{src}: interval");
        let hi = p.map(|v| v + 0.1);
        assert!(
            unknown(JetEval::new(&tape).eval_centred(p, hi).jet.v),
            "{src}: centred jet"
        );
    }
}

/// Where a branch the jet dropped (a max's loser, a blend beyond its
/// width) is undefined at the box's centre, so is f: the mean value form
/// about it must not narrow the jet's value. Interval arithmetic gave a
/// number there (a min of a NaN end gave the other end; the absolute value
/// of an undefined smax gave 0), and the narrowed values missed f at
/// points of the box where f is defined (found by
/// `random_expressions_agree_across_evaluators`).
#[test]
fn centred_jets_hold_f_where_a_dropped_branch_is_undefined_at_the_centre() {
    for (src, lo, hi, p) in [
        (
            "surface max(smax(y, z, 0.3), min(sqrt(y), x));",
            [1.24, -0.83, 0.37],
            [2.19, 0.11, 1.32],
            [1.99, 0.021, 0.751],
        ),
        (
            "surface x / (1.5 + abs(smax(0.664, sqrt(x), 0.3)));",
            [-0.248, -0.144, -1.628],
            [0.0228, 0.127, -1.356],
            [0.0067, 0.107, -1.555],
        ),
    ] {
        let tape = compiled(src);
        let f = PointEval::new(&tape).eval(p);
        let mut jets = JetEval::new(&tape);
        let jet = jets.eval_centred(lo, hi).jet;
        assert!(jet.k.is_finite() && jet.v.contains(f), "{src}: {f} outside {jet:?}");
        let mut many = [Jet::default()];
        jets.eval_centred_many(&[(lo, hi)], &mut many);
        assert!(many[0].v.contains(f), "{src}: {f} outside {:?}", many[0]);
    }
}

fn check_batch_equals_point(tape: &Tape, rng: &mut Rng, n: usize) {
    let pts: Vec<[f64; 3]> = (0..n).map(|_| rng.point([-2.0; 3], [2.0; 3])).collect();
    let [xs, ys, zs] = [0, 1, 2].map(|i| pts.iter().map(|p| p[i]).collect::<Vec<_>>());
    let mut out = vec![0.0; n];
    BatchEval::new(tape).eval(&xs, &ys, &zs, &mut out);
    let mut ev = PointEval::new(tape);
    for (p, &o) in pts.iter().zip(&out) {
        let v = ev.eval(*p);
        assert!(
            v.to_bits() == o.to_bits() || (v.is_nan() && o.is_nan()),
            "{p:?}: batch {o} point {v}"
        );
    }
}

fn check_grad(tape: &Tape, rng: &mut Rng, tolerance: f64) {
    let mut g = GradEval::new(tape);
    let mut ev = PointEval::new(tape);
    let h = 1e-6;
    let mut checked = 0;
    for _ in 0..300 {
        let p = rng.point([-1.9; 3], [1.9; 3]);
        let r = g.eval(p);
        let v = ev.eval(p);
        assert!(r.v.to_bits() == v.to_bits() || (v.is_nan() && r.v.is_nan()));
        if !v.is_finite() {
            continue;
        }
        for i in 0..3 {
            let (mut a, mut b) = (p, p);
            a[i] += h;
            b[i] -= h;
            let fd = (ev.eval(a) - ev.eval(b)) / (2.0 * h);
            if fd.is_finite() {
                assert!(
                    (fd - r.d[i]).abs() <= tolerance * (1.0 + fd.abs()),
                    "d{i} at {p:?}: {} vs {fd}",
                    r.d[i]
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 0);
    // The slice form gives what the point form gives.
    let pts: Vec<[f64; 3]> = (0..50).map(|_| rng.point([-1.9; 3], [1.9; 3])).collect();
    let [xs, ys, zs] = [0, 1, 2].map(|i| pts.iter().map(|p| p[i]).collect::<Vec<_>>());
    let mut out = vec![super::Grad::default(); pts.len()];
    g.eval_slice(&xs, &ys, &zs, &mut out);
    assert_point_grads(&mut g, &pts, &out);
    check_grad_batch_equals_point(tape, rng);
}

/// `out[i]` is, bit for bit, the point form's f and gradient at `pts[i]`.
fn assert_point_grads(g: &mut GradEval, pts: &[[f64; 3]], out: &[super::Grad]) {
    let bits = |x: f64| if x.is_nan() { u64::MAX } else { x.to_bits() };
    for (p, o) in pts.iter().zip(out) {
        let r = g.eval(*p);
        assert_eq!(bits(r.v), bits(o.v), "value at {p:?}");
        for i in 0..3 {
            assert_eq!(bits(r.d[i]), bits(o.d[i]), "partial {i} at {p:?}");
        }
    }
}

/// The batch gradient evaluator gives the point form's bits, over more
/// points than a batch.
fn check_grad_batch_equals_point(tape: &Tape, rng: &mut Rng) {
    let mut g = GradEval::new(tape);
    let pts: Vec<[f64; 3]> = (0..600).map(|_| rng.point([-1.9; 3], [1.9; 3])).collect();
    let [xs, ys, zs] = [0, 1, 2].map(|i| pts.iter().map(|p| p[i]).collect::<Vec<_>>());
    let mut out = vec![super::Grad::default(); pts.len()];
    eval_grads_with_registers(tape, &mut GradRegisters::default(), &xs, &ys, &zs, &mut out);
    assert_point_grads(&mut g, &pts, &out);
}

#[test]
fn batch_gradients_of_noise_blobs_and_boxes_match_the_point_form() {
    let mut rng = Rng::new(11);
    for src in [
        "surface 0.3 * noise(p * 2) + fbm(p, 3) * 0.1 + length(p) - 1;",
        "blobs b { kernel wyvill; blob [0, 0, 0] radius 1; blob [0.6, 0.2, 0] radius 0.7 strength -0.5; } surface 0.3 - b(p * 1.5);",
        "blobs b { kernel blinn; blob [0.2, 0, 0] radius 0.8; } surface 0.2 - b(rotate_y(p, 20));",
        "surface box(p - [0.1, 0, 0], [0.5, 0.4, 0.3]) - 0.05;",
    ] {
        check_grad_batch_equals_point(&compiled(src), &mut rng);
    }
}

fn check_interval_and_jet(tape: &Tape, rng: &mut Rng) {
    let mut iv = IntervalEval::new(tape);
    let mut jets = JetEval::new(tape);
    let mut g = GradEval::new(tape);
    let mut boxes = Vec::new();
    let mut each = Vec::new();
    for _ in 0..60 {
        let (lo, hi) = box_of(rng);
        let range = iv.eval(lo, hi);
        let inputs = [0, 1, 2].map(|a| Interval::new(lo[a], hi[a]));
        let sound: SoundInterval = run(tape, &mut Vec::new(), inputs, |_, _| {});
        let ends = |i: Interval| (i.lo.to_bits(), i.hi.to_bits());
        assert_eq!(ends(sound.v), ends(range), "a sound interval is the interval");
        let jet = jets.eval(lo, hi).jet;
        let centred = jets.eval_centred(lo, hi).jet;
        boxes.push((lo, hi));
        each.push(centred);
        assert!(jet.v.lo <= centred.v.lo && centred.v.hi <= jet.v.hi || jet.v.is_nan());
        let bits = |j: &Jet| (j.g.map(|g| (g.lo.to_bits(), g.hi.to_bits())), j.k.to_bits());
        assert_eq!(bits(&centred), bits(&jet), "the mean value form changes only the value");
        for _ in 0..40 {
            let p = rng.point(lo, hi);
            let r = g.eval(p);
            if !r.v.is_finite() {
                continue;
            }
            // Intervals enclose f where every op is defined (a square root
            // only of its argument's non-negative part); elsewhere f is
            // undefined (no op of these expressions turns a NaN into a
            // number), which the test above skips.
            let holds = |i: Interval| i.contains(r.v);
            assert!(holds(range), "value {} outside {range} in {lo:?}..{hi:?}", r.v);
            // A sound interval holds f wherever f is finite.
            assert!(
                !sound.sound || sound.v.contains(r.v),
                "value {} outside sound {range}",
                r.v
            );
            assert!(holds(jet.v), "jet value {} outside {}", r.v, jet.v);
            assert!(
                holds(centred.v),
                "mean value form {} outside {} in {lo:?}..{hi:?} at {p:?}",
                r.v,
                centred.v
            );
            if r.d.iter().all(|d| d.is_finite()) {
                for i in 0..3 {
                    assert!(jet.g[i].contains(r.d[i]), "d{i} {} outside {}", r.d[i], jet.g[i]);
                }
                assert!(r.norm() <= jet.k, "|grad| {} above bound {} at {p:?}", r.norm(), jet.k);
            }
        }
    }
    // Many boxes at once: the same jets, bit for bit.
    let mut many = vec![Jet::default(); boxes.len()];
    jets.eval_centred_many(&boxes, &mut many);
    let bits = |j: &Jet| {
        (
            j.v.lo.to_bits(),
            j.v.hi.to_bits(),
            j.g.map(|g| (g.lo.to_bits(), g.hi.to_bits())),
            j.k.to_bits(),
        )
    };
    for (a, b) in each.iter().zip(&many) {
        assert_eq!(bits(a), bits(b), "eval_centred_many differs from eval_centred");
    }
}

#[test]
fn batch_eval_matches_point_eval() {
    let mut rng = Rng::new(4);
    for &(_, src, _) in CASES {
        check_batch_equals_point(&compiled(src), &mut rng, 1000);
    }
}

#[test]
fn gradients_match_finite_differences() {
    let mut rng = Rng::new(5);
    for &(_, src, _) in CASES {
        check_grad(&compiled(src), &mut rng, 1e-4);
    }
}

#[test]
fn intervals_and_jets_contain_samples() {
    let mut rng = Rng::new(6);
    for &(_, src, _) in CASES {
        check_interval_and_jet(&compiled(src), &mut rng);
    }
}

/// `ln`, which only `.vm` files spell (fidget's models blend with
/// `-ln(exp(-k a) + exp(-k b)) / k`): every evaluator agrees with the
/// point form, intervals and jets hold the samples, the jets' bound holds
/// the sampled gradients, and a logarithm of a possibly negative value is
/// not sound (below 0 it is NaN, and a later op may hide that).
#[test]
fn logarithms_agree_across_evaluators() {
    let blend = "x var-x\ny var-y\nz var-z\nk const 4\nmk const -4\nr const 0.5\n\
        x2 square x\ny2 square y\nz2 square z\ns add x2 y2\nt add s z2\nu sqrt t\na sub u r\n\
        b sub z r\nka mul mk a\nkb mul mk b\nea exp ka\neb exp kb\ne add ea eb\nl ln e\nn neg l\nout div n k\n";
    let wide = "x var-x\ny var-y\nx2 square x\nc const 0.25\ns add x2 c\nl ln s\nout add l y\n";
    let negative = "x var-x\ny var-y\nl ln x\nout sub l y\n";
    let mut rng = Rng::new(11);
    for src in [blend, wide, negative] {
        check_evaluators(&vm(src), &mut rng);
    }
    // Sampled gradients stay below the automatic bound of the blend.
    bound_holding_samples(&vm(blend), [-1.0; 3], [1.0; 3], &mut rng);
    // ln of [-1, 1]: the part below 0 has no value.
    let tape = vm(negative);
    let y = Interval::new(-0.1, 0.1);
    let v: SoundInterval = run(&tape, &mut Vec::new(), [Interval::new(-1.0, 1.0), y, y], |_, _| {});
    assert!(!v.sound, "{v:?}");
    let v: SoundInterval = run(&tape, &mut Vec::new(), [Interval::new(0.5, 1.0), y, y], |_, _| {});
    assert!(v.sound && v.v.hi < 0.2, "{v:?}");
}

/// `compare` (the `.vm` opcode: the sign of `a - b`), which models
/// multiply by a distance that vanishes where it jumps (a signed distance
/// from an unsigned one): every evaluator agrees with the point form,
/// intervals and jets hold the samples; across the jump the automatic
/// bound is unbounded and names the op, away from it the step is a
/// constant.
#[test]
fn comparisons_agree_across_evaluators() {
    let signed = "x var-x\ny var-y\nc const 0.2\nh const 0.5\ns compare x c\nd sub x c\na abs d\n\
        m mul s a\nt mul y h\nout sub m t\n";
    let far = "x var-x\ny var-y\nc const 5\ns compare x c\nd sub x c\nm mul s d\nout add m y\n";
    let mut rng = Rng::new(12);
    for src in [signed, far] {
        check_evaluators(&vm(src), &mut rng);
    }
    let (lo, hi) = ([-1.0; 3], [1.0; 3]);
    let culprit = unbounded_culprit(&vm(signed), lo, hi);
    assert!(culprit.contains("compare"), "{culprit}");
    // Where x < 5 all over the box, compare is -1 and f = 5 - x + y.
    let tape = vm(far);
    let l = bound_holding_samples(&tape, lo, hi, &mut rng);
    assert!(l < 1.5, "{l}");
    assert_eq!(PointEval::new(&tape).eval([0.5, 0.25, 0.0]), 4.75);
    // The step's values and its interval.
    assert_eq!(
        [(1.0, 2.0), (2.0, 1.0), (1.0, 1.0)].map(|(a, b)| crate::tape::compare(a, b)),
        [-1.0, 1.0, 0.0]
    );
    assert!(crate::tape::compare(f64::NAN, 1.0).is_nan());
    let i = Interval::new(-1.0, 1.0).compare(Interval::point(0.0));
    assert_eq!((i.lo, i.hi), (-1.0, 1.0));
    let i = Interval::new(0.0, 1.0).compare(Interval::point(0.0));
    assert_eq!((i.lo, i.hi), (0.0, 1.0));
    let i = Interval::new(2.0, 3.0).compare(Interval::new(0.0, 1.0));
    assert_eq!((i.lo, i.hi), (1.0, 1.0));
}

/// `atan2` (the `.vm` opcode; fidget's geode turns points about an axis
/// with `sin(atan2(y, x) + c) r`): every evaluator agrees with the point
/// form, intervals and jets hold the samples (also across the cut, where
/// the jets are unbounded), and a polar rotation away from the axis has a
/// bound that holds the sampled gradients.
#[test]
fn angles_agree_across_evaluators() {
    let turned = "x var-x\ny var-y\nz var-z\nc const 0.7\na atan2 y x\nt add a c\ns sin t\n\
        x2 square x\ny2 square y\nr2 add x2 y2\nr sqrt r2\nu mul s r\nh const 0.3\nout sub u h\n";
    let angle = "x var-x\ny var-y\nz var-z\na atan2 y x\nout sub a z\n";
    let mut rng = Rng::new(13);
    for src in [turned, angle] {
        check_evaluators(&vm(src), &mut rng);
    }
    // Off the axis (x in [0.5, 1.5]: no cut), the bound holds the samples.
    bound_holding_samples(&vm(turned), [0.5, -1.0, -1.0], [1.5, 1.0, 1.0], &mut rng);
    // Across the cut the angle jumps: unbounded, at the atan2.
    assert!(unbounded_culprit(&vm(angle), [-1.0; 3], [1.0; 3]).contains("atan2"));
    // Intervals of the angle hold every sampled angle, on and off the cut.
    for _ in 0..2000 {
        let (p, q) = (rng.point([-2.0; 3], [2.0; 3]), rng.point([-2.0; 3], [2.0; 3]));
        let (y, x) = (
            Interval::new(p[0].min(q[0]), p[0].max(q[0])),
            Interval::new(p[1].min(q[1]), p[1].max(q[1])),
        );
        let i = y.atan2(x);
        for _ in 0..20 {
            let s = rng.point([y.lo, x.lo, 0.0], [y.hi, x.hi, 0.0]);
            assert!(i.contains(s[0].atan2(s[1])), "atan2({}, {}) outside {i:?}", s[0], s[1]);
        }
    }
}

/// The rest of the `.vm` opcodes: `tan asin acos atan` (smooth where
/// defined), the steps `floor ceil round not`, and `mod and or` (fidget's
/// semantics: the least non-negative remainder; `and` gives `a` where it
/// is 0, else `b`; `or` gives `a` where it is not 0, else `b`). Every
/// evaluator agrees with the point form, and intervals and jets hold the
/// samples (where a step may jump inside a box the jets are unbounded).
#[test]
fn the_other_vm_opcodes_agree_across_evaluators() {
    let head = "x var-x\ny var-y\nz var-z\nh const 0.5\nt const 3\nq const 0.9\n";
    let bodies = [
        "a mul x h\nb tan a\nc mul y q\nd asin c\ne mul z q\nf acos e\ng mul x t\nk atan g\n\
         s add b d\nu add f k\nout sub s u\n",
        "a mul x t\nb floor a\nc ceil a\nd round a\ne not b\ns add b c\nu add d e\nv add s u\nout sub v y\n",
        "a mod x h\nb sub a y\nm mod y x\nout add b m\n",
        "a floor x\nb and a y\nc or a z\nd and x y\ne or x z\ns add b c\nu add d e\nout add s u\n",
    ];
    let mut rng = Rng::new(14);
    for body in bodies {
        check_evaluators(&vm(&format!("{head}{body}")), &mut rng);
    }
    // Point values of the semantics.
    let apply = |op: BinaryOp, a: f64, b: f64| op.apply(a, b);
    assert_eq!(apply(BinaryOp::Mod, -0.25, 1.0), 0.75);
    assert_eq!(apply(BinaryOp::Mod, 2.5, -1.0), 0.5);
    assert_eq!(
        (apply(BinaryOp::And, 0.0, 3.0), apply(BinaryOp::And, 2.0, 3.0)),
        (0.0, 3.0)
    );
    assert_eq!(
        (apply(BinaryOp::Or, 0.0, 3.0), apply(BinaryOp::Or, 2.0, 3.0)),
        (3.0, 2.0)
    );
    assert_eq!((UnaryOp::Not.apply(0.0), UnaryOp::Not.apply(-2.0)), (1.0, 0.0));
    assert_eq!((UnaryOp::Round.apply(2.5), UnaryOp::Round.apply(-2.5)), (3.0, -3.0));
    // A remainder by a divisor that may be 0 (NaN there) is not sound.
    let tape = vm("x var-x\ny var-y\nm mod x y\n");
    let z = Interval::point(0.0);
    let v: SoundInterval = run(
        &tape,
        &mut Vec::new(),
        [Interval::new(0.0, 1.0), Interval::new(-1.0, 1.0), z],
        |_, _| {},
    );
    assert!(!v.sound, "{v:?}");
    let v: SoundInterval = run(
        &tape,
        &mut Vec::new(),
        [Interval::new(0.0, 1.0), Interval::new(2.0, 3.0), z],
        |_, _| {},
    );
    assert!(v.sound, "{v:?}");
    // Sampled intervals of each op over random intervals hold its values.
    let unary = [
        UnaryOp::Tan,
        UnaryOp::Asin,
        UnaryOp::Acos,
        UnaryOp::Atan,
        UnaryOp::Floor,
        UnaryOp::Ceil,
        UnaryOp::Round,
        UnaryOp::Not,
    ];
    let binary = [
        BinaryOp::Mod,
        BinaryOp::And,
        BinaryOp::Or,
        BinaryOp::Fold,
        BinaryOp::PolarX(1),
        BinaryOp::PolarZ(2),
        BinaryOp::PolarX(7),
        BinaryOp::PolarZ(24),
    ];
    for _ in 0..3000 {
        let [p, q] = [0, 1].map(|_| rng.point([-4.0; 3], [4.0; 3]));
        let a = Interval::new(p[0].min(q[0]), p[0].max(q[0]));
        let b = if p[2] > 0.0 {
            Interval::point(p[1].round() * 0.5)
        } else {
            Interval::new(p[1].min(q[1]), p[1].max(q[1]))
        };
        let s = rng.point([a.lo, b.lo, 0.0], [a.hi, b.hi, 0.0]);
        for op in unary {
            let (i, v) = (op.apply_interval(a), op.apply(s[0]));
            assert!(
                !v.is_finite() || i.contains(v),
                "{op:?}({}) = {v} outside {i:?} of {a:?}",
                s[0]
            );
        }
        for op in binary {
            let (i, v) = (op.apply_interval(a, b), op.apply(s[0], s[1]));
            assert!(
                !v.is_finite() || i.contains(v),
                "{op:?}({}, {}) = {v} outside {i:?}",
                s[0],
                s[1]
            );
        }
    }
}

#[test]
fn an_interval_past_a_nan_is_not_sound() {
    // Where x < 0, sqrt(x) is NaN, and so is f: the interval of the box
    // (sqrt over x's non-negative part) holds f only where it is defined,
    // so it proves no sign (a ray there ends as a miss, not at a surface
    // the interval missed).
    let tape = compiled("blobs b { kernel wyvill; blob [0, 0, 0] radius 1; } surface b([sqrt(x), y, z]) - 0.5;");
    let (y, z) = (Interval::new(-0.1, 0.1), Interval::new(-0.1, 0.1));
    let v: SoundInterval = run(&tape, &mut Vec::new(), [Interval::new(-1.0, 0.01), y, z], |_, _| {});
    assert!(v.v.lo > 0.0 && !v.sound && !v.one_signed(), "{v:?}");
    assert!(PointEval::new(&tape).eval([-0.5, 0.0, 0.0]).is_nan());
    // Where the argument stays non-negative it is sound.
    let v: SoundInterval = run(&tape, &mut Vec::new(), [Interval::new(0.0, 0.01), y, z], |_, _| {});
    assert!(v.sound && v.one_signed(), "{v:?}");
}

/// Files with ranged params, each param used in a different way.
const RANGED: &[&str] = &[
    "param r = 0.4 in [0.2, 0.8]; surface length(p) - r;",
    "param k = 2 in [1, 3]; surface k * x + sin(k * y);",
    "param k = 0.3 in [0.1, 0.5]; surface smin(length(p - [0.4, 0, 0]) - 0.5, box(p, [0.3, 0.6, 0.2]), k);",
    "param w = 1 in [0.5, 1.5]; surface box(twist(p, w), [0.8, 1, 0.4]);",
    "param s = 1 in [0.5, 2]; param h = 0.2 in [0, 0.4]; surface sin(x * s) / s + cylinder(p, h + 0.3, h + 0.5);",
];

/// The tape of `src` with each ranged param an op, the ranged params'
/// names, and the settings of them to test at: the ends and middles of the
/// ranges and random points of them.
fn ranged(src: &str, rng: &mut Rng) -> (Tape, Vec<String>, Vec<Vec<f64>>) {
    let s = compile_source(src).unwrap_or_else(|e| panic!("{src}: {e:?}"));
    let names = s
        .params
        .iter()
        .filter(|p| p.range.is_some())
        .map(|p| p.name.clone())
        .collect();
    let RangeBound::Tape(tape) = s.range_bound else {
        panic!("{src}: no tape over the ranges: {:?}", s.range_bound)
    };
    let mut settings = crate::lipschitz::param_settings(tape.params(), 0);
    for _ in 0..4 {
        settings.push(tape.params().iter().map(|p| p.at(rng.unit())).collect());
    }
    (tape, names, settings)
}

/// The param op in every evaluator: at a point, each reads the value (and
/// the tape is f compiled at that value); over a box, intervals, sound
/// intervals and jets hold f and its gradient at every value of the range.
fn check_param_op(src: &str, rng: &mut Rng) {
    let (tape, names, settings) = ranged(src, rng);
    for values in settings {
        let at = tape.with_param_values(&values);
        check_evaluators(&at, rng);
        let inputs = Inputs {
            time: 0.0,
            params: names.iter().cloned().zip(values.iter().copied()).collect(),
        };
        let compiled = compile_source_with(src, &inputs).expect("compiles at the value").tape;
        let (mut a, mut b) = (PointEval::new(&at), PointEval::new(&compiled));
        for _ in 0..200 {
            let p = rng.point([-2.0; 3], [2.0; 3]);
            let (u, v) = (a.eval(p), b.eval(p));
            assert!(
                (u - v).abs() <= 1e-12 * (1.0 + v.abs()),
                "{src} {values:?} at {p:?}: {u} vs {v}"
            );
        }
        check_ranges_hold(&tape, &at, rng, src);
    }
}

/// `text` with each `x`, `y` or `z` that stands alone (not part of a name,
/// nor a swizzle after a dot) replaced by `with(axis)`.
fn substitute_axes(text: &str, with: impl Fn(char) -> String) -> String {
    let chars: Vec<char> = text.chars().collect();
    let part_of_name = |c: Option<&char>| c.is_some_and(|c| c.is_alphanumeric() || *c == '_' || *c == '.');
    let mut out = String::new();
    for (i, &c) in chars.iter().enumerate() {
        let alone = !part_of_name(i.checked_sub(1).and_then(|j| chars.get(j))) && !part_of_name(chars.get(i + 1));
        match c {
            'x' | 'y' | 'z' if alone => out.push_str(&with(c)),
            _ => out.push(c),
        }
    }
    out
}

/// Intervals, sound intervals and jets of `tape` (its params over their
/// ranges) hold f and its gradient of `at` (its params at one value).
fn check_ranges_hold(tape: &Tape, at: &Tape, rng: &mut Rng, src: &str) {
    let (mut iv, mut jets, mut g) = (IntervalEval::new(tape), JetEval::new(tape), GradEval::new(at));
    for _ in 0..40 {
        let (lo, hi) = box_of(rng);
        let range = iv.eval(lo, hi);
        let inputs = [0, 1, 2].map(|a| Interval::new(lo[a], hi[a]));
        let sound: SoundInterval = run(tape, &mut Vec::new(), inputs, |_, _| {});
        let jet = jets.eval(lo, hi).jet;
        let centred = jets.eval_centred(lo, hi).jet;
        for _ in 0..40 {
            let r = g.eval(rng.point(lo, hi));
            if !r.v.is_finite() {
                continue;
            }
            for i in [range, sound.v, jet.v, centred.v] {
                assert!(i.contains(r.v), "{src}: {} outside {i}", r.v);
            }
            for i in 0..3 {
                assert!(jet.g[i].contains(r.d[i]), "{src}: d{i} {} outside {}", r.d[i], jet.g[i]);
            }
            assert!(r.norm() <= jet.k, "{src}: |grad| {} above {}", r.norm(), jet.k);
        }
    }
}

#[test]
fn the_param_op_is_its_value_at_points_and_its_range_over_boxes() {
    let mut rng = Rng::new(21);
    for src in RANGED {
        check_param_op(src, &mut rng);
    }
}

/// Random expressions of x, y, z over every op the language lowers to.
pub(crate) fn expr() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        Just("x".to_string()),
        Just("y".to_string()),
        Just("z".to_string()),
        (-3.0f64..3.0).prop_map(|c| format!("({c:.3})")),
    ];
    leaf.prop_recursive(5, 40, 3, |inner| {
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} + {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} - {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} * {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} / (1.5 + abs({b})))")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("min({a}, {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("max({a}, {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("hypot({a}, {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("smin({a}, {b}, 0.4)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("smax({a}, {b}, 0.3)")),
            inner.clone().prop_map(|a| format!("abs({a})")),
            inner.clone().prop_map(|a| format!("sin({a})")),
            inner.clone().prop_map(|a| format!("cos({a})")),
            inner.clone().prop_map(|a| format!("exp({a} / 4)")),
            inner.clone().prop_map(|a| format!("sqrt(1 + {a} ^ 2)")),
            inner.clone().prop_map(|a| format!("sqrt({a})")),
            inner.clone().prop_map(|a| format!("({a}) ^ 3")),
            inner.clone().prop_map(|a| format!("-{a}")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("box([{a}, {b}, z], [0.4, 0.6, 0.8])")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("sphere([{a}, {b}, z], 0.7)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("torus([{a}, y, {b}], 0.8, 0.3)")),
            (inner.clone(), inner.clone(), inner.clone()).prop_map(|(a, b, c)| format!("length([{a}, {b}, {c}])")),
            (inner.clone(), inner.clone(), inner.clone()).prop_map(|(a, b, c)| format!("mix({a}, {b}, {c})")),
            inner.clone().prop_map(|a| format!("clamp({a}, -0.5, 0.7)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("noise([{a}, {b}, z])")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("fbm([x, {a}, {b}], 3)")),
            inner.clone().prop_map(|a| format!("turbulence([{a}, y, z], 2)")),
            inner.clone().prop_map(|a| format!("ridged([x, {a}, z], 2)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("wyvill([{a}, {b}, z], 1.2)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("metaball([{a}, y, {b}], 1.1)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("blinn([x, {a}, {b}], 0.9)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("rotate_y([{a}, {b}, z], 30).x")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("dot([{a}, {b}, z], [x, {a}, 1])")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("cross([{a}, y, z], [1, {b}, x]).y")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("atan2({a}, {b})")),
            inner.clone().prop_map(|a| format!("atan({a})")),
            inner.clone().prop_map(|a| format!("pow(1.5 + abs({a}), 1.5)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("mod({a}, 0.7) + fract({b})")),
            inner
                .clone()
                .prop_map(|a| format!("floor({a}) + ceil({a}) + round({a}) + sign({a})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("step({a}, {b})")),
            inner.clone().prop_map(|a| format!("smoothstep(-0.5, 0.8, {a})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("rotate([{a}, {b}, z], [1, 2, 2], 50).y")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("cylinder([{a}, y, {b}], 0.5, 0.6)")),
            (inner.clone(), inner.clone())
                .prop_map(|(a, b)| format!("capsule([{a}, {b}, z], [-0.5, 0, 0], [0.4, 0.3, 0.2], 0.2)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("round_box([{a}, y, {b}], [0.5, 0.4, 0.6], 0.1)")),
            (inner.clone(), inner.clone())
                .prop_map(|(a, b)| format!("onion(plane([{a}, {b}, z], [1, 1, 0], 0.2), 0.1)")),
            inner.clone().prop_map(|a| format!("normalize([1 + abs({a}), y, z]).x")),
            inner
                .clone()
                .prop_map(|a| format!("length([{a}, y, z].zxy - [0.2, 0, 0])")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("sphere(repeat([{a}, y, {b}], 0.7), 0.3)")),
            inner
                .clone()
                .prop_map(|a| format!("repeat({a}, 0.6, 3) + repeat({a}, 0.4, 2)")),
            (inner.clone(), inner.clone())
                .prop_map(|(a, b)| format!("box(polar([{a}, y, {b}], 5) - [0.5, 0, 0], [0.2, 0.3, 0.1])")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("polar([{a}, y, {b}], 2).z")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("mirror([{a}, {b}, z], [1, 2, 0]).x")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("length(twist([{a}, y, {b}], 1.5)) - 0.5")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("twist([{a}, {b}, z], 0.7).x")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("bend([{a}, y, {b}], {a}).y")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("cone([{a}, y, {b}], 0.5, 0.2, 0.4)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("ellipsoid([{a}, {b}, z], [0.5, 0.7, 0.4])")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("hex_prism([{a}, y, {b}], 0.4, 0.3)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("link([{a}, {b}, z], 0.2, 0.4, 0.1)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("circle(revolve([{a}, {b}, z], 0.6), 0.2)")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("rect([{a}, {b}], [0.5, 0.3])")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("extrude(circle([{a}, y], 0.4), {b}, 0.3)")),
            (inner.clone(), inner.clone())
                .prop_map(|(a, b)| format!("polygon([{a}, {b}], [1, -1], [1, 1], [-1, 0]) + length([x, {a}].yx)")),
        ]
    })
}

/// The opcodes of the `.vm` format and their operand counts: those `.imp`
/// files cannot spell (ln, tan, the inverse trigonometric functions,
/// atan2, the steps, mod, compare, not, and, or) among them.
const VM_OPS: [(&str, usize); 29] = [
    ("const", 0),
    ("neg", 1),
    ("abs", 1),
    ("sqrt", 1),
    ("square", 1),
    ("floor", 1),
    ("ceil", 1),
    ("round", 1),
    ("sin", 1),
    ("cos", 1),
    ("tan", 1),
    ("asin", 1),
    ("acos", 1),
    ("atan", 1),
    ("exp", 1),
    ("ln", 1),
    ("not", 1),
    ("add", 2),
    ("sub", 2),
    ("mul", 2),
    ("div", 2),
    ("min", 2),
    ("max", 2),
    ("atan2", 2),
    ("compare", 2),
    ("mod", 2),
    ("fold", 2),
    ("and", 2),
    ("or", 2),
];

/// Random `.vm` tapes: after the three inputs, nodes of random opcodes
/// whose operands are random earlier nodes; the last is the output.
pub(crate) fn vm_tape() -> impl Strategy<Value = String> {
    let node = (0..VM_OPS.len(), any::<u32>(), any::<u32>(), -3.0f64..3.0);
    prop::collection::vec(node, 1..20).prop_map(|nodes| {
        let mut text = String::from("n0 var-x\nn1 var-y\nn2 var-z\n");
        for (i, (op, a, b, c)) in nodes.into_iter().enumerate() {
            let n = i + 3;
            let (name, arity) = VM_OPS[op];
            let arg = |r: u32| format!(" n{}", r as usize % n);
            let args = match arity {
                0 => format!(" {c:.3}"),
                1 => arg(a),
                _ => arg(a) + &arg(b),
            };
            text.push_str(&format!("n{n} {name}{args}\n"));
        }
        text
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn random_expressions_agree_across_evaluators(e in expr(), seed in 0u64..1000) {
        let tape = compiled(&format!("surface {e};"));
        let mut rng = Rng::new(seed);
        check_batch_equals_point(&tape, &mut rng, 300);
        check_grad_batch_equals_point(&tape, &mut rng);
        check_interval_and_jet(&tape, &mut rng);
    }

    #[test]
    fn random_vm_tapes_agree_across_evaluators(text in vm_tape(), seed in 0u64..1000) {
        let tape = vm(&text);
        let mut rng = Rng::new(seed);
        check_batch_equals_point(&tape, &mut rng, 300);
        check_grad_batch_equals_point(&tape, &mut rng);
        check_interval_and_jet(&tape, &mut rng);
        check_bound_covers_gradients(&tape, &mut rng, &text);
    }

    #[test]
    fn random_expressions_of_a_ranged_param_agree_across_evaluators(e in expr(), seed in 0u64..1000) {
        // The param scales y and shifts z, so it reaches every op of e.
        let body = substitute_axes(&e, |c| match c {
            'y' => "(y * a)".to_string(),
            'z' => "(z + a)".to_string(),
            c => c.to_string(),
        });
        let src = format!("param a = 1 in [0.5, 1.5]; surface {body};");
        let mut rng = Rng::new(seed);
        let (tape, _, settings) = ranged(&src, &mut rng);
        for values in settings.iter().take(3) {
            let at = tape.with_param_values(values);
            check_batch_equals_point(&at, &mut rng, 40);
            check_grad_batch_equals_point(&at, &mut rng);
            check_ranges_hold(&tape, &at, &mut rng, &src);
        }
    }

    #[test]
    fn random_global_bounds_cover_sampled_gradients(e in expr(), seed in 0u64..1000) {
        let tape = compiled(&format!("surface {e};"));
        check_bound_covers_gradients(&tape, &mut Rng::new(seed), &e);
    }
}

/// The automatic bound over `[-1, 1]^3` is at least |grad f| at sampled
/// points where that is finite.
fn check_bound_covers_gradients(tape: &Tape, rng: &mut Rng, source: &str) {
    let (lo, hi) = ([-1.0; 3], [1.0; 3]);
    let opts = SearchOptions {
        max_cells: 300,
        ..SearchOptions::default()
    };
    let b = global_bound(tape, lo, hi, opts);
    let mut g = GradEval::new(tape);
    if let Some(l) = b.value {
        for _ in 0..400 {
            let n = g.eval(rng.point(lo, hi)).norm();
            if n.is_finite() {
                assert!(n <= l, "|grad| {n} above the bound {l} of {source}");
            }
        }
    }
}
