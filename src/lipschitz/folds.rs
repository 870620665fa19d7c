//! Boxes split at the faces of polar folds, for the slope bound only.
//!
//! `polar(v, n)` turns (and mirrors) each half-wedge of angle `pi / n`
//! onto the first: inside one half-wedge the fold is an isometry, and its
//! two coordinates have orthonormal gradients. A box across a face of two
//! half-wedges gets, from the jet rule, the hull of both sides' slopes,
//! whose rows no longer look orthogonal: the gear's bound was stuck at 1.52
//! for a true 1, as every box that holds a face keeps the hull, however
//! small. But f is continuous across the face, so its slope bound over the
//! box is the larger of its bounds over the two sides. So the jet is taken
//! again with each fold held to one of the half-wedges the box meets (every
//! combination, for a few folds), each with the values of the whole box,
//! which hold the side's; the box's bound is the largest of those.

use super::jet::{fold_gradient, Jet};
use crate::eval::apply_op_with_params;
use crate::interval::Interval;
use crate::tape::{BinaryOp, Op, Tape, TapeParam};

/// Most combinations of half-wedges a box is bounded over: beyond, (near
/// an axis, where all the wedges meet), the hull stands.
const MAX_SPLITS: usize = 8;

/// A fold the box crosses faces of: its operands' values (which name it:
/// the fold's two ops read the same), its first half-wedge and how many.
struct Fold {
    a: Interval,
    b: Interval,
    n: u8,
    first: i64,
    count: usize,
}

/// The half-wedges `m` (angles `m pi / n` to `(m + 1) pi / n`) that the box
/// `a x b` may reach, as `(first, count)`; none where its angle is unknown
/// (it holds the origin).
fn half_wedges(a: Interval, b: Interval, n: u8) -> Option<(i64, usize)> {
    let t = Interval::polar_angle(a, b)?;
    let half = std::f64::consts::PI / f64::from(n);
    let (lo, hi) = ((t.lo / half - 1e-9).floor(), (t.hi / half + 1e-9).floor());
    (lo.is_finite() && hi.is_finite()).then(|| (lo as i64, (hi - lo) as usize + 1))
}

/// The turn of half-wedge `m` onto the first (`cos` and `sin` of its
/// angle) and its side (`-1`: mirrored), as [`Interval::polar_sector`]
/// gives them for a box inside it.
fn turn(n: u8, m: i64) -> ((Interval, Interval), Interval) {
    let w = std::f64::consts::TAU / f64::from(n);
    let (k, s) = if m % 2 == 0 { (m / 2, 1.0) } else { ((m + 1) / 2, -1.0) };
    (Interval::polar_turn(w * k as f64), Interval::point(s))
}

/// Whether the tape folds by `polar`.
pub fn has_folds(tape: &Tape) -> bool {
    tape.ops().iter().any(|op| {
        matches!(
            op,
            Op::Binary {
                op: BinaryOp::PolarX(_) | BinaryOp::PolarZ(_),
                ..
            }
        )
    })
}

/// The jet of f over the box `inputs` and the ranges of `params`
/// (`inspect` called after each op, as [`crate::eval::run`] does), its
/// slope bound lowered where the box crosses faces of polar folds.
pub fn eval(
    tape: &Tape,
    regs: &mut Vec<Jet>,
    inputs: [Interval; 3],
    params: &[TapeParam],
    inspect: &mut dyn FnMut(usize, &Jet),
) -> Jet {
    let mut folds = Vec::new();
    let over = Over { inputs, params };
    let mut jet = run(tape, regs, over, Folds::Find(&mut folds), inspect);
    lower(&mut jet, tape, regs, over, &folds);
    jet
}

/// What a run is over: a box, and the ranges of the tape's params.
#[derive(Clone, Copy)]
struct Over<'a> {
    inputs: [Interval; 3],
    params: &'a [TapeParam],
}

/// Lowers the slope bound of `jet`, f's jet over the box `inputs` computed
/// elsewhere (over many boxes at once), where the box crosses faces of
/// polar folds: the same as [`eval`]'s.
pub fn lower_at_folds(tape: &Tape, regs: &mut Vec<Jet>, inputs: [Interval; 3], jet: &mut Jet) {
    let mut folds = Vec::new();
    let over = Over {
        inputs,
        params: tape.params(),
    };
    run(tape, regs, over, Folds::Find(&mut folds), &mut |_, _| {});
    lower(jet, tape, regs, over, &folds);
}

/// Lowers `jet.k` to the largest slope bound over the combinations of the
/// half-wedges of `folds` (the folds the box crosses faces of); unchanged
/// where it crosses none, or too many.
fn lower(jet: &mut Jet, tape: &Tape, regs: &mut Vec<Jet>, over: Over, folds: &[Fold]) {
    let Some(combos) = folds.iter().try_fold(1usize, |n, f| n.checked_mul(f.count)) else {
        return;
    };
    if !jet.k.is_finite() || folds.is_empty() || combos > MAX_SPLITS {
        return;
    }
    let mut worst = 0.0f64;
    for combo in 0..combos {
        let k = run(tape, regs, over, Folds::Hold(folds, combo), &mut |_, _| {}).k;
        if k.is_nan() {
            return;
        }
        worst = worst.max(k);
    }
    jet.k = jet.k.min(worst);
}

