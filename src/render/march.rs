//! Per-ray Lipschitz stepping and the hit rule, shared by the ray caster, the
//! progressive tracer's pixel stage, anti-aliasing sub-samples and shadow rays.
//!
//! A ray steps `t += |f|/L`, or further by the local bounds' slope of f along
//! it (sound: never across the surface). Once the empty distance ahead is
//! below the footprint `w(t)`, it probes `f` one footprint ahead; a sign
//! change between two evaluated points inside the box is a hit, refined by
//! secant-guided steps and a final secant. An empty distance below
//! [`GRAZE_FRACTION`] of the footprint (a graze that would otherwise crawl)
//! probes [`GRAZE_PROBES`] footprints ahead: a sign change there is a hit,
//! refined as above (where f vanishes to a higher order, as on the heart's
//! equator, the crawl stops footprints short of the surface). Without one,
//! differences a [`CONFIRM_STEP`] of the footprint long estimate |grad f|
//! at the front, which is a hit only where `|f| / |grad f|` puts the
//! surface within [`GRAZE_HIT_FRACTION`] of the footprint; else the ray
//! marches on (a bound far above |grad f| must not swell the surface), and
//! grazes again only once `|f|` has fallen to a quarter. `|f|/L` below a
//! tolerance is never, by itself, a hit.

use super::camera::box_corners;
use super::field::{eval_round, Field, Probe, SegmentFact};
use super::hood::Hood;
use super::local::LocalBounds;
use super::pieces::{PieceId, WHOLE};
use super::stop::Stop;
use crate::lipschitz::Jet;
use glam::DVec3;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Below this fraction of the footprint the empty radius alone makes a hit.
pub(crate) const GRAZE_FRACTION: f64 = 1e-3;
/// Footprints probed ahead of a graze for a sign change.
const GRAZE_PROBES: u32 = 4;
/// The step, in footprints, of the differences that estimate |grad f| at a
/// graze before it counts as a hit.
const CONFIRM_STEP: f64 = 1.0 / 64.0;
/// A graze with no sign change ahead is a hit where `|f| / |grad f|` puts
/// the surface within this fraction of the footprint: the pixel's footprint
/// meets it. (Where f touches 0 to order k, as `g^k` does, `|f| / |grad f|`
/// is a k-th of the distance: a sixteenth of a footprint left `g^2` and
/// `g^4` surfaces to crawl to the step cap under loose bounds.)
const GRAZE_HIT_FRACTION: f64 = 0.5;
/// Refinement stops once the bracket is this fraction of the footprint.
const BRACKET_FRACTION: f64 = 1.0 / 16.0;
/// A probe aimed at a predicted crossing lands this fraction of the footprint beyond it.
const PREDICT_BEYOND: f64 = 0.5 * BRACKET_FRACTION;
/// Refinement steps that try points beside the secant's root before plain
/// bisection takes over (a smooth f is done after two).
const SECANT_TRIES: u32 = 4;
/// Cap on refinement steps (only reached when L is far below the true bound).
const MAX_REFINE: u32 = 64;
/// March steps that one jet cost unit ([`Field::local_cost`]) is worth, for
/// the segment tests. Measured with `benches/segments.sh` (BENCHMARKS.md,
/// "Segment tests of crawling rays"): a unit took 0.04 to 0.07 us
/// over boxes of a 32^3 grid's cell on nine fields (polynomials, blob sets,
/// CSG, the gyroid; a noise 0.16 us), a step of a ray about 0.11 us of one
/// core (clebsch); of 0.1, 0.2 and 0.4 steps per unit, 0.4 rendered
/// clebsch, barth, the heart and blobs_many fastest and 10 000 blobs as fast.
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
    segment_cost: u32,
    /// The longest segment tested: the grid's smallest cell side (a jet's
    /// cost is measured on boxes of a cell, and a noise's grows with its box).
    max_segment: f64,
    /// Rays that reached the cap without a hit (and so count as misses).
    capped: Arc<AtomicU64>,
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

    /// The same parameters with segment tests for crawling rays, whose jets
    /// cost `jet_cost` units ([`Field::local_cost`]) each; only with local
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

/// How a ray ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Outcome {
    /// Surface at this distance along the ray.
    Hit(f64),
    /// No surface (left the box, non-finite f, or step cap).
    Miss,
}

#[derive(Clone, Copy, Debug)]
enum Phase {
    Step,
    Probe {
        tp: f64,
        d: f64,
    },
    Refine {
        lo: f64,
        f_lo: f64,
        hi: f64,
        f_hi: f64,
        n: u32,
        /// Where f is evaluated next, inside `(lo, hi)`.
        at: f64,
    },
    /// After a graze at the front: the `k`th probe, at `tp`, for a sign
    /// change beyond `lo` (the last point known to have the front's sign,
    /// `f_lo`).
    Graze {
        tp: f64,
        k: u32,
        lo: f64,
        f_lo: f64,
    },
    /// The graze at the front found no sign change ahead: the `axis`th of
    /// the evaluations a [`CONFIRM_STEP`] off it along each axis, whose
    /// differences estimate |grad f| there (`sum_sq`: their squares so far).
    Confirm {
        axis: usize,
        sum_sq: f64,
    },
    /// A jet of f over the box around the segment `[t, t + len]` ahead is
    /// wanted (`d`: the empty distance the point bounds gave).
    Segment {
        len: f64,
        d: f64,
    },
    Done(Outcome),
}

/// Where and how a ray starts.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RaySpec {
    /// Origin.
    pub origin: DVec3,
    /// Unit direction.
    pub dir: DVec3,
    /// Distance up to which the ray is already known to be empty.
    pub t_start: f64,
    /// Distance beyond which nothing matters (a light), or infinity.
    pub t_end: f64,
    /// Footprint along the ray.
    pub footprint: Footprint,
    /// Steps already spent (by the cone this ray continues).
    pub steps: u32,
}

