//! Tape specialisation: which samples prune the tape they evaluate, over
//! what part of their cone, and which pruned tapes are worth keeping.

use super::ProgressiveRender;
use crate::render::field::Field;
use crate::render::march::GRAZE_FRACTION;
use crate::render::progressive::cone::{Cone, ConeState};
use rayon::prelude::*;

/// A pruned tape is kept only if at most this fraction of its parent's
/// length: each kept tape splits the evaluator's batches, and a tape not
/// much shorter saves less than its smaller batches cost (BENCHMARKS.md,
/// "Tape pruning").
const PRUNE_KEEP: f64 = 0.6;

/// Cones of at most this many pixels prune over the part of the cone within
/// [`NEAR_DEPTH`] widths of their front, where they meet the surface:
/// smaller cones' batches of one tape are too small to repay the prune,
/// larger cones' tapes stay long (BENCHMARKS.md, "Tape pruning").
const NEAR_AREA: u32 = 64;

/// Depth of the near segment, in cone widths at its front.
const NEAR_DEPTH: f64 = 8.0;

/// Pruned tapes are kept only for fields of at least this many ops: on
/// shorter ones an evaluation costs less than the marching around it, so
/// pruning and smaller batches cannot pay for themselves. Coarse samples
/// still prune to find empty cones.
pub(super) const MIN_PRUNE_OPS: usize = 4096;

impl ProgressiveRender<'_> {
    /// Prunes the tapes of the cones just spawned and takes them in. The
    /// first, coarse cones prune over all of the cone inside the box: one
    /// over which that proves f has no zero, and keeps it too far from 0 for
    /// the graze rule, is background at once (every ray through it would
    /// miss). Small cones then prune over the segment near their front
    /// ([`NEAR_AREA`]), for their own steps, their children's and their
    /// rays'. In parallel.
    pub(super) fn settle(&mut self) {
        let mut newborn = std::mem::take(&mut self.scratch.newborn);
        if self.pruning {
            let jobs = (0..newborn.len()).filter(|&k| newborn[k].coarse && newborn[k].state == ConeState::March);
            let jobs = jobs.collect();
            self.prune_cones(&mut newborn, jobs, |c| c.far(), true);
            let near = |c: &Cone| {
                self.keep_tapes
                    && c.state == ConeState::March
                    && c.rect.w * c.rect.h <= NEAR_AREA
                    && c.tapes.near_end < c.r
            };
            let jobs = (0..newborn.len()).filter(|&k| near(&newborn[k])).collect();
            self.prune_cones(&mut newborn, jobs, |c| c.r + NEAR_DEPTH * c.width(), false);
        }
        for cone in newborn.drain(..) {
            self.add_cone(cone);
        }
        self.scratch.newborn = newborn;
    }

    /// Prunes, for the cones numbered in `jobs`, their tape over the cone
    /// between its front and `end`: the whole rest of it (`whole`, which may
    /// make the cone background), or the near segment.
    fn prune_cones(&mut self, cones: &mut [Cone], jobs: Vec<usize>, end: impl Fn(&Cone) -> f64 + Sync, whole: bool) {
        let (field, tapes, mp, stop) = (&self.ctx.field, &self.tapes, &self.ctx.mp, &self.ctx.stop);
        let results: Vec<_> = jobs
            .par_iter()
            .map(|&k| {
                // A long tape's prunes take long: a stopped render ends
                // them, and its cones keep their tapes (as where the field
                // cannot prune).
                if stop.should_stop() {
                    return None;
                }
                let c = &cones[k];
                let (lo, hi) = c.segment(end(c), mp);
                field.prune(tapes.tape(c.tapes.far), lo, hi)
            })
            .collect();
        for (k, result) in jobs.into_iter().zip(results) {
            let Some(pruned) = result else {
                self.pruning = false; // the field cannot prune, or the render stopped
                return;
            };
            let cone = &mut cones[k];
            if whole {
                let margin = mp.lipschitz() * GRAZE_FRACTION * self.ctx.footprint.at(cone.far());
                if pruned.range.is_some_and(|r| r.lo > margin || r.hi < -margin) {
                    cone.state = ConeState::Background;
                    continue;
                }
            }
            let parent_len = self
                .tapes
                .tape(cone.tapes.far)
                .map_or(field.tape_len(), |t| Some(t.len()));
            // A tape not much shorter than its parent's is not worth holding.
            let id = pruned
                .tape
                .zip(parent_len)
                .filter(|(tape, len)| self.keep_tapes && tape.len() as f64 <= PRUNE_KEEP * *len as f64)
                .and_then(|(tape, _)| self.tapes.insert(tape))
                .unwrap_or(cone.tapes.far);
            if whole {
                cone.tapes.far = id;
            } else {
                // Also when nothing was gained: children do not try again
                // before they pass the segment.
                (cone.tapes.near, cone.tapes.near_end) = (id, end(cone));
            }
        }
    }
}
