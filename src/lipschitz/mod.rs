//! Sound Lipschitz bounds of f: `L >= sup |grad f|` over a box.
//!
//! [`bound_over`] gives the bound of one jet evaluation ([`jet`]) over any
//! box: cheap, sound, and the local bound the tracer can use.
//! [`global_bound`] tightens it over the whole bounds box by branch and
//! bound: cells are split while the largest cell bound exceeds the largest
//! gradient actually sampled by more than the tolerance. The result is the
//! maximum of the cell bounds (sound, since the cells cover the box) and comes
//! with that sampled lower bound, so the report says how tight it is.

mod jet;
mod sample;
mod search;

pub use jet::{BoxBound, Jet, JetEval};
pub use sample::{empirical_max_gradient, Rng};
pub use search::{global_bound, Bound, SearchOptions};

use crate::tape::Tape;

/// A sound bound of |grad f| over the box `[lo, hi]` from one jet
/// evaluation (`inf` where the bound is unbounded).
pub fn bound_over(tape: &Tape, lo: [f64; 3], hi: [f64; 3]) -> f64 {
    JetEval::new(tape).eval(lo, hi).jet.k
}