/// One ray's march state.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RayMarch {
    /// Caller's tag (pixel index, sub-sample index...).
    pub id: usize,
    origin: DVec3,
    dir: DVec3,
    footprint: Footprint,
    t: f64,
    t_exit: f64,
    last_t: f64,
    last_f: f64,
    /// The evaluated point before `last_t` on the same side of the surface.
    prev_t: f64,
    prev_f: f64,
    /// A probe beyond the front whose value had the front's sign but could
    /// not be joined to it yet: where, its f, and how far before it is empty.
    probed_t: f64,
    probed_f: f64,
    probed_back: f64,
    phase: Phase,
    steps: u32,
    /// Steps taken short of a footprint since the last segment test (see
    /// [`RayMarch::crawls`]).
    crawl: u32,
    /// The length for the next segment test (0: none yet).
    seg_len: f64,
    /// The pruned tape it evaluates beyond `near_end` (its cone's).
    pub piece: PieceId,
    /// A graze may end the ray only where `|f|` is below this: a quarter of
    /// its value at the last graze that was not confirmed (infinite before).
    graze_below: f64,
    /// Its cone's tape pruned near the cone's front, valid up to `near_end`.
    pub near: PieceId,
    /// Distance up to which `near` holds.
    pub near_end: f64,
}

impl RayMarch {
    /// A ray starting where `spec.t_start` and the box allow.
    pub fn new(id: usize, spec: RaySpec, mp: &MarchParams) -> Self {
        let mut ray = Self {
            id,
            origin: spec.origin,
            dir: spec.dir,
            footprint: spec.footprint,
            t: spec.t_start.max(0.0),
            t_exit: 0.0,
            last_t: 0.0,
            last_f: f64::NAN,
            prev_t: 0.0,
            prev_f: f64::NAN,
            probed_t: f64::NEG_INFINITY,
            probed_f: f64::NAN,
            probed_back: 0.0,
            phase: Phase::Step,
            steps: spec.steps,
            crawl: 0,
            seg_len: 0.0,
            graze_below: f64::INFINITY,
            piece: WHOLE,
            near: WHOLE,
            near_end: f64::NEG_INFINITY,
        };
        match mp.box_span(spec.origin, spec.dir) {
            Some((t0, t1)) => {
                ray.t = ray.t.max(t0);
                ray.t_exit = t1.min(spec.t_end);
                if ray.t.is_nan() || ray.t > ray.t_exit {
                    ray.phase = Phase::Done(Outcome::Miss);
                } else if spec.steps >= mp.max_steps {
                    // The samples it carries on from spent the cap: a miss,
                    // counted as one the ray reached itself.
                    mp.capped.fetch_add(1, Ordering::Relaxed);
                    ray.phase = Phase::Done(Outcome::Miss);
                }
            }
            None => ray.phase = Phase::Done(Outcome::Miss),
        }
        ray
    }

    /// The result, once the ray is done.
    pub fn outcome(&self) -> Option<Outcome> {
        match self.phase {
            Phase::Done(o) => Some(o),
            _ => None,
        }
    }

    /// The current front: everything before it along the ray is known empty.
    pub fn point(&self) -> DVec3 {
        self.origin + self.dir * self.t
    }

    /// The unit direction.
    pub fn dir(&self) -> DVec3 {
        self.dir
    }

    /// The pruned tape that holds f at distance `t` along the ray.
    pub fn piece_at(&self, t: f64) -> PieceId {
        if t <= self.near_end {
            self.near
        } else {
            self.piece
        }
    }

    fn finish(&mut self, outcome: Outcome) {
        self.phase = Phase::Done(outcome);
    }

    /// How far beyond `t`, where f is `f`, the ray is surely empty.
    fn free_ahead(&self, t: f64, f: f64, mp: &MarchParams) -> f64 {
        mp.ray_free(mp.clamp(self.origin + self.dir * t), self.dir, f)
    }

    /// How far before `t`, where f is `f`, the ray is surely empty.
    fn free_behind(&self, t: f64, f: f64, mp: &MarchParams) -> f64 {
        mp.ray_free(mp.clamp(self.origin + self.dir * t), -self.dir, f)
    }

    /// Handles `f` evaluated at `t` (the new front), with `d` the empty distance ahead of it.
    fn decide(&mut self, t: f64, f: f64, d: f64, mp: &MarchParams) {
        self.t = t;
        if !f.is_finite() {
            return self.finish(Outcome::Miss);
        }
        if f == 0.0 {
            return self.finish(Outcome::Hit(t));
        }
        if self.last_f.is_finite() && (f > 0.0) != (self.last_f > 0.0) {
            return self.bracket(self.last_t, self.last_f, t, f, 0, mp);
        }
        (self.prev_t, self.prev_f) = (self.last_t, self.last_f);
        (self.last_t, self.last_f) = (t, f);
        if self.probed_t > t && t + d >= self.probed_t - self.probed_back {
            // The empty stretch ahead reaches the one behind the pending probe.
            let (tp, fp) = (self.probed_t, self.probed_f);
            self.probed_t = f64::NEG_INFINITY;
            return self.decide(tp, fp, self.free_ahead(tp, fp, mp), mp);
        }
        let w = self.footprint.at(t);
        if d < GRAZE_FRACTION * w && f.abs() < self.graze_below {
            let (lo, f_lo) = if self.probed_t > t {
                (self.probed_t, self.probed_f)
            } else {
                (t, f)
            };
            return self.graze(lo, f_lo, 1);
        }
        if self.crawls(d, w, mp) {
            let len = if self.seg_len > 0.0 {
                self.seg_len
            } else {
                w.max(f64::from(mp.segment_cost) * d)
            };
            let len = len.min(mp.max_segment).min(self.t_exit - t);
            if len > d {
                self.phase = Phase::Segment { len, d };
                return;
            }
        }
        if d >= w || self.probed_t >= t + w || self.receding(f) {
            // Far from the surface, a probe a footprint ahead or more already
            // holds the sign, or |f| grows (the ray heads away from the
            // zero it neared): step.
            return self.step_by(d);
        }
        // Aim just beyond the crossing the latest values predict when it
        // lies within the footprint, so that a bracket found there is
        // already narrow. When it lies beyond, a probe a footprint ahead
        // would most likely keep the sign (a ray crawling toward a far
        // crossing paid one such probe per step): step, while a probe that
        // kept the sign lies half a footprint ahead or more, so that a
        // wrong prediction (f curving toward 0) costs at most a probe per
        // half footprint. With no prediction (or a wrong one: inside the
        // empty stretch, or short of a probe that kept the sign), probe a
        // footprint ahead.
        let ahead = t + w;
        let aimed = match self.predicted_root(t, f) {
            Some(root) if root > ahead && self.probed_t >= t + 0.5 * w => return self.step_by(d),
            Some(root) if root > t + d && root + PREDICT_BEYOND * w > self.probed_t => {
                ahead.min(root + PREDICT_BEYOND * w)
            }
            _ => ahead,
        };
        let tp = aimed.min(self.t_exit);
        if tp <= t {
            return self.finish(Outcome::Miss);
        }
        self.phase = Phase::Probe { tp, d };
    }

