//! What every marcher of a render shares: the bound (global, and local if
//! built), the box, the eye and the step cap; and the pixel footprint.

use crate::render::bounds::local::LocalBounds;
use crate::render::setup::camera::box_corners;
use glam::DVec3;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// March steps that one jet cost unit
/// ([`Field::local_cost`](crate::render::Field::local_cost)) is worth: a
/// crawling ray tests the segment ahead once its steps have cost what the
/// test does (BENCHMARKS.md, "Segment tests of crawling rays").
const STEPS_PER_JET_UNIT: f64 = 0.4;

/// Data every marcher of a render shares.
#[derive(Clone, Debug)]
pub(crate) struct MarchParams {
    /// 1 / L.
    inv_l: f64,
    /// Local bounds, if the render uses them.
    local: Option<Arc<LocalBounds>>,
    /// Bounds box, low corner.
    pub lo: DVec3,
    /// Bounds box, high corner.
    pub hi: DVec3,
    /// Camera position (apex of every sample cone).
    pub eye: DVec3,
    /// Distance from the eye to the farthest box corner.
    pub r_far: f64,
    /// Cap on evaluations per ray.
    pub max_steps: u32,
    /// What a segment test costs, in march steps (0: no segment tests).
    pub(super) segment_cost: u32,
    /// The longest segment tested: the grid's smallest cell side (a jet's
    /// cost is measured on boxes of a cell, and a noise's grows with its box).
    pub(super) max_segment: f64,
    /// Rays that reached the cap without a hit (and so count as misses).
    pub(super) capped: Arc<AtomicU64>,
}

impl MarchParams {
    /// Parameters for bound `lipschitz` over `lo..hi` seen from `eye`.
    pub fn new(lipschitz: f64, (lo, hi): (DVec3, DVec3), eye: DVec3, max_steps: u32) -> Self {
        let r_far = box_corners(lo, hi)
            .into_iter()
            .map(|corner| eye.distance(corner))
            .fold(0.0, f64::max);
        Self {
            inv_l: 1.0 / lipschitz,
            local: None,
            lo,
            hi,
            eye,
            r_far,
            max_steps,
            segment_cost: 0,
            max_segment: 0.0,
            capped: Arc::new(AtomicU64::new(0)),
        }
    }

    /// Rays so far that reached the step cap and were called misses: holes
    /// in the image if any of them should have hit (a bound far too loose).
    pub fn capped_rays(&self) -> u64 {
        self.capped.load(Ordering::Relaxed)
    }

    /// The global bound L.
    pub fn lipschitz(&self) -> f64 {
        1.0 / self.inv_l
    }

    /// The same parameters with local bounds.
    pub fn with_local(mut self, local: LocalBounds) -> Self {
        self.local = Some(Arc::new(local));
        self
    }

    /// Uses `local` from now on in place of the local bounds held (the
    /// marchers' states hold no fact of the old ones, only empty distances,
    /// which stay true), with the longest segment its cells set.
    pub fn replace_local(&mut self, local: LocalBounds) {
        if self.segment_cost > 0 {
            self.max_segment = local.cell_size().min_element();
        }
        self.local = Some(Arc::new(local));
    }

    /// The same parameters with segment tests for crawling rays, whose jets
    /// cost `jet_cost` units ([`Field::local_cost`](crate::render::Field::local_cost)) each; only with local
    /// bounds, whose cells set the longest segment.
    pub fn with_segments(mut self, jet_cost: f64) -> Self {
        if let Some(local) = &self.local {
            self.segment_cost = (jet_cost * STEPS_PER_JET_UNIT).ceil().clamp(1.0, f64::from(u32::MAX)) as u32;
            self.max_segment = local.cell_size().min_element();
        }
        self
    }

    /// A radius about `p` (a point of the box) holding no surface of the box,
    /// given `f = f(p)`: `|f| / L`, or more from the local bounds.
    pub fn empty_radius(&self, p: DVec3, f: f64) -> f64 {
        match &self.local {
            Some(local) => local.empty_radius(p, f.abs()),
            None => f.abs() * self.inv_l,
        }
    }

    /// A distance along the unit direction `dir` from `p` (a point of the
    /// box) with no surface of the box before it, given `f = f(p)`: `|f| / L`,
    /// or more from the local bounds (which know the slope along `dir`).
    pub fn ray_free(&self, p: DVec3, dir: DVec3, f: f64) -> f64 {
        match &self.local {
            Some(local) => local.ray_free(p, dir, f),
            None => f.abs() * self.inv_l,
        }
    }

    /// How far beyond its front at `p` (a point of the box, where f is `f`)
    /// the cone about the unit `axis` with its apex `r` before `p` and
    /// half-angle `a` (`sin_cos_a`) surely holds no surface of the box, from
    /// the local bounds ([`LocalBounds::cone_free`]); 0 without them (the
    /// ball of radius `|f| / L` is as good then).
    pub fn cone_free(&self, p: DVec3, axis: DVec3, r: f64, sin_cos_a: (f64, f64), f: f64) -> f64 {
        self.local
            .as_ref()
            .map_or(0.0, |local| local.cone_free(p, axis, r, sin_cos_a, f))
    }

    /// Bounds of the slope of f along the unit direction `dir` over the
    /// segment from `a` to `b` (points of the box), from the local bounds;
    /// `None` without them.
    pub fn slope_along(&self, a: DVec3, b: DVec3, dir: DVec3) -> Option<(f64, f64)> {
        self.local.as_ref().map(|local| local.slope_along(a, b, dir))
    }

    /// A bound of |grad f| near `p` (a point of the box): its cell's, or `L`.
    pub fn bound_near(&self, p: DVec3) -> f64 {
        match &self.local {
            Some(local) => local.cell_bound(p),
            None => 1.0 / self.inv_l,
        }
    }

    /// Nearest point of the box.
    pub fn clamp(&self, p: DVec3) -> DVec3 {
        p.clamp(self.lo, self.hi)
    }

    /// The parameter interval where the ray `o + t d` is inside the box, if any.
    pub fn box_span(&self, o: DVec3, d: DVec3) -> Option<(f64, f64)> {
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for axis in 0..3 {
            let (o, d, lo, hi) = (o[axis], d[axis], self.lo[axis], self.hi[axis]);
            if d == 0.0 {
                if o < lo || o > hi {
                    return None;
                }
            } else {
                let (a, b) = ((lo - o) / d, (hi - o) / d);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        (t0 <= t1).then_some((t0, t1))
    }
}

/// How wide a ray's pixel (or sub-pixel) is at distance `t`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Footprint {
    /// Growth per unit of distance (the pixel angle).
    pub per_unit: f64,
    /// Lower limit (keeps probes finite near the origin; the width for shadow rays).
    pub min: f64,
}

impl Footprint {
    /// Footprint at distance `t`.
    pub fn at(&self, t: f64) -> f64 {
        (self.per_unit * t).max(self.min)
    }
}
