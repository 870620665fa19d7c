//! Branch and bound for `sup |grad f|` over a box.

use super::jet::JetEval;
use crate::cache::{Reader, Writer};
use crate::eval::GradEval;
use crate::lang::Span;
use crate::tape::{Tape, TapeParam};
use rayon::prelude::*;
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

/// How hard [`global_bound`] works.
#[derive(Clone, Copy, Debug)]
pub struct SearchOptions {
    /// Stop once the bound is within this factor of the sampled maximum.
    pub tolerance: f64,
    /// Most cells evaluated.
    pub max_cells: usize,
    /// Most jet cost units spent: cells evaluated times the tape's cost per
    /// jet ([`JetEval::cost`]). Like `max_cells`, and unlike `time_limit`,
    /// it stops the search at the same cell on every machine, so the bound
    /// (and whatever a render does with it) is the same; unlike `max_cells`
    /// it gives heavy tapes (noise) fewer cells.
    pub max_units: f64,
    /// Wall-clock budget; the bound stays sound when it runs out, only looser.
    pub time_limit: Duration,
    /// A cell still unbounded at this depth makes the bound unbounded.
    pub max_unbounded_depth: u32,
    /// Stop once doubling the cells evaluated (from [`STALL_FROM`] cells on)
    /// tightened the bound by less than this factor. A search can stall far
    /// above the sampled maximum, as on noise, whose jets add the octaves'
    /// slopes at every scale; without this it spends its whole time budget
    /// for a bound a few percent tighter. `None`: search to the budget.
    pub stall: Option<f64>,
}

/// Cells evaluated before [`SearchOptions::stall`] is checked: fewer, and
/// the bound's plateaus (symmetric maxima split one after another) could
/// look like a stall.
pub const STALL_FROM: usize = 2048;

/// Boxes evaluated at once, in parallel: the worst cells are split until
/// their children number at least this many. A constant, not a multiple of
/// the number of threads, so the search visits the same cells on every
/// machine.
const SPLIT_BATCH: usize = 8;

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            tolerance: 1.01,
            max_cells: 400_000,
            max_units: f64::INFINITY,
            time_limit: Duration::from_secs(3),
            max_unbounded_depth: 7,
            stall: None,
        }
    }
}

/// The automatic bound over a box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    /// `Some(L)` with `L >= sup |grad f|`, or `None` when unbounded.
    pub value: Option<f64>,
    /// For an unbounded bound, the op responsible and its source span.
    pub culprit: Option<(usize, Span)>,
    /// The largest |grad f| sampled at cell centres (a lower bound of the truth).
    pub sampled: f64,
    /// Cells evaluated.
    pub cells: usize,
    /// True when the tolerance was reached (not the cell or time budget).
    pub converged: bool,
    /// True when the time budget ended the search: the bound is sound but
    /// may differ from run to run, unlike one ended by cells or units.
    pub timed_out: bool,
}

impl Bound {
    /// Writes the bound ([`Bound::read`] reads it back).
    pub fn write(&self, w: &mut Writer) {
        w.u8(u8::from(self.value.is_some()));
        w.f64(self.value.unwrap_or(0.0));
        w.u8(u8::from(self.culprit.is_some()));
        let (op, span) = self.culprit.unwrap_or((0, Span::new(0, 0)));
        w.words([op, span.start, span.end].into_iter().map(|x| x as u64));
        w.f64(self.sampled);
        w.u64(self.cells as u64);
        w.u8(u8::from(self.converged));
        w.u8(u8::from(self.timed_out));
    }

    /// A bound that [`Bound::write`] wrote.
    pub fn read(r: &mut Reader) -> Option<Bound> {
        let flag = |b: u8| match b {
            0 => Some(false),
            1 => Some(true),
            _ => None,
        };
        let has_value = flag(r.u8()?)?;
        let value = r.f64()?;
        let has_culprit = flag(r.u8()?)?;
        let words = r.words()?;
        let [op, start, end] = <[u64; 3]>::try_from(words).ok()?.map(|x| usize::try_from(x).ok());
        let culprit = (op?, Span::new(start?, end?));
        Some(Bound {
            value: has_value.then_some(value),
            culprit: has_culprit.then_some(culprit),
            sampled: r.f64()?,
            cells: usize::try_from(r.u64()?).ok()?,
            converged: flag(r.u8()?)?,
            timed_out: flag(r.u8()?)?,
        })
    }

    /// The bound a tracer can step by: `value`, but 1 where that is 0. A
    /// bound of 0 is exact for a constant f (no surface unless f is 0
    /// everywhere), but the tracers divide by the bound, and any positive
    /// number bounds a gradient of 0.
    pub fn for_tracing(&self) -> Option<f64> {
        self.value.map(|v| if v > 0.0 { v } else { 1.0 })
    }
}