    /// Whether the ray, with the empty distance `d` short of the footprint
    /// `w`, has crawled long enough for a segment test: a jet of f over the
    /// segment ahead, whose slope bound along the ray is tight where the
    /// grid's cells are not (a ray grazing a silhouette creeps by steps far
    /// below a footprint for hundreds of evaluations). Counted like renting
    /// skis: a test once the crawl has cost as many steps as a test does
    /// (half as many after a test that saved less than it cost, which tries
    /// a shorter segment). Only with segment tests on.
    fn crawls(&mut self, d: f64, w: f64, mp: &MarchParams) -> bool {
        if mp.segment_cost == 0 || d >= w {
            self.crawl = 0;
            return false;
        }
        self.crawl += 1;
        self.crawl >= mp.segment_cost
    }

    /// Takes the distance `free` the segment test proved free of zeros (of
    /// `len` tested: all of it where f keeps one sign, else [`segment_free`])
    /// and steps by the better of it and the point bounds' `d`; the
    /// next test is twice as long after a whole segment passed, else between
    /// what this one reached and its length, and follows at once if this one
    /// saved more steps than it cost.
    fn take_segment(&mut self, free: f64, len: f64, d: f64, mp: &MarchParams) {
        let paid = free >= f64::from(mp.segment_cost) * d;
        self.seg_len = if free >= len {
            2.0 * len
        } else {
            (free * len).sqrt().max(d)
        };
        self.crawl = if paid { mp.segment_cost } else { mp.segment_cost / 2 };
        let reach = self.t + free.max(d);
        if self.probed_t > self.t {
            if reach >= self.probed_t - self.probed_back && reach <= self.probed_t {
                // The empty stretches meet: go on from the pending probe.
                let (tp, fp) = (self.probed_t, self.probed_f);
                self.probed_t = f64::NEG_INFINITY;
                return self.decide(tp, fp, self.free_ahead(tp, fp, mp), mp);
            }
            if reach > self.probed_t {
                self.probed_t = f64::NEG_INFINITY;
            }
        }
        self.step_by(free.max(d));
    }

    /// The segment test's box: around `[t, t + len]`, inside the bounds box.
    fn segment_box(&self, len: f64, mp: &MarchParams) -> [DVec3; 2] {
        let (a, b) = (self.origin + self.dir * self.t, self.origin + self.dir * (self.t + len));
        [mp.clamp(a.min(b)), mp.clamp(a.max(b))]
    }

    /// Whether `|f|` at the front grew since the point before it on the same
    /// side (`prev_f`, just recorded as the last value).
    fn receding(&self, f: f64) -> bool {
        let pf = self.prev_f;
        pf.is_finite() && (pf > 0.0) == (f > 0.0) && f.abs() > pf.abs()
    }

    /// Where the line through the latest two values on the front's side
    /// crosses 0 beyond the front `t` (where f is `f`), if it heads toward
    /// 0: through a pending probe ahead that kept the sign, else through the
    /// point behind.
    fn predicted_root(&self, t: f64, f: f64) -> Option<f64> {
        let toward = |far: f64| far.is_finite() && (far > 0.0) == (f > 0.0);
        let (qt, qf) = (self.probed_t, self.probed_f);
        let (pt, pf) = (self.prev_t, self.prev_f);
        let root = if qt > t && toward(qf) && qf.abs() < f.abs() {
            qt + qf * (qt - t) / (f - qf)
        } else if pt < t && toward(pf) && f.abs() < pf.abs() {
            t + f * (t - pt) / (pf - f)
        } else {
            return None;
        };
        (root.is_finite() && root > t).then_some(root)
    }

    /// The `k`th probe after a graze at the front (`k` footprints beyond
    /// `lo`, the last point of the front's sign), or its check once
    /// [`GRAZE_PROBES`] found no sign change.
    fn graze(&mut self, lo: f64, f_lo: f64, k: u32) {
        let tp = (lo + self.footprint.at(lo)).min(self.t_exit);
        if k > GRAZE_PROBES || tp <= lo {
            return self.confirm();
        }
        self.phase = Phase::Graze { tp, k, lo, f_lo };
    }

    /// Starts the check of a graze at the front that found no sign change:
    /// there `|f| / L` is below [`GRAZE_FRACTION`] of a footprint, which
    /// puts the surface that near only where the bound `L` is near |grad f|
    /// (a bound far above it, sound but loose, would make a hit of every
    /// slow step and swell the surface).
    fn confirm(&mut self) {
        self.phase = Phase::Confirm { axis: 0, sum_sq: 0.0 };
    }

