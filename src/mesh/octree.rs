//! The octree over the grid: boxes proven free of the surface are skipped
//! whole, the rest split down to bricks of cells, which are contoured.
//!
//! A box is skipped when f, on its part of the bounds box, keeps one sign:
//! positive (the capped field is then positive all over the box), or
//! negative with the box inside the bounds (no cap crosses it either). The
//! proofs are the interval of f over the box (from pruning it, which also
//! gives the tape specialised to the box that its children and bricks
//! use) and the Lipschitz bound: f cannot reach 0 within `|f(c)| / L` of
//! the centre `c`, so a box of half diagonal below that has no zero.

use super::contour::{contour, Brick};
use super::grid::Grid;
use crate::eval::PointEval;
use crate::prune::Pruner;
use crate::tape::Tape;
use rayon::prelude::*;
use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};

/// Cells along each side of a brick: the octree's leaves, contoured from
/// one batch of corner values.
pub const BRICK: usize = 4;

thread_local! {
    static PRUNER: RefCell<Pruner> = RefCell::new(Pruner::new());
}

/// Counts of the walk, for the statistics.
#[derive(Default)]
pub struct Counts {
    /// Boxes visited.
    pub boxes: AtomicU64,
    /// Boxes skipped by the interval of f.
    pub interval_skips: AtomicU64,
    /// Boxes skipped by the Lipschitz bound.
    pub lipschitz_skips: AtomicU64,
    /// Bricks contoured.
    pub bricks: AtomicU64,
    /// Sum of the bricks' tape lengths.
    pub brick_tape_ops: AtomicU64,
    /// Cells resolved (skipped or contoured), for the progress.
    pub cells_done: AtomicU64,
}

/// One walk of the octree.
pub struct Walk<'a> {
    /// The grid.
    pub grid: &'a Grid,
    /// A bound of |grad f| over the bounds box, if one is known.
    pub lipschitz: Option<f64>,
    /// The counts so far.
    pub counts: Counts,
    /// Called with the share of cells resolved, from any thread.
    pub progress: &'a (dyn Fn(f64) + Sync),
}

impl Walk<'_> {
    /// The bricks of the box of `size` cells (a power of two) at cell `at`.
    pub fn descend(&self, tape: &Tape, at: [usize; 3], size: usize) -> Vec<Brick> {
        let n = self.grid.n;
        let end: [usize; 3] = std::array::from_fn(|a| (at[a] + size).min(n[a]));
        if (0..3).any(|a| end[a] <= at[a]) {
            return Vec::new();
        }
        self.counts.boxes.fetch_add(1, Ordering::Relaxed);
        let (lo, hi) = (self.grid.corner(at), self.grid.corner(end));
        let cells = (0..3).map(|a| (end[a] - at[a]) as u64).product::<u64>();
        let clo: [f64; 3] = std::array::from_fn(|a| lo[a].max(self.grid.lo[a]));
        let chi: [f64; 3] = std::array::from_fn(|a| hi[a].min(self.grid.hi[a]));
        if (0..3).any(|a| clo[a] > chi[a]) {
            self.done(cells);
            return Vec::new();
        }
        let within = (0..3).all(|a| lo[a] > self.grid.lo[a] && hi[a] < self.grid.hi[a]);
        let pruned = PRUNER.with_borrow_mut(|p| p.prune(tape, clo, chi));
        let one_sign = |lo: f64, hi: f64| lo > 0.0 || (hi < 0.0 && within);
        if pruned.range.is_some_and(|r| one_sign(r.lo, r.hi)) {
            self.counts.interval_skips.fetch_add(1, Ordering::Relaxed);
            self.done(cells);
            return Vec::new();
        }
        let tape = pruned.tape.as_ref().unwrap_or(tape);
        if self.lipschitz_clears(tape, clo, chi, within) {
            self.counts.lipschitz_skips.fetch_add(1, Ordering::Relaxed);
            self.done(cells);
            return Vec::new();
        }
        if size <= BRICK {
            let brick = contour(self.grid, tape, at, std::array::from_fn(|a| end[a] - at[a]));
            self.counts.bricks.fetch_add(1, Ordering::Relaxed);
            self.counts
                .brick_tape_ops
                .fetch_add(tape.len() as u64, Ordering::Relaxed);
            self.done(cells);
            return vec![brick];
        }
        let half = size / 2;
        (0..8usize)
            .into_par_iter()
            .flat_map_iter(|c| {
                let child = std::array::from_fn(|a| at[a] + half * (c >> a & 1));
                self.descend(tape, child, half)
            })
            .collect()
    }

    /// Whether the Lipschitz bound proves the box `[lo, hi]` (inside the
    /// bounds box if `within`) free of the capped field's zeros.
    fn lipschitz_clears(&self, tape: &Tape, lo: [f64; 3], hi: [f64; 3], within: bool) -> bool {
        let Some(l) = self.lipschitz else { return false };
        let c: [f64; 3] = std::array::from_fn(|a| 0.5 * (lo[a] + hi[a]));
        let half_diagonal = 0.5 * (0..3).map(|a| (hi[a] - lo[a]).powi(2)).sum::<f64>().sqrt();
        let f = PointEval::new(tape).eval(c);
        f.abs() > l * half_diagonal && (f > 0.0 || within)
    }

    fn done(&self, cells: u64) {
        let total = self.grid.n.iter().map(|&c| c as u64).product::<u64>();
        let now = self.counts.cells_done.fetch_add(cells, Ordering::Relaxed) + cells;
        (self.progress)(now as f64 / total as f64);
    }
}