/// A part of the box and of the params' ranges, and its jet bound.
#[derive(Clone, Debug)]
struct Cell {
    upper: f64,
    piece: Piece,
    depth: u32,
    culprit: Option<usize>,
}

/// A box, and a part of each param's range (valued at its middle, where
/// the cell's gradient is sampled).
#[derive(Clone, Debug)]
struct Piece {
    lo: [f64; 3],
    hi: [f64; 3],
    params: Box<[TapeParam]>,
}

impl PartialEq for Cell {
    fn eq(&self, o: &Self) -> bool {
        self.upper.total_cmp(&o.upper) == Ordering::Equal
    }
}
impl Eq for Cell {}
impl PartialOrd for Cell {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Cell {
    fn cmp(&self, o: &Self) -> Ordering {
        self.upper.total_cmp(&o.upper)
    }
}

/// The part `low..high` of a param's range, valued at its middle.
fn param_part(low: f64, high: f64) -> TapeParam {
    TapeParam {
        value: 0.5 * (low + high),
        low,
        high,
    }
}

/// Splits a piece at `depth` in two along each used axis and along one of
/// its params, each in turn by depth: a bound over a whole range suffers
/// from the dependency problem (`sin(s x) / s` has slopes up to the range's
/// ratio of ends), which narrower parts of it shrink.
fn children(piece: &Piece, depth: u32, axes: [bool; 3]) -> Vec<Piece> {
    let mut out = vec![piece.clone()];
    for a in (0..3).filter(|&a| axes[a]) {
        let mut next = Vec::with_capacity(out.len() * 2);
        for p in out {
            let mid = 0.5 * (p.lo[a] + p.hi[a]);
            let (mut low, mut high) = (p.clone(), p);
            low.hi[a] = mid;
            high.lo[a] = mid;
            next.push(low);
            next.push(high);
        }
        out = next;
    }
    if piece.params.is_empty() {
        return out;
    }
    let j = depth as usize % piece.params.len();
    let q = piece.params[j];
    if q.low >= q.high {
        return out;
    }
    let mid = 0.5 * (q.low + q.high);
    out.into_iter()
        .flat_map(|p| {
            let (mut low, mut high) = (p.clone(), p);
            low.params[j] = param_part(q.low, mid);
            high.params[j] = param_part(mid, q.high);
            [low, high]
        })
        .collect()
}

/// Evaluates pieces at `depth` in parallel: their jet bound and the
/// gradient at their centre (in the box and in the params' ranges).
fn evaluate(tape: &Tape, pieces: Vec<(Piece, u32)>) -> Vec<(Cell, f64)> {
    pieces
        .into_par_iter()
        .map_init(
            || (JetEval::new(tape), GradEval::new(tape)),
            |(jets, grads), (piece, depth)| {
                let b = jets.eval_with_params(piece.lo, piece.hi, &piece.params);
                let centre = [0, 1, 2].map(|i| 0.5 * (piece.lo[i] + piece.hi[i]));
                let g = super::sample::sample_norm(&grads.eval_with_params(centre, &piece.params));
                let upper = if b.jet.k.is_nan() { f64::INFINITY } else { b.jet.k };
                let cell = Cell {
                    upper,
                    piece,
                    depth,
                    culprit: b.culprit,
                };
                (cell, g)
            },
        )
        .collect()
}

/// The automatic Lipschitz bound of f over `[lo, hi]`.
pub fn global_bound(tape: &Tape, lo: [f64; 3], hi: [f64; 3], opts: SearchOptions) -> Bound {
    let start = Instant::now();
    // An axis f ignores is never split.
    let axes = tape.used_axes();
    let mut heap = BinaryHeap::new();
    let mut sampled: f64 = 0.0;
    let mut cells = 0;
    let params = tape.params().iter().map(|p| param_part(p.low, p.high)).collect();
    // Start from a few levels of subdivision so the first batch is parallel.
    let mut first = vec![Piece { lo, hi, params }];
    for depth in 0..2 {
        first = first.iter().flat_map(|p| children(p, depth, axes)).collect();
    }
    for (c, g) in evaluate(tape, first.into_iter().map(|p| (p, 2)).collect()) {
        sampled = sampled.max(g);
        heap.push(c);
        cells += 1;
    }
    let cost = JetEval::cost(tape);
    // The cells and the bound when the stall rule last looked.
    let mut checkpoint: Option<(usize, f64)> = None;
    while let Some(top) = heap.peek().cloned() {
        let done = top.upper <= sampled * opts.tolerance;
        let unbounded = !top.upper.is_finite() && top.depth >= opts.max_unbounded_depth;
        // A cell too small to split in floating point cannot be improved.
        let (top_lo, top_hi) = (top.piece.lo, top.piece.hi);
        let too_small = (0..3).any(|i| axes[i] && top_hi[i] - top_lo[i] <= 1e-9 * (hi[i] - lo[i]));
        let mut stalled = false;
        if let Some(factor) = opts.stall.filter(|_| cells >= STALL_FROM && top.upper.is_finite()) {
            match checkpoint {
                Some((at, upper)) if cells >= 2 * at => {
                    stalled = upper <= top.upper * factor;
                    checkpoint = Some((cells, top.upper));
                }
                Some(_) => {}
                None => checkpoint = Some((cells, top.upper)),
            }
        }
        let out_of_work = too_small || stalled || cells >= opts.max_cells || cells as f64 * cost >= opts.max_units;
        let timed_out = !(done || unbounded || out_of_work) && start.elapsed() >= opts.time_limit;
        if done || unbounded || out_of_work || timed_out {
            let value = top.upper.is_finite().then_some(top.upper.max(sampled));
            let culprit = match value {
                Some(_) => None,
                None => top.culprit.map(|i| (i, tape.span(i))),
            };
            return Bound {
                value,
                culprit,
                sampled,
                cells,
                converged: done,
                timed_out,
            };
        }
        // Split the worst few cells at once, evaluating their children in parallel.
        let mut pieces = Vec::new();
        while pieces.len() < SPLIT_BATCH {
            match heap.peek() {
                Some(c) if c.upper > sampled * opts.tolerance => {
                    let c = heap.pop().expect("peeked");
                    let depth = c.depth + 1;
                    pieces.extend(children(&c.piece, c.depth, axes).into_iter().map(|p| (p, depth)));
                }
                _ => break,
            }
        }
        for (c, g) in evaluate(tape, pieces) {
            sampled = sampled.max(g);
            heap.push(c);
            cells += 1;
        }
    }
    // A constant function: no cells at all cannot happen (the first level
    // always has cells), but keep the answer sound regardless.
    Bound {
        value: Some(sampled),
        culprit: None,
        sampled,
        cells,
        converged: true,
        timed_out: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile_source;

    fn search(src: &str, max_cells: usize, stall: Option<f64>) -> Bound {
        let s = compile_source(src).expect("compiles");
        let opts = SearchOptions {
            tolerance: 1.001,
            max_cells,
            time_limit: Duration::from_secs(60),
            stall,
            ..SearchOptions::default()
        };
        global_bound(&s.tape, s.bounds.lo, s.bounds.hi, opts)
    }

    /// Files with one ranged param: in a norm's offset, in a product and a
    /// sine, as a blend width, as a twist rate, in a divisor.
    const RANGED: &[(&str, f64, f64)] = &[
        ("param q = 0.4 in [0.2, 0.8]; surface length(p) - q;", 0.2, 0.8),
        ("param q = 2 in [1, 3]; surface q * x + sin(q * y);", 1.0, 3.0),
        (
            "param q = 0.3 in [0.1, 0.5]; surface smin(length(p - [0.5, 0, 0]) - 0.6, box(p + [0.4, 0, 0], [0.5, 0.4, 0.3]), q);",
            0.1,
            0.5,
        ),
        (
            "param q = 1 in [0.5, 1.5]; bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5]; surface box(twist(p, q), [0.8, 1, 0.4]);",
            0.5,
            1.5,
        ),
        ("param q = 1 in [0.5, 2]; surface sin(x * q) / q + y / (q + 1);", 0.5, 2.0),
    ];

    fn at(src: &str, q: f64) -> crate::compile::Surface {
        let inputs = crate::compile::Inputs {
            time: 0.0,
            params: vec![("q".to_string(), q)],
        };
        crate::compile::compile_source_with(src, &inputs).expect("compiles")
    }

    fn range_bound(src: &str, q: f64) -> Bound {
        let opts = SearchOptions {
            max_cells: 60_000,
            time_limit: Duration::from_secs(60),
            ..SearchOptions::default()
        };
        at(src, q).automatic_bound(opts)
    }

    #[test]
    fn a_bound_over_a_range_holds_the_gradients_at_every_value_of_it() {
        let mut rng = super::super::Rng::new(5);
        for &(src, low, high) in RANGED {
            let b = range_bound(src, low);
            let l = b.value.expect("bounded");
            // The same bound whatever value the file is compiled at.
            for q in [high, 0.5 * (low + high)] {
                assert_eq!(range_bound(src, q).value, b.value, "{src} at {q}");
            }
            for seed in 0..24 {
                let q = low + (high - low) * rng.unit();
                let s = at(src, q);
                let g = super::super::sample_gradients(&s.tape, s.bounds.lo, s.bounds.hi, 2000, seed).max;
                assert!(
                    !super::super::below(l, g),
                    "{src}: |grad| {g} at q = {q} above the bound {l}"
                );
            }
        }
    }

    #[test]
    fn a_bound_over_a_range_is_tight_where_the_slope_grows_with_the_param() {
        let close = |src: &str, want: f64| {
            let l = range_bound(src, 1.5).value.expect("bounded");
            assert!((l - want).abs() <= 1e-9 * want, "{src}: {l} against {want}");
        };
        close("param q = 2 in [1, 3]; surface q * x;", 3.0);
        close("param q = 2 in [1, 3]; surface length(p) - q;", 1.0);
        close("param q = 2 in [1, 3]; surface (length(p) - 1) / q;", 1.0);
        // Split over the range, a divisor's dependency problem shrinks:
        // |grad| is at most hypot(cos(q x), 1), where the whole range at
        // once would bound `q / q` by the ratio of its ends.
        let src = "param q = 1 in [0.5, 2]; surface sin(x * q) / q + y;";
        let l = range_bound(src, 1.0).value.expect("bounded");
        assert!(l <= 1.02 * 2f64.sqrt(), "{l}");
    }

    #[test]
    fn a_search_says_whether_time_or_its_budget_ended_it() {
        let s = compile_source("surface (x^3 + y^3 + z^3 - 1) / (1 + x^2 + y^2 + z^2);").expect("compiles");
        let run = |max_cells, time_limit| {
            let opts = SearchOptions {
                max_cells,
                time_limit,
                ..SearchOptions::default()
            };
            global_bound(&s.tape, s.bounds.lo, s.bounds.hi, opts)
        };
        let by_cells = run(500, Duration::from_secs(60));
        assert!(!by_cells.timed_out && !by_cells.converged && by_cells.cells >= 500);
        assert_eq!(
            by_cells,
            run(500, Duration::from_secs(60)),
            "cells end it at the same cell"
        );
        let by_time = run(400_000, Duration::ZERO);
        assert!(by_time.timed_out && !by_time.converged);
        assert!(
            by_time.value.unwrap() >= by_cells.value.unwrap(),
            "fewer cells, a looser bound"
        );
    }

    #[test]
    fn a_stalled_search_stops_early_with_a_sound_bound() {
        // The jets of noise add every octave's slope: the bound stalls well
        // above the sampled maximum however far the cells are split.
        let src = "bounds [-1.6, -1.6, -1.6] .. [1.6, 1.6, 1.6];
            surface length(p) - 1 + 0.22 * fbm(p * 2.5, 2, 2, 0.5);";
        let full = search(src, 8 * STALL_FROM, None);
        let stalled = search(src, 8 * STALL_FROM, Some(1.01));
        assert_eq!(full.cells, 8 * STALL_FROM, "without the rule it searches to the budget");
        // Checked at STALL_FROM cells, then at twice as many.
        assert!(stalled.cells < 4 * STALL_FROM, "stopped at {} cells", stalled.cells);
        let (l, l_full) = (stalled.value.unwrap(), full.value.unwrap());
        assert!(l >= l_full && l >= stalled.sampled, "sound: {l} vs {l_full}");
        assert!(
            l <= 1.01 * l_full,
            "a stall is where little was left to gain: {l} vs {l_full}"
        );
        assert!(!stalled.converged);
    }

    #[test]
    fn a_search_that_keeps_tightening_is_not_stopped_by_the_stall_rule() {
        // A rational function: its bound keeps tightening (2.06 at 60 000
        // cells, 1.83 at 400 000; sampled 1.78), a few percent per doubling.
        let src = "bounds [-1.6, -1.6, -1.6] .. [1.6, 1.6, 1.6];
            surface (x^3 + y^3 + z^3 - 1) / (1 + x^2 + y^2 + z^2);";
        let with = search(src, 60_000, Some(1.01));
        assert!(with.cells > 4 * STALL_FROM, "the rule would not have been checked");
        assert_eq!(with, search(src, 60_000, None));
    }

    #[test]
    fn a_budget_of_units_stops_the_search_at_the_same_cell_on_any_number_of_threads() {
        let s = compile_source(
            "bounds [-1.6, -1.6, -1.6] .. [1.6, 1.6, 1.6];
             surface (x^3 + y^3 + z^3 - 1) / (1 + x^2 + y^2 + z^2);",
        )
        .expect("compiles");
        let cost = JetEval::cost(&s.tape);
        let opts = SearchOptions {
            tolerance: 1.001,
            max_units: 2993.5 * cost,
            time_limit: Duration::from_secs(60),
            ..SearchOptions::default()
        };
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a pool");
            pool.install(|| global_bound(&s.tape, s.bounds.lo, s.bounds.hi, opts))
        };
        let one = on(1);
        // The units end it: the first batch that reaches them is the last.
        assert!(!one.converged);
        assert!((2994..2994 + SPLIT_BATCH).contains(&one.cells), "{} cells", one.cells);
        for threads in [2, 3, 8] {
            assert_eq!(on(threads), one, "{threads} threads");
        }
    }
}