    /// The point [`CONFIRM_STEP`] off the front along `axis` (backward
    /// where forward leaves the box).
    fn confirm_point(&self, axis: usize, mp: &MarchParams) -> DVec3 {
        let p = mp.clamp(self.origin + self.dir * self.t);
        let h = CONFIRM_STEP * self.footprint.at(self.t);
        let mut q = p;
        q[axis] += h;
        if mp.clamp(q) != q {
            q[axis] = p[axis] - h;
        }
        q
    }

    /// Takes f at the `axis`th confirm point: once all three are in, the
    /// graze is a hit if the first-order distance `|f| / |grad f|` to the
    /// surface is within [`GRAZE_HIT_FRACTION`] of a footprint, or if f was
    /// not finite there; else the
    /// ray marches on by the bound's steps, and grazes again only once `|f|`
    /// fell to a quarter (where f touches 0 without a sign change, as
    /// `g^2` does, `|f| / |grad f|` halves as `|f|` quarters).
    fn confirm_take(&mut self, axis: usize, sum_sq: f64, f: f64, mp: &MarchParams) {
        let p = mp.clamp(self.origin + self.dir * self.t);
        let h = (self.confirm_point(axis, mp) - p)[axis].abs();
        let slope = (f - self.last_f) / h;
        let sum_sq = sum_sq + slope * slope;
        if !sum_sq.is_finite() {
            return self.finish(Outcome::Hit(self.t));
        }
        if axis < 2 {
            self.phase = Phase::Confirm { axis: axis + 1, sum_sq };
        } else if self.last_f.abs() <= GRAZE_HIT_FRACTION * self.footprint.at(self.t) * sum_sq.sqrt() {
            self.finish(Outcome::Hit(self.t));
        } else {
            self.graze_below = 0.25 * self.last_f.abs();
            self.phase = Phase::Step;
        }
    }

    /// A sound step of the empty radius `d` from the front.
    fn step_by(&mut self, d: f64) {
        let t = self.t + d;
        if t >= self.t_exit {
            return self.finish(Outcome::Miss);
        }
        self.t = t;
        self.phase = Phase::Step;
    }

    /// A sign change between `lo` and `hi`, the `n`th bracket: refine it
    /// unless already narrow (or refined `MAX_REFINE` times).
    ///
    /// The first tries evaluate a quarter of the target width beside the
    /// secant's root, below it and then above it: for a smooth f the root lies
    /// between the two, so two evaluations narrow a bracket of a footprint to
    /// a sixteenth (bisection takes four). Bisection takes over after
    /// [`SECANT_TRIES`], so a bracket always shrinks.
    fn bracket(&mut self, lo: f64, f_lo: f64, hi: f64, f_hi: f64, n: u32, mp: &MarchParams) {
        let width = BRACKET_FRACTION * self.footprint.at(lo);
        if hi - lo <= width || n >= MAX_REFINE {
            return self.finish(Outcome::Hit(secant(lo, f_lo, hi, f_hi)));
        }
        if let Some((a, b)) = self.located_root(lo, f_lo, hi, f_hi, mp) {
            if b - a <= width {
                return self.finish(Outcome::Hit(0.5 * (a + b)));
            }
        }
        let at = if n < SECANT_TRIES {
            let beside = if n.is_multiple_of(2) { -0.25 } else { 0.25 } * width;
            (secant(lo, f_lo, hi, f_hi) + beside).clamp(lo + 0.25 * width, hi - 0.25 * width)
        } else {
            0.5 * (lo + hi)
        };
        self.phase = Phase::Refine {
            lo,
            f_lo,
            hi,
            f_hi,
            n,
            at,
        };
    }

    /// Where in the bracket `[lo, hi]` (f is `f_lo` and `f_hi` at its ends,
    /// of opposite signs) the local bounds place the crossing: where the
    /// slope of f along the ray keeps one sign over the bracket, f is
    /// monotone there with `|slope|` in `[m, M]`, so the root lies within
    /// `|f_lo| / [M, m]` of `lo` and `|f_hi| / [M, m]` of `hi`. `None`
    /// without local bounds, where the slope may vanish, or off the box.
    fn located_root(&self, lo: f64, f_lo: f64, hi: f64, f_hi: f64, mp: &MarchParams) -> Option<(f64, f64)> {
        let (a, b) = (self.origin + self.dir * lo, self.origin + self.dir * hi);
        if mp.clamp(a) != a || mp.clamp(b) != b {
            return None;
        }
        root_within(lo, f_lo, hi, f_hi, mp.slope_along(a, b, self.dir)?)
    }

    fn query_t(&self) -> f64 {
        match self.phase {
            Phase::Probe { tp, .. } => tp,
            Phase::Refine { at, .. } => at,
            Phase::Graze { tp, .. } => tp,
            Phase::Step | Phase::Confirm { .. } | Phase::Segment { .. } | Phase::Done(_) => self.t,
        }
    }
}

/// How far along the unit direction `dir` from a point where f is `f` the
/// jet of f over a box holding the segment `[0, len]` from it proves f free
/// of zeros (at most `len`): all of it where f keeps one sign over the box,
/// else `|f| / s` with `s` the box's steepest slope of f toward 0 along
/// `dir` (mean value theorem, as for the grid's cells), each bound capped by
/// the global bound `lipschitz`.
fn segment_free(jet: &Jet, f: f64, dir: DVec3, len: f64, lipschitz: f64) -> f64 {
    let hood = Hood::of_jet(jet, lipschitz);
    if !hood.may_vanish {
        return len;
    }
    let toward = hood.max_slope(if f > 0.0 { -dir } else { dir }, lipschitz);
    if toward > 0.0 {
        (f.abs() / toward).min(len)
    } else {
        len
    }
}