/// What a run of the tape does at the polar folds.
enum Folds<'a> {
    /// Lists the folds whose faces the box crosses.
    Find(&'a mut Vec<Fold>),
    /// Holds each of these folds to the half-wedge that its digit of the
    /// combination (in the folds' mixed radix) names.
    Hold(&'a [Fold], usize),
}

/// The tape's jet over the box and ranges of `over`, `inspect` called
/// after each op.
fn run(tape: &Tape, regs: &mut Vec<Jet>, over: Over, mut folds: Folds, inspect: &mut dyn FnMut(usize, &Jet)) -> Jet {
    regs.resize(tape.registers(), Jet::default());
    for (i, op) in tape.ops().iter().enumerate() {
        let mut jet = apply_op_with_params(tape, op, &over.inputs, over.params, regs);
        if let Op::Binary {
            op: op @ (BinaryOp::PolarX(n) | BinaryOp::PolarZ(n)),
            a,
            b,
            ..
        } = *op
        {
            let (ja, jb) = (regs[usize::from(a)], regs[usize::from(b)]);
            let held = |f: &Fold| f.a == ja.v && f.b == jb.v && f.n == n;
            match &mut folds {
                Folds::Find(found) => {
                    let wedges = half_wedges(ja.v, jb.v, n).filter(|w| w.1 > 1);
                    if let (Some((first, count)), false) = (wedges, found.iter().any(held)) {
                        found.push(Fold {
                            a: ja.v,
                            b: jb.v,
                            n,
                            first,
                            count,
                        });
                    }
                }
                Folds::Hold(held_folds, combo) if jet.k.is_finite() => {
                    if let Some(j) = held_folds.iter().position(held) {
                        let radix: usize = held_folds[..j].iter().map(|f| f.count).product();
                        let f = &held_folds[j];
                        let m = f.first + ((*combo / radix) % f.count) as i64;
                        let (cos_sin, sides) = turn(n, m);
                        jet.g = fold_gradient(op, cos_sin, sides, &ja, &jb);
                    }
                }
                Folds::Hold(..) => {}
            }
        }
        inspect(i, &jet);
        regs[usize::from(op.out())] = jet;
    }
    regs[usize::from(tape.output())]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile_source;
    use crate::eval::GradEval;
    use crate::lipschitz::{global_bound, JetEval, Rng, SearchOptions};

    fn tape(src: &str) -> Tape {
        compile_source(src).unwrap_or_else(|e| panic!("{src}: {e:?}")).tape
    }

    /// Polar folds of shapes symmetric and not, nested, of turned and
    /// twisted points, and with other ops after them; the last two add the
    /// point itself to the folded one, so that a wrong turn or mirror of a
    /// half-wedge shows in |grad f|.
    const FOLDED: [&str; 8] = [
        "round_box(polar(p, 20) - [1.2, 0, 0], [0.14, 0.12, 0.07], 0.02)",
        "sphere(polar(p, 5) - [0.8, 0.1, 0.3], 0.3)",
        "box(polar(polar(p, 3) - [0.5, 0, 0], 4) - [0.3, 0, 0.1], [0.1, 0.2, 0.05])",
        "torus(polar(rotate_x(p, 30), 7) - [0.9, 0, 0], 0.2, 0.05)",
        "max(cylinder(p, 1, 0.2), -cylinder(polar(p, 6) - [0.6, 0, 0], 0.2, 1))",
        "length(polar(twist(p, 1.5), 4) - [0.7, 0.2, 0]) - 0.2 + 0.3 * x",
        "polar(p, 5).z + 0.6 * z",
        "polar(p, 3).x - 0.7 * x + 0.4 * polar(p, 3).z",
    ];

    #[test]
    fn split_bounds_hold_the_sampled_slopes_of_boxes_across_faces() {
        let mut rng = Rng::new(17);
        let mut tighter = 0;
        for expr in FOLDED {
            let t = tape(&format!("surface {expr};"));
            let (mut jets, mut grads) = (JetEval::new(&t), GradEval::new(&t));
            for _ in 0..300 {
                let c = rng.point([-1.3; 3], [1.3; 3]);
                let r = 0.3 * rng.unit().powi(3);
                let (lo, hi) = (c.map(|v| v - r), c.map(|v| v + r));
                let k = jets.eval(lo, hi).jet.k;
                let boxed = [0, 1, 2].map(|i| Interval::new(lo[i], hi[i]));
                let over = Over {
                    inputs: boxed,
                    params: &[],
                };
                let plain = run(&t, &mut Vec::new(), over, Folds::Find(&mut Vec::new()), &mut |_, _| {}).k;
                tighter += usize::from(k < plain * 0.99);
                for _ in 0..64 {
                    let norm = grads.eval(rng.point(lo, hi)).norm();
                    assert!(
                        norm <= k * (1.0 + 1e-9),
                        "{expr} over {lo:?}..{hi:?}: |grad f| = {norm} above {k}"
                    );
                }
            }
        }
        assert!(tighter > 50, "the split tightened only {tighter} boxes");
    }

    #[test]
    fn a_gear_of_polar_teeth_is_bounded_at_its_true_slope() {
        let t = tape(
            "bounds [-1.5, -0.3, -1.5] .. [1.5, 0.3, 1.5];
             let tooth = round_box(polar(p, 20) - [1.2, 0, 0], [0.14, 0.12, 0.07], 0.02);
             surface max(min(cylinder(p, 1.08, 0.12), tooth), -cylinder(polar(p, 6) - [0.65, 0, 0], 0.2, 1));",
        );
        let b = global_bound(&t, [-1.5, -0.3, -1.5], [1.5, 0.3, 1.5], SearchOptions::default());
        let k = b.value.expect("bounded");
        assert!(k < 1.01, "the gear's bound {k}, its slope 1");
    }
}
