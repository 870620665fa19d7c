//! Exact counts of what a render evaluates: points, ops, prunes and segment tests.

use crate::lipschitz::Jet;
use crate::prune::Pruned;
use crate::render::bounds::store::BuildCounts;
use crate::render::field::Field;
use crate::tape::Tape;
use glam::DVec3;
use std::sync::atomic::{AtomicU64, Ordering};

/// A [`Field`] wrapper that counts every point passed to `eval_batch` and
/// `eval_grad` (and to pruned tapes), the ops those points ran, the boxes
/// pruned and the rays' segment tests.
pub struct CountingField<'f> {
    inner: &'f dyn Field,
    count: AtomicU64,
    ops: AtomicU64,
    prunes: AtomicU64,
    segments: AtomicU64,
    segment_intervals: AtomicU64,
}

impl<'f> CountingField<'f> {
    /// Wraps `inner` with counters starting at zero.
    pub fn new(inner: &'f dyn Field) -> Self {
        Self {
            inner,
            count: AtomicU64::new(0),
            ops: AtomicU64::new(0),
            prunes: AtomicU64::new(0),
            segments: AtomicU64::new(0),
            segment_intervals: AtomicU64::new(0),
        }
    }

    /// Segment jets so far (one interval jet of the field each).
    pub fn segments(&self) -> u64 {
        self.segments.load(Ordering::Relaxed)
    }

    /// Segment boxes given a sound interval so far (every segment test's
    /// first look; those it leaves open get a jet too).
    pub fn segment_intervals(&self) -> u64 {
        self.segment_intervals.load(Ordering::Relaxed)
    }

    /// Points evaluated so far (batch points plus gradient points).
    pub fn count(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }

    /// Tape ops per evaluated point, on average; `None` if the field is not a
    /// tape (or nothing was evaluated).
    pub fn mean_tape_len(&self) -> Option<f64> {
        self.inner.tape_len()?;
        let n = self.count();
        (n > 0).then(|| self.ops.load(Ordering::Relaxed) as f64 / n as f64)
    }

    /// Boxes pruned so far (one interval evaluation of a tape each).
    pub fn prunes(&self) -> u64 {
        self.prunes.load(Ordering::Relaxed)
    }

    /// The counts of evaluations, their ops and prunes so far.
    pub(crate) fn build_counts(&self) -> BuildCounts {
        BuildCounts {
            points: self.count(),
            ops: self.ops.load(Ordering::Relaxed),
            prunes: self.prunes(),
        }
    }

    /// Adds `counts` of work done elsewhere for this render (a grid of local
    /// bounds loaded from a cache, with the counts of its build).
    pub(crate) fn add_counts(&self, counts: BuildCounts) {
        self.count.fetch_add(counts.points, Ordering::Relaxed);
        self.ops.fetch_add(counts.ops, Ordering::Relaxed);
        self.prunes.fetch_add(counts.prunes, Ordering::Relaxed);
    }

    /// Evaluates a tape that [`Field::prune`] returned, counting its points and ops.
    pub(crate) fn eval_tape(&self, tape: &Tape, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        self.record(out.len(), Some(tape.len()));
        crate::render::tape_field::eval_tape_batch(tape, xs, ys, zs, out);
    }

    /// The gradients of f at `points` by a tape that [`Field::prune`]
    /// returned for a box holding them, counted as one point each.
    pub(crate) fn grads_tape(&self, tape: &Tape, points: &[DVec3], out: &mut [DVec3]) {
        self.record(points.len(), Some(tape.len()));
        crate::render::tape_field::eval_tape_grads(tape, points, out);
    }

    /// Counts `points` evaluated by a tape of `len` ops (unknown: not a tape).
    fn record(&self, points: usize, len: Option<usize>) {
        self.count.fetch_add(points as u64, Ordering::Relaxed);
        if let Some(len) = len {
            self.ops.fetch_add((points * len) as u64, Ordering::Relaxed);
        }
    }
}

impl Field for CountingField<'_> {
    fn bounds(&self) -> (DVec3, DVec3) {
        self.inner.bounds()
    }

    fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        self.record(out.len(), self.inner.tape_len());
        self.inner.eval_batch(xs, ys, zs, out);
    }

    fn eval_grad(&self, p: DVec3) -> (f64, DVec3) {
        self.record(1, self.inner.tape_len());
        self.inner.eval_grad(p)
    }

    fn eval_grads(&self, points: &[DVec3], out: &mut [DVec3]) {
        self.record(points.len(), self.inner.tape_len());
        self.inner.eval_grads(points, out);
    }

    /// Not counted: bounds over boxes are not point evaluations.
    fn local_jets(&self, boxes: &[[DVec3; 2]], out: &mut [Jet]) -> bool {
        self.inner.local_jets(boxes, out)
    }

    /// Not counted, as [`local_jets`](Field::local_jets).
    fn local_jets_by(&self, tape: Option<&Tape>, boxes: &[[DVec3; 2]], out: &mut [Jet]) -> bool {
        self.inner.local_jets_by(tape, boxes, out)
    }

    /// Counted in [`segments`](Self::segments).
    fn segment_jets(&self, boxes: &[[DVec3; 2]], out: &mut [Jet]) -> bool {
        self.segments.fetch_add(boxes.len() as u64, Ordering::Relaxed);
        self.inner.segment_jets(boxes, out)
    }

    /// Counted in [`segment_intervals`](Self::segment_intervals).
    fn one_signed(&self, boxes: &[[DVec3; 2]], out: &mut [bool]) {
        self.segment_intervals.fetch_add(boxes.len() as u64, Ordering::Relaxed);
        self.inner.one_signed(boxes, out);
    }

    fn local_cost(&self) -> f64 {
        self.inner.local_cost()
    }

    fn content_key(&self) -> Option<u128> {
        self.inner.content_key()
    }

    fn grid_cost(&self, cells: u32) -> f64 {
        self.inner.grid_cost(cells)
    }

    /// Counted in [`prunes`](Self::prunes), not as point evaluations.
    fn prune(&self, within: Option<&Tape>, lo: DVec3, hi: DVec3) -> Option<Pruned> {
        let p = self.inner.prune(within, lo, hi)?;
        self.prunes.fetch_add(1, Ordering::Relaxed);
        Some(p)
    }

    fn tape_len(&self) -> Option<usize> {
        self.inner.tape_len()
    }
}