/// Where the root of f lies in `[lo, hi]`, given f's values `f_lo`, `f_hi`
/// of opposite signs at the ends and bounds `[s_lo, s_hi]` of its slope
/// over it: if the slope keeps f's direction from `f_lo` toward 0 with
/// `|slope|` in `[m, M]`, `m > 0`, the root is unique and lies within
/// `|f_lo| / [M, m]` of `lo` and within `|f_hi| / [M, m]` of `hi`.
fn root_within(lo: f64, f_lo: f64, hi: f64, f_hi: f64, (s_lo, s_hi): (f64, f64)) -> Option<(f64, f64)> {
    let (m, big_m) = if f_lo > 0.0 { (-s_hi, -s_lo) } else { (s_lo, s_hi) };
    if !(m > 0.0 && big_m.is_finite()) {
        return None;
    }
    let (from_lo, from_hi) = (f_lo.abs(), f_hi.abs());
    let start = (lo + from_lo / big_m).max(hi - from_hi / m);
    let end = (lo + from_lo / m).min(hi - from_hi / big_m);
    // Exact slope bounds (a linear f) meet at the root up to rounding.
    (start <= end + 1e-9 * (hi - lo)).then_some((start.min(end), end.max(start)))
}

/// The root of the line through `(lo, f_lo)` and `(hi, f_hi)`, kept inside `[lo, hi]`.
fn secant(lo: f64, f_lo: f64, hi: f64, f_hi: f64) -> f64 {
    let t = lo + (hi - lo) * (f_lo / (f_lo - f_hi));
    if t.is_finite() {
        t.clamp(lo, hi)
    } else {
        0.5 * (lo + hi)
    }
}

impl Probe for RayMarch {
    type Shared = MarchParams;

    fn piece(&self) -> PieceId {
        self.piece_at(self.query_t())
    }

    fn query(&self, mp: &MarchParams) -> DVec3 {
        match self.phase {
            Phase::Confirm { axis, .. } => self.confirm_point(axis, mp),
            _ => mp.clamp(self.origin + self.dir * self.query_t()),
        }
    }

    fn advance(&mut self, f: f64, mp: &MarchParams) {
        self.steps = self.steps.saturating_add(1);
        self.consume(f, mp);
        self.cap(mp);
    }

    fn segment(&self, mp: &MarchParams) -> Option<[DVec3; 2]> {
        match self.phase {
            Phase::Segment { len, .. } => Some(self.segment_box(len, mp)),
            _ => None,
        }
    }

    fn advance_segment(&mut self, fact: &SegmentFact, mp: &MarchParams) {
        let Phase::Segment { len, d } = self.phase else {
            unreachable!("a segment test is only asked for in the segment phase");
        };
        // It counts what it costs toward the cap: a crawl where each test
        // frees a little (a bound far above |grad f|) is capped by its work.
        self.steps = self.steps.saturating_add(mp.segment_cost);
        let free = match fact {
            SegmentFact::OneSigned => len,
            SegmentFact::Jet(jet) => segment_free(jet, self.last_f, self.dir, len, mp.lipschitz()),
        };
        self.take_segment(free, len, d, mp);
        self.cap(mp);
    }
}

impl RayMarch {
    /// The cap counts every evaluation but lets a found bracket be refined.
    fn cap(&mut self, mp: &MarchParams) {
        if matches!(self.phase, Phase::Step | Phase::Probe { .. } | Phase::Segment { .. }) && self.steps >= mp.max_steps
        {
            mp.capped.fetch_add(1, Ordering::Relaxed);
            self.finish(Outcome::Miss);
        }
    }

    /// Handles f at the point [`Probe::query`] gave.
    fn consume(&mut self, f: f64, mp: &MarchParams) {
        match self.phase {
            Phase::Step => self.decide(self.t, f, self.free_ahead(self.t, f, mp), mp),
            Phase::Probe { tp, d } => {
                if !f.is_finite() {
                    return self.step_by(d);
                }
                if f == 0.0 {
                    return self.finish(Outcome::Hit(tp));
                }
                if (f > 0.0) != (self.last_f > 0.0) {
                    return self.bracket(self.t, self.last_f, tp, f, 0, mp);
                }
                // The empty stretches ahead of t and behind tp cover [t, tp]: jump to the probe.
                let back = self.free_behind(tp, f, mp);
                if tp - back <= self.t + d {
                    self.decide(tp, f, self.free_ahead(tp, f, mp), mp);
                } else {
                    (self.probed_t, self.probed_f, self.probed_back) = (tp, f, back);
                    self.step_by(d);
                }
            }
            Phase::Refine {
                lo,
                f_lo,
                hi,
                f_hi,
                n,
                at,
            } => {
                if !f.is_finite() {
                    return self.finish(Outcome::Hit(secant(lo, f_lo, hi, f_hi)));
                }
                if f == 0.0 {
                    return self.finish(Outcome::Hit(at));
                }
                if (f > 0.0) == (f_lo > 0.0) {
                    self.bracket(at, f, hi, f_hi, n + 1, mp);
                } else {
                    self.bracket(lo, f_lo, at, f, n + 1, mp);
                }
            }
            Phase::Graze { tp, k, lo, f_lo } => {
                if !f.is_finite() {
                    return self.confirm();
                }
                if f == 0.0 {
                    return self.finish(Outcome::Hit(tp));
                }
                if (f > 0.0) != (f_lo > 0.0) {
                    return self.bracket(lo, f_lo, tp, f, 0, mp);
                }
                self.graze(tp, f, k + 1);
            }
            Phase::Confirm { axis, sum_sq } => self.confirm_take(axis, sum_sq, f, mp),
            Phase::Segment { .. } | Phase::Done(_) => {}
        }
    }
}

