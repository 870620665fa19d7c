//! Sound Lipschitz bounds of f: `L >= sup |grad f|` over a box.
//!
//! [`bound_over`] gives the bound of one jet evaluation (`jet`) over any
//! box: cheap and sound. (The renderer's local bounds take the same jets
//! over a whole grid of boxes at once, by [`JetLanes::eval_centred`].)
//! [`global_bound`] tightens it over the whole bounds box by branch and
//! bound: cells are split while the largest cell bound exceeds the largest
//! gradient actually sampled by more than the tolerance. The result is the
//! maximum of the cell bounds (sound, since the cells cover the box) and comes
//! with that sampled lower bound, so the report says how tight it is.

mod cost;
mod folds;
mod jet;
mod norm;
mod sample;
mod search;

pub use jet::{BoxBound, Jet, JetEval, JetLanes};
pub use sample::{empirical_max, param_settings, sample_gradients, GradientSample, Rng, SAMPLES};
pub use search::{global_bound, Bound, SearchOptions, STALL_FROM};

use crate::tape::Tape;

/// Relative rounding allowed between a bound given by hand and a bound or
/// gradient computed in floating point: the sphere's exact bound 1 comes
/// out of the automatic search as 1.00000000000002 (rounded up), and a
/// sampled |grad| of `length(p)` as 1.0000000000000002.
pub const ROUNDING: f64 = 1e-9;

/// Whether the bound `given` is below `computed` (an automatic bound or a
/// sampled |grad f|) by more than float rounding ([`ROUNDING`]): only then
/// may it be too low.
pub fn below(given: f64, computed: f64) -> bool {
    given < computed * (1.0 - ROUNDING)
}

/// A sound bound of |grad f| over the box `[lo, hi]` from one jet
/// evaluation (`inf` where the bound is unbounded).
pub fn bound_over(tape: &Tape, lo: [f64; 3], hi: [f64; 3]) -> f64 {
    JetEval::new(tape).eval(lo, hi).jet.k
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile_source;

    #[test]
    fn the_mean_value_form_beats_the_dependency_problem() {
        // x^4 - 5 x^2 + 6.5 over [1.5, 1.6] stays above 0.25, but interval
        // arithmetic subtracts independent ranges: [-1.24, 1.8]. About the
        // centre, 0.2595 + [-2.5, 1.4] * [-0.05, 0.05] is positive.
        let tape = compile_source("surface x^4 - 5 * x^2 + 6.5;").unwrap().tape;
        let (lo, hi) = ([1.5, 0.0, 0.0], [1.6, 0.0, 0.0]);
        let mut jets = JetEval::new(&tape);
        let plain = jets.eval(lo, hi).jet.v;
        let centred = jets.eval_centred(lo, hi).jet.v;
        assert!(plain.lo < 0.0, "{plain:?}");
        assert!(
            centred.lo > 0.0 && centred.lo >= plain.lo && centred.hi <= plain.hi,
            "{centred:?}"
        );
    }

    #[test]
    fn a_sub_box_bound_is_sound_and_tighter_than_the_whole_box() {
        let tape = compile_source("surface x^2 + y^2 + z^2 - 1;").unwrap().tape;
        let small = bound_over(&tape, [0.0; 3], [0.1; 3]);
        let whole = bound_over(&tape, [-2.0; 3], [2.0; 3]);
        // |grad| = 2|p| <= 2 sqrt(3) 0.1 on the small box, 2 sqrt(12) on the whole.
        assert!(small >= 0.2 * 3f64.sqrt() && small < 0.5, "{small}");
        assert!(whole >= 4.0 * 3f64.sqrt() && small < whole);
        let root = compile_source("surface sqrt(x + 2);").unwrap().tape;
        assert!(bound_over(&root, [-2.0; 3], [2.0; 3]).is_infinite());
    }

    /// `length` squares its operands: above about 1e154 they overflow, and
    /// f is `inf` where |p| > 1.34 (not 1-Lipschitz, whatever the rules of
    /// the real function say), so no bound holds over a box reaching there.
    #[test]
    fn an_overflow_inside_the_box_is_unbounded() {
        let at = |scale: &str, half: f64| {
            let src = format!("surface length(p * {scale}) / {scale} - 0.7;");
            let tape = compile_source(&src).unwrap().tape;
            bound_over(&tape, [-half; 3], [half; 3])
        };
        assert!(at("1e154", 1.5).is_infinite());
        // Where the squares stay finite, the distance's bound.
        let k = at("1e154", 0.7);
        assert!((1.0..1.8).contains(&k), "{k}");
        assert!((1.0..1.8).contains(&at("1e150", 1.5)));
        // A pole is no better: exp overflows to inf at x > 1.75.
        let tape = compile_source("surface length(p) - 0.7 + 1e-300 * exp(400 * x);")
            .unwrap()
            .tape;
        assert!(bound_over(&tape, [-1.5; 3], [2.0; 3]).is_infinite());
        assert!(bound_over(&tape, [-1.5; 3], [1.5; 3]).is_finite());
    }
}
