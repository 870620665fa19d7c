//! The surface interface, exact evaluation counting and batched parallel evaluation.

use glam::DVec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// What the tracers need of a surface.
pub trait Field: Sync {
    /// The box in which f is defined and the Lipschitz bound holds.
    fn bounds(&self) -> (glam::DVec3, glam::DVec3);
    /// `out[i] = f(xs[i], ys[i], zs[i])`; all slices the same length, any length (the implementation batches internally).
    fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]);
    /// f and its gradient at p (for shading normals).
    fn eval_grad(&self, p: glam::DVec3) -> (f64, glam::DVec3);
    /// Local Lipschitz bounds: `out[i] >= sup |grad f|` over the box
    /// `boxes[i] = [lo, hi]` (infinite or NaN where unknown), as cheap sound
    /// bounds for [`LocalBounds`](super::LocalBounds). Returns false, leaving
    /// `out` alone, when the field has none (the default): the tracers then use
    /// the global bound everywhere.
    fn local_lipschitz(&self, boxes: &[[DVec3; 2]], out: &mut [f64]) -> bool {
        let _ = (boxes, out);
        false
    }
}

/// A [`Field`] wrapper that counts every point passed to `eval_batch` and `eval_grad`.
pub struct CountingField<'f> {
    inner: &'f dyn Field,
    count: AtomicU64,
}

impl<'f> CountingField<'f> {
    /// Wraps `inner` with a counter starting at zero.
    pub fn new(inner: &'f dyn Field) -> Self {
        Self {
            inner,
            count: AtomicU64::new(0),
        }
    }

    /// Points evaluated so far (batch points plus gradient points).
    pub fn count(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }
}

impl Field for CountingField<'_> {
    fn bounds(&self) -> (DVec3, DVec3) {
        self.inner.bounds()
    }

    fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        self.count.fetch_add(out.len() as u64, Ordering::Relaxed);
        self.inner.eval_batch(xs, ys, zs, out);
    }

    fn eval_grad(&self, p: DVec3) -> (f64, DVec3) {
        self.count.fetch_add(1, Ordering::Relaxed);
        self.inner.eval_grad(p)
    }

    /// Not counted: bounds over boxes are not point evaluations.
    fn local_lipschitz(&self, boxes: &[[DVec3; 2]], out: &mut [f64]) -> bool {
        self.inner.local_lipschitz(boxes, out)
    }
}

/// Points per `eval_batch` call and per parallel work item.
pub(crate) const CHUNK: usize = 256;

/// Something that marches: it asks for f at one point per round and consumes the value.
pub(crate) trait Probe: Send {
    /// Extra data every probe of a round shares.
    type Shared: Sync;
    /// The point at which f is wanted next (only called on live probes).
    fn query(&self, shared: &Self::Shared) -> DVec3;
    /// Consumes f at the queried point.
    fn advance(&mut self, f: f64, shared: &Self::Shared);
}

/// One round: every probe gets f at its query point. Points are gathered into
/// structure-of-arrays batches of [`CHUNK`] and evaluated in parallel.
pub(crate) fn eval_round<P: Probe>(field: &dyn Field, probes: &mut [P], shared: &P::Shared) {
    if probes.len() <= CHUNK {
        // One batch: not worth a trip through the thread pool.
        eval_chunk(field, probes, shared);
    } else {
        probes
            .par_chunks_mut(CHUNK)
            .for_each(|chunk| eval_chunk(field, chunk, shared));
    }
}

/// Gathers at most [`CHUNK`] query points into arrays, evaluates them in one
/// `eval_batch` call and hands the values back.
fn eval_chunk<P: Probe>(field: &dyn Field, chunk: &mut [P], shared: &P::Shared) {
    {
        let n = chunk.len();
        let mut xs = [0.0; CHUNK];
        let mut ys = [0.0; CHUNK];
        let mut zs = [0.0; CHUNK];
        let mut out = [0.0; CHUNK];
        for (k, probe) in chunk.iter().enumerate() {
            let p = probe.query(shared);
            xs[k] = p.x;
            ys[k] = p.y;
            zs[k] = p.z;
        }
        field.eval_batch(&xs[..n], &ys[..n], &zs[..n], &mut out[..n]);
        for (probe, &f) in chunk.iter_mut().zip(&out[..n]) {
            probe.advance(f, shared);
        }
    }
}

/// Gradients of f at many points, in parallel.
pub(crate) fn gradients(field: &dyn Field, points: &[DVec3]) -> Vec<DVec3> {
    points
        .par_iter()
        .with_min_len(64)
        .map(|&p| field.eval_grad(p).1)
        .collect()
}