/// Marches `rays` as a wavefront (one batched round per step of all live rays)
/// until all are done or `stop` says so. Reports each finished ray through
/// `on_done(id, outcome)`; returns the rounds run and whether all finished.
pub(crate) fn run_rays(
    field: &dyn Field,
    mut rays: Vec<RayMarch>,
    mp: &MarchParams,
    stop: &Stop,
    mut on_done: impl FnMut(usize, Outcome),
) -> (u64, bool) {
    let mut rounds = 0;
    loop {
        rays.retain(|r| match r.outcome() {
            Some(o) => {
                on_done(r.id, o);
                false
            }
            None => true,
        });
        if rays.is_empty() {
            return (rounds, true);
        }
        if stop.should_stop() {
            return (rounds, false);
        }
        eval_round(field, &mut rays, mp);
        rounds += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::testutil::{sdf_sphere, FnField};

    fn params(l: f64, max_steps: u32) -> MarchParams {
        let b = (DVec3::splat(-2.0), DVec3::splat(2.0));
        MarchParams::new(l, b, DVec3::new(0.0, 0.0, 5.0), max_steps)
    }

    fn march(field: &FnField, l: f64, origin: DVec3, dir: DVec3) -> (Outcome, u64) {
        let (out, rounds, _) = march_capped(field, l, origin, dir, 10_000);
        (out, rounds)
    }

    /// A ray from `origin` along `dir` (normalized), a footprint of 0.01
    /// per unit of distance, born with `steps` spent.
    fn ray_spec(origin: DVec3, dir: DVec3, steps: u32) -> RaySpec {
        RaySpec {
            origin,
            dir: dir.normalize(),
            t_start: 0.0,
            t_end: f64::INFINITY,
            footprint: Footprint {
                per_unit: 0.01,
                min: 1e-6,
            },
            steps,
        }
    }

    /// The outcome, the rounds run and the rays counted as capped.
    fn march_capped(field: &FnField, l: f64, origin: DVec3, dir: DVec3, cap: u32) -> (Outcome, u64, u64) {
        let mp = params(l, cap);
        let spec = ray_spec(origin, dir, 0);
        let mut out = Outcome::Miss;
        let (rounds, done) = run_rays(
            field,
            vec![RayMarch::new(0, spec, &mp)],
            &mp,
            &Stop::new(None, None),
            |_, o| out = o,
        );
        assert!(done);
        (out, rounds, mp.capped_rays())
    }

    #[test]
    fn box_span_handles_axis_parallel_rays() {
        let mp = params(1.0, 100);
        let o = DVec3::new(0.0, 0.0, 5.0);
        assert_eq!(mp.box_span(o, DVec3::NEG_Z), Some((3.0, 7.0)));
        assert_eq!(mp.box_span(DVec3::new(3.0, 0.0, 5.0), DVec3::NEG_Z), None);
        assert_eq!(mp.box_span(DVec3::new(2.0, 0.0, 5.0), DVec3::NEG_Z), Some((3.0, 7.0)));
        assert_eq!(mp.box_span(o, DVec3::Z), Some((-7.0, -3.0)));
        assert!((mp.r_far - 57f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn hits_are_exact_crossings_even_with_a_loose_bound() {
        let sphere = sdf_sphere(DVec3::ZERO, 1.0);
        for l in [1.0, 3.0, 30.0] {
            let (o, _) = march(&sphere, l, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z);
            let Outcome::Hit(t) = o else { panic!("miss with L={l}") };
            assert!((t - 4.0).abs() < 1e-6, "t={t} L={l}");
            // Passing 0.01 beside the sphere (a footprint there is ~0.04) is a miss.
            let (o, _) = march(&sphere, l, DVec3::new(1.01, 0.0, 5.0), DVec3::NEG_Z);
            assert_eq!(o, Outcome::Miss, "L={l}");
        }
    }

    #[test]
    fn a_ray_crawling_toward_a_far_crossing_does_not_probe_every_step() {
        // f falls by 0.02 per unit toward its zero at t = 4, L = 1: each step
        // is 2 % of the way, below a footprint (0.03 to 0.04) from the box
        // face on, about 160 steps. A probe a footprint ahead at each of
        // them would double that.
        let plane = FnField::new(|p| 0.02 * (p.z - 1.0), DVec3::splat(-2.0), DVec3::splat(2.0));
        let (o, rounds) = march(&plane, 1.0, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z);
        let Outcome::Hit(t) = o else { panic!("miss") };
        assert!((t - 4.0).abs() < 1e-9, "t={t}");
        assert!((150..200).contains(&rounds), "{rounds} evaluations");
    }

    #[test]
    fn a_loose_bound_makes_no_hit_where_f_keeps_its_sign() {
        // 0.5 beside the sphere f >= 0.5; with L = 1e5 every step is below
        // the graze fraction of a footprint, yet no probe changes sign.
        let sphere = sdf_sphere(DVec3::ZERO, 1.0);
        for l in [1e4, 1e5] {
            let (o, _, _) = march_capped(&sphere, l, DVec3::new(1.5, 0.0, 5.0), DVec3::NEG_Z, 2_000);
            assert_eq!(o, Outcome::Miss, "L={l}");
        }
    }

    #[test]
    fn a_surface_touched_without_a_sign_change_is_a_graze_hit() {
        // f = (|p| - 1)^2 >= 0 touches 0 on the unit sphere; |grad f| <= 6
        // over the box, and L = 60 is ten times that. Head on, the ray nears
        // it by ever smaller steps and no probe changes sign. The first graze
        // (|f| / L below a thousandth of a footprint, about 0.04 there) is
        // 0.049 away, where |f| / |grad f| = 0.0245 is more than half a
        // footprint: marching on, it grazes again once |f| quartered, at
        // about 0.0245, which is a hit.
        let touching = FnField::new(|p| (p.length() - 1.0).powi(2), DVec3::splat(-2.0), DVec3::splat(2.0));
        let (o, _) = march(&touching, 60.0, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z);
        let Outcome::Hit(t) = o else { panic!("miss") };
        assert!(t < 4.0 && t > 4.0 - 0.04, "t={t}");
    }

    #[test]
    fn a_segment_test_counts_its_cost_toward_the_cap() {
        let (s, l) = &segment_surfaces()[0];
        let field = crate::render::TapeField::new(s);
        let local = LocalBounds::build(&field, *l, 8, &|_| 1, &|| false).expect("local bounds");
        let eye = DVec3::new(0.0, 0.0, 5.0);
        let mp = MarchParams::new(*l, field.bounds(), eye, 10_000)
            .with_local(local)
            .with_segments(50.0);
        assert!(mp.segment_cost > 1);
        let mut ray = RayMarch::new(0, ray_spec(eye, DVec3::NEG_Z, 0), &mp);
        ray.last_f = 1.0;
        ray.phase = Phase::Segment { len: 0.01, d: 0.001 };
        ray.advance_segment(&SegmentFact::OneSigned, &mp);
        assert_eq!(ray.steps, mp.segment_cost);
    }

    #[test]
    fn too_small_bound_still_finds_the_crossing() {
        let sphere = sdf_sphere(DVec3::ZERO, 1.0);
        // The first step (2.5) jumps into the sphere: the sign change is still a hit.
        let (o, _) = march(&sphere, 0.8, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z);
        let Outcome::Hit(t) = o else { panic!("miss") };
        assert!((t - 4.0).abs() < 1e-6, "t={t}");
    }

    #[test]
    fn non_finite_values_and_caps_end_rays() {
        let nan = FnField::new(|_| f64::NAN, DVec3::splat(-2.0), DVec3::splat(2.0));
        let (o, rounds) = march(&nan, 1.0, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z);
        assert_eq!((o, rounds), (Outcome::Miss, 1));
        // L 1000x too large: the ray crawls (no graze: d stays above 1e-3 footprints)
        // until the cap makes it a miss.
        let sphere = sdf_sphere(DVec3::ZERO, 1.0);
        let (o, rounds, capped) = march_capped(&sphere, 1e3, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z, 50);
        assert_eq!((o, rounds), (Outcome::Miss, 50));
        assert_eq!(capped, 1, "the capped ray is counted");
        // A ray born with its cap spent (its cone's steps) is a counted miss too.
        let mp = params(1.0, 50);
        let spec = |steps| ray_spec(DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z, steps);
        assert_eq!(RayMarch::new(0, spec(50), &mp).outcome(), Some(Outcome::Miss));
        assert_eq!(mp.capped_rays(), 1);
        assert_eq!(RayMarch::new(0, spec(49), &mp).outcome(), None);
        assert_eq!(mp.capped_rays(), 1);
        // L so large that the empty radius is below 1e-3 footprints at once:
        // the probes of the next footprints (0.03 each) find no sign change,
        // and the graze is no hit either, since |f| = 2 is far from within a
        // sixteenth of a footprint times |grad f| = 1 (the sphere is 1 away):
        // the ray crawls on to the cap.
        let (o, rounds, capped) = march_capped(&sphere, 1e12, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z, 50);
        assert_eq!((o, rounds, capped), (Outcome::Miss, 50, 1));
    }

    #[test]
    fn a_graze_short_of_a_crossing_ends_at_the_crossing() {
        // The box is entered at t = 3, the sphere 0.05 (under two footprints) later.
        let sphere = sdf_sphere(DVec3::ZERO, 1.95);
        let (o, _) = march(&sphere, 1e12, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z);
        let Outcome::Hit(t) = o else { panic!("miss") };
        assert!((t - 3.05).abs() < 0.03 / 16.0, "t={t}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]
        /// Any ray against any sphere, with any L at or above the true one: a hit
        /// exactly when the analytic ray hits (away from tangency), at the right depth.
        #[test]
        fn rays_match_the_analytic_sphere(
            cx in -0.5f64..0.5, cy in -0.5f64..0.5, r in 0.2f64..1.2,
            ox in -4.0f64..4.0, oy in -4.0f64..4.0, oz in 2.5f64..6.0,
            tx in -1.5f64..1.5, ty in -1.5f64..1.5, l in 1.0f64..6.0,
        ) {
            let c = DVec3::new(cx, cy, 0.0);
            let origin = DVec3::new(ox, oy, oz);
            let dir = (DVec3::new(tx, ty, 0.0) - origin).normalize();
            let (hit, margin) = crate::render::testutil::sphere_reference(origin, dir, c, r);
            let (o, _) = march(&sdf_sphere(c, r), l, origin, dir);
            let footprint = 0.01 * origin.distance(c);
            if margin > 0.01 * footprint {
                match o {
                    Outcome::Hit(t) => {
                        proptest::prop_assert!(hit, "false hit, margin {margin}");
                        let along = (c - origin).dot(dir);
                        let exact = along - (r * r - (margin - r).powi(2)).max(0.0).sqrt();
                        proptest::prop_assert!((t - exact).abs() < 0.1 * footprint, "t {t} exact {exact}");
                    }
                    Outcome::Miss => proptest::prop_assert!(!hit, "missed, margin {margin}"),
                }
            }
        }
    }

    #[test]
    fn refined_hits_are_within_a_sixteenth_of_the_footprint() {
        // Crossings at z = 0.3 (t = 4.7 down from z = 5) of differing shapes:
        // smooth, steep inside a plateau (the secant lands far off), and with
        // an infinite slope at the root (bisection must take over).
        type Case = (&'static str, fn(DVec3) -> f64, f64);
        let cases: [Case; 3] = [
            ("smooth", |p| (p.z - 0.3) * (1.0 + (p.z - 0.3).powi(2)), 40.0),
            ("steep", |p| 0.01 * (p.z - 0.3) + (400.0 * (p.z - 0.3)).tanh(), 401.0),
            ("cube root", |p| (p.z - 0.3).cbrt(), 1e3),
        ];
        for (name, f, l) in cases {
            let field = FnField::new(f, DVec3::splat(-2.0), DVec3::splat(2.0));
            let (o, _) = march(&field, l, DVec3::new(0.0, 0.0, 5.0), DVec3::NEG_Z);
            let Outcome::Hit(t) = o else { panic!("{name}: miss") };
            let footprint = 0.01 * 4.7;
            assert!((t - 4.7).abs() <= footprint / 16.0, "{name}: t = {t}");
        }
    }

    proptest::proptest! {
        /// The root of a monotone f whose slope lies in the given bounds is
        /// inside the interval `root_within` gives, and the interval is a
        /// point for a linear f.
        #[test]
        fn roots_lie_where_the_slope_bounds_place_them(
            root in -1.0f64..1.0, s0 in 0.1f64..10.0, wiggle in 0.0f64..0.9, freq in 0.5f64..20.0,
            down in proptest::bool::ANY, a in 0.01f64..1.0, b in 0.01f64..1.0,
        ) {
            // f(t) = sign * (s0 (t - root) + (wiggle s0 / freq) sin(freq (t - root))):
            // slope sign * s0 (1 + wiggle cos(...)), within s0 [1 - wiggle, 1 + wiggle].
            let sign = if down { -1.0 } else { 1.0 };
            let f = |t: f64| sign * (s0 * (t - root) + wiggle * s0 / freq * (freq * (t - root)).sin());
            let (lo, hi) = (root - a, root + b);
            let slopes = (s0 * (1.0 - wiggle), s0 * (1.0 + wiggle));
            let slopes = if down { (-slopes.1, -slopes.0) } else { slopes };
            let (start, end) = root_within(lo, f(lo), hi, f(hi), slopes).expect("monotone");
            let slack = 1e-12 * (1.0 + root.abs());
            proptest::prop_assert!(start - slack <= root && root <= end + slack, "{root} not in [{start}, {end}]");
            // A linear f is placed exactly.
            let g = |t: f64| sign * s0 * (t - root);
            let (ls, le) = root_within(lo, g(lo), hi, g(hi), (s0 * sign, s0 * sign)).expect("linear");
            proptest::prop_assert!((le - ls).abs() <= 1e-9 && (ls - root).abs() <= 1e-9, "[{ls}, {le}] for {root}");
            // A slope bound that allows 0 places nothing.
            proptest::prop_assert_eq!(root_within(lo, f(lo), hi, f(hi), (-1.0, 1.0)), None);
        }
    }

    /// Surfaces for the segment tests' property test, with their compiled
    /// tapes' global bounds (sound whatever the search's budget).
    fn segment_surfaces() -> &'static [(crate::compile::Surface, f64)] {
        static SURFACES: std::sync::OnceLock<Vec<(crate::compile::Surface, f64)>> = std::sync::OnceLock::new();
        SURFACES.get_or_init(|| {
            [
                "surface (x^2 + y^2 + z^2 + 1 - 0.16)^2 - 4 * (x^2 + z^2);",
                "surface abs((x^3 + y^3 + z^3 - 3*x*y*z + x*y - 0.2) / (1 + x^2 + y^2 + z^2)) - 0.3;",
                "blobs b { kernel wyvill; blob [-0.6, 0, 0] radius 1; blob [0.5, 0.2, 0.1] radius 0.8;
                    blob [0, -0.5, 0.4] radius 0.7; } surface 0.3 - b(p);",
                "surface length(p) - 1 + 0.2 * fbm(p * 2, 2, 2, 0.5);",
            ]
            .iter()
            .map(|src| {
                let s = crate::compile::compile_source(&format!("bounds [-2.5, -2.5, -2.5] .. [2.5, 2.5, 2.5]; {src}"))
                    .expect("compiles");
                let opts = crate::lipschitz::SearchOptions {
                    max_cells: 4000,
                    ..crate::lipschitz::SearchOptions::default()
                };
                let l = crate::lipschitz::global_bound(&s.tape, s.bounds.lo, s.bounds.hi, opts)
                    .value
                    .expect("bounded");
                (s, l)
            })
            .collect()
        })
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(400))]
        /// A segment test's distance never passes a zero of f: f keeps the
        /// sign it has at the start all along it (sampled densely).
        #[test]
        fn segment_tests_never_pass_a_zero(
            which in 0usize..4,
            ox in -1.0f64..1.0, oy in -1.0f64..1.0, oz in -1.0f64..1.0,
            dx in -1.0f64..1.0, dy in -1.0f64..1.0, dz in -1.0f64..1.0,
            len in 0.001f64..1.2,
        ) {
            use crate::render::Field;
            let (s, l) = &segment_surfaces()[which];
            let dir = DVec3::new(dx, dy, dz);
            proptest::prop_assume!(dir.length() > 0.1);
            let dir = dir.normalize();
            let o = DVec3::new(ox, oy, oz);
            let end = o + dir * len;
            let field = crate::render::TapeField::new(s);
            let mut jet = [Jet::default()];
            proptest::prop_assert!(field.local_jets(&[[o.min(end), o.max(end)]], &mut jet));
            let mut eval = crate::eval::PointEval::new(&s.tape);
            let f = eval.eval(o.to_array());
            proptest::prop_assume!(f.is_finite() && f != 0.0);
            let free = segment_free(&jet[0], f, dir, len, *l);
            proptest::prop_assert!((0.0..=len).contains(&free));
            for k in 1..=256 {
                let v = eval.eval((o + dir * (free * f64::from(k) / 256.0)).to_array());
                proptest::prop_assert!(v == 0.0 || (v > 0.0) == (f > 0.0), "sign change before {free} (len {len}): f {f} -> {v}");
            }
            // Knowing nothing, the distance is the global bound's.
            let blind = segment_free(&Jet::unknown(), f, dir, len, *l);
            proptest::prop_assert!((blind - (f.abs() / l).min(len)).abs() <= 1e-9 * blind.max(1e-300));
        }
    }

    #[test]
    fn rays_missing_the_box_cost_nothing() {
        let sphere = sdf_sphere(DVec3::ZERO, 1.0);
        let (o, rounds) = march(&sphere, 1.0, DVec3::new(0.0, 0.0, 5.0), DVec3::Z);
        assert_eq!((o, rounds), (Outcome::Miss, 0));
        assert_eq!(sphere.calls(), 0);
    }
}
