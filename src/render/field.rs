//! What the tracers need of a surface.

use crate::lipschitz::Jet;
use crate::prune::Pruned;
use crate::tape::Tape;
use glam::DVec3;

/// What the tracers need of a surface.
pub trait Field: Sync {
    /// The box in which f is defined and the Lipschitz bound holds.
    fn bounds(&self) -> (glam::DVec3, glam::DVec3);
    /// `out[i] = f(xs[i], ys[i], zs[i])`; all slices the same length, any length (the implementation batches internally).
    fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]);
    /// f and its gradient at p (for shading normals).
    fn eval_grad(&self, p: glam::DVec3) -> (f64, glam::DVec3);
    /// The gradients of f at `points` into `out` (by default one
    /// [`eval_grad`](Self::eval_grad) each; a tape does them together).
    fn eval_grads(&self, points: &[DVec3], out: &mut [DVec3]) {
        for (o, &p) in out.iter_mut().zip(points) {
            *o = self.eval_grad(p).1;
        }
    }
    /// Local bounds: `out[i]` encloses f and its partials over the box
    /// `boxes[i] = [lo, hi]`, and bounds |grad f| there (infinite or NaN where
    /// unknown), as cheap sound facts for [`LocalBounds`](super::LocalBounds).
    /// Returns false, leaving `out` alone, when the field has none (the
    /// default): the tracers then use the global bound everywhere. With
    /// empty slices it does no work and says whether the field has local
    /// jets at all (how the grid's size is planned).
    fn local_jets(&self, boxes: &[[DVec3; 2]], out: &mut [Jet]) -> bool {
        let _ = (boxes, out);
        false
    }
    /// [`local_jets`](Self::local_jets) by `tape`, a tape that
    /// [`prune`](Self::prune) returned for a box holding every box (`None`:
    /// the field's own). A pruned tape's jets cost less and are as sound:
    /// it equals f all over its box.
    fn local_jets_by(&self, tape: Option<&Tape>, boxes: &[[DVec3; 2]], out: &mut [Jet]) -> bool {
        let _ = tape;
        self.local_jets(boxes, out)
    }
    /// [`local_jets`](Self::local_jets) for the rays' segment tests
    /// (in the marching of rays), which [`CountingField`](super::CountingField) counts apart from the
    /// grid's build.
    fn segment_jets(&self, boxes: &[[DVec3; 2]], out: &mut [Jet]) -> bool {
        self.local_jets(boxes, out)
    }
    /// Whether f surely keeps one sign (is never 0) over each box, into
    /// `out`, from a sound interval ([`crate::eval::SoundInterval`]): the
    /// cheap first look of the rays' segment tests (by default nothing is
    /// known: all false).
    fn one_signed(&self, boxes: &[[DVec3; 2]], out: &mut [bool]) {
        let _ = boxes;
        out.fill(false);
    }
    /// The cost of one box of [`local_jets`](Self::local_jets), in units of
    /// the jet of one arithmetic op, for sizing the grid of local bounds.
    fn local_cost(&self) -> f64 {
        1.0
    }
    /// The cost of all the boxes of a grid of `cells^3` over the bounds box
    /// (in the units of [`local_cost`](Self::local_cost)), for choosing its
    /// size: by default `cells^3` times `local_cost`; less where the cost
    /// of a box falls as it shrinks (a blob set meets fewer blobs).
    fn grid_cost(&self, cells: u32) -> f64 {
        f64::from(cells).powi(3) * self.local_cost()
    }
    /// The field's tape pruned to the box `[lo, hi]` ([`crate::prune`]):
    /// `within` is a tape this method returned for a box holding this one
    /// (`None`: the whole field). `None` (the default) when the field is not
    /// a tape: the tracers then evaluate `eval_batch` everywhere.
    fn prune(&self, within: Option<&Tape>, lo: DVec3, hi: DVec3) -> Option<Pruned> {
        let _ = (within, lo, hi);
        None
    }
    /// Ops per point of `eval_batch`, when the field is a tape.
    fn tape_len(&self) -> Option<usize> {
        None
    }
    /// A 128-bit hash of f and its box: fields with equal keys are the same
    /// field, so work done on one (a grid of local bounds) holds for the
    /// other. `None` (the default): unknown, and nothing is shared.
    fn content_key(&self) -> Option<u128> {
        None
    }
}
