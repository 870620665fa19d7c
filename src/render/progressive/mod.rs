//! The progressive refinement tracer (Gamito & Maddock 2007), driven pass by pass.

pub(crate) mod cone;
mod queues;
use queues::Queues;
mod specialise;
#[cfg(test)]
mod tests;

use crate::render::error::RenderError;
use crate::render::field::Field;
use crate::render::frame::{Frame, RenderOutput};
use crate::render::march::{Outcome, RayMarch};
use crate::render::progressive::cone::{Cone, ConeState};
use crate::render::rounds::{eval_round_by_tape, CHUNK};
use crate::render::setup::context::{Ctx, Grids};
use crate::render::setup::options::{Method, Rect, RenderOptions};
use crate::render::setup::scene::Scene;
use crate::render::shading::image::shade_final;
use crate::render::shading::pixels::Pixels;
use crate::render::shading::preview::{preview, LiveSample};
use crate::render::stats::Stats;
use crate::render::tapes::TapeStore;
use image::RgbImage;
use specialise::MIN_PRUNE_OPS;

/// A new cone is skipped (its children spawned instead) when its parent's empty
/// radius is below this fraction of the cone's split radius.
const SKIP_LEVEL: f64 = 0.5;

/// Steps after which a first (coarsest) sample counts as settled for the preview.
pub const SETTLE_STEPS: u32 = 8;

/// The finished image, once the shading pass ran.
struct Finished {
    image: RgbImage,
    complete: bool,
    total_s: f64,
}

/// A progressive render that a caller (e.g. a viewer's worker thread) drives:
/// [`step`](Self::step) runs one pass, [`frame`](Self::frame) shades the current
/// preview, [`set_regions`](Self::set_regions) steers refinement between passes.
///
/// The image starts as a grid of square samples (`initial_size` pixels). Each
/// sample marches its cone from the eye; where the surface may touch the cone it
/// splits into 4 children that carry on from the same distance. A one-pixel
/// sample hands over to the pixel's own ray, which finishes with the shared hit
/// rule. Each pass runs `steps_per_pass` rounds; in a round every active sample
/// and ray takes one step, all points evaluated in parallel batches. After the
/// last pixel, one more pass shades (normals, shadows, anti-aliasing).
pub struct ProgressiveRender<'f> {
    ctx: Ctx<'f>,
    /// The live samples and rays, active or held.
    queues: Queues,
    /// Buffers each round reuses.
    scratch: RoundScratch,
    /// The pruned tapes of live samples.
    tapes: TapeStore,
    /// Whether new samples prune their tapes (the field can, and it was asked).
    pruning: bool,
    /// Whether pruned tapes are kept (long tapes that pruning shortens).
    keep_tapes: bool,
    px: Pixels,
    passes: u64,
    first_frame_s: Option<f64>,
    stopped: bool,
    finished: Option<Finished>,
}

/// Buffers of a round, kept from round to round.
#[derive(Default)]
struct RoundScratch {
    /// Cones spawned this round, not yet pruned.
    newborn: Vec<Cone>,
    /// The cones that stopped marching.
    moved: Vec<Cone>,
    /// The rays that finished.
    done: Vec<RayMarch>,
}

impl<'f> ProgressiveRender<'f> {
    /// Validates the setting and lays out the first grid of samples (no evaluation yet).
    pub fn new(field: &'f dyn Field, scene: &Scene, opts: &RenderOptions) -> Result<Self, RenderError> {
        let ctx = Ctx::new(field, scene, opts, Grids::CoarseFirst)?;
        let px = Pixels::new(&ctx)?;
        let (w, h, s) = (opts.width, opts.height, opts.initial_size);
        let count = w.div_ceil(s) as usize * h.div_ceil(s) as usize;
        let mut cones = Vec::new();
        cones.try_reserve_exact(count).map_err(|e| RenderError::TooLarge {
            width: w,
            height: h,
            reason: format!("cannot allocate samples: {e}"),
        })?;
        let mut render = Self {
            queues: Queues::new(cones, opts.regions.clone()),
            scratch: RoundScratch::default(),
            tapes: TapeStore::default(),
            pruning: opts.prune,
            keep_tapes: field.tape_len().is_some_and(|n| n >= MIN_PRUNE_OPS),
            px,
            passes: 0,
            first_frame_s: None,
            stopped: false,
            finished: None,
            ctx,
        };
        for y in (0..h).step_by(s as usize) {
            for x in (0..w).step_by(s as usize) {
                let rect = Rect::new(x, y, s.min(w - x), s.min(h - y));
                render.spawn(rect, None, f64::INFINITY);
            }
        }
        render.settle();
        // Coarse pruning shortened no tape: neither will near pruning.
        render.keep_tapes &= !render.tapes.is_empty();
        Ok(render)
    }

    /// Runs one pass. Returns true while work remains (false once finished or stopped).
    pub fn step(&mut self) -> bool {
        rayon::scope(|_| self.pass())
    }

    fn pass(&mut self) -> bool {
        if self.finished.is_some() || self.stopped {
            return false;
        }
        if self.ctx.stop.should_stop() {
            self.stopped = true;
            return false;
        }
        if self.ctx.grid_pending() && self.preview_ready() {
            // The preview is out: now the planned grid of local bounds, for
            // the rest of the render. The moment depends on the samples'
            // states only, so every machine switches at the same pass.
            self.ctx.finish_grid();
            self.release_before_grid();
        }
        self.passes += 1;
        if self.live() == 0 {
            self.shading_pass();
            return false;
        }
        self.activate();
        for _ in 0..self.ctx.opts.steps_per_pass {
            if self.queues.cones.is_empty() && self.queues.rays.is_empty() {
                if !self.queues.waiting.is_empty() {
                    self.release_waiting();
                } else if self.queues.held_cones.is_empty() && self.queues.held_rays.is_empty() {
                    // Nothing marches (cones may wait for the planned grid).
                    break;
                } else {
                    self.release_held();
                }
            }
            if self.ctx.stop.should_stop() {
                self.stopped = true;
                return false;
            }
            self.round();
        }
        if !self.tapes.is_empty() {
            let cones = self
                .queues
                .cones
                .iter()
                .chain(&self.queues.held_cones)
                .chain(&self.queues.waiting)
                .chain(&self.queues.before_grid)
                .flat_map(|c| [c.tapes.far, c.tapes.near]);
            let rays = self
                .queues
                .rays
                .iter()
                .chain(&self.queues.held_rays)
                .flat_map(|r| [r.tapes.far, r.tapes.near]);
            self.tapes.retain(cones.chain(rays));
        }
        if self.first_frame_s.is_none() && self.preview_ready() {
            self.first_frame_s = Some(self.ctx.stop.elapsed_s());
        }
        true
    }

    /// Sets the active regions (takes effect at the next pass); empty: the whole image.
    pub fn set_regions(&mut self, regions: Vec<Rect>) {
        self.queues.regions = regions;
    }

    /// True once every pixel is finished and shaded (with shadows and AA as asked).
    pub fn is_complete(&self) -> bool {
        self.finished.as_ref().is_some_and(|f| f.complete)
    }

    /// True once a time limit or cancel stopped the render.
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// True once a pass has run and every first (coarsest) sample has split,
    /// finished, or taken [`SETTLE_STEPS`] steps: from then on a preview frame
    /// shows the whole surface (inflated, at sample resolution).
    pub fn preview_ready(&self) -> bool {
        self.finished.is_some()
            || self.passes > 0
                && !self
                    .queues
                    .cones
                    .iter()
                    .chain(&self.queues.held_cones)
                    .any(|c| c.coarse && c.steps < SETTLE_STEPS)
    }

    /// Pixels finished so far.
    pub fn pixels_done(&self) -> usize {
        self.px.done.iter().filter(|&&d| d).count()
    }

    /// The current image: finished pixels shaded at their hits (shadows only in the
    /// final image), each live sample shaded at the front point of its march.
    pub fn frame(&mut self) -> Frame {
        let image = match &self.finished {
            Some(f) => f.image.clone(),
            None => self.preview(),
        };
        Frame {
            image,
            pass: self.passes,
            complete: self.is_complete(),
            elapsed_s: self.ctx.stop.elapsed_s(),
        }
    }

    /// Stats so far. `first_frame_s` is the end of the first pass after which
    /// [`preview_ready`](Self::preview_ready) held (the total time if none did);
    /// shading a frame at that moment costs extra.
    pub fn stats(&self) -> Stats {
        let mut stats = self
            .ctx
            .stats(Method::Progressive, self.passes, self.first_frame_s, self.is_complete());
        if let Some(f) = &self.finished {
            stats.total_s = f.total_s;
            stats.first_frame_s = self.first_frame_s.unwrap_or(f.total_s);
        }
        stats
    }

    /// The final image if finished, else the best so far (`complete: false`).
    pub fn into_output(mut self) -> RenderOutput {
        let image = match self.finished.as_mut() {
            Some(f) => std::mem::replace(&mut f.image, RgbImage::new(0, 0)),
            None => self.preview(),
        };
        let stats = self.stats();
        RenderOutput::new(image, std::mem::take(&mut self.px.hit_t), stats)
    }

    fn live(&self) -> usize {
        self.queues.cones.len()
            + self.queues.held_cones.len()
            + self.queues.waiting.len()
            + self.queues.before_grid.len()
            + self.queues.rays.len()
            + self.queues.held_rays.len()
    }

    /// One step of every active sample and ray.
    fn round(&mut self) {
        let (field, mp, tapes) = (&self.ctx.field, &self.ctx.mp, &self.tapes);
        match (self.queues.cones.is_empty(), self.queues.rays.is_empty()) {
            // A small round (the tail of the last rays) is one batch each:
            // not worth a trip through the thread pool.
            (false, false) if self.queues.cones.len() + self.queues.rays.len() <= CHUNK => {
                eval_round_by_tape(field, tapes, &mut self.queues.cones, mp);
                eval_round_by_tape(field, tapes, &mut self.queues.rays, mp);
            }
            (false, false) => {
                let (cones, rays) = (&mut self.queues.cones, &mut self.queues.rays);
                rayon::join(
                    || eval_round_by_tape(field, tapes, cones, mp),
                    || eval_round_by_tape(field, tapes, rays, mp),
                );
            }
            (false, true) => eval_round_by_tape(field, tapes, &mut self.queues.cones, mp),
            (true, false) => eval_round_by_tape(field, tapes, &mut self.queues.rays, mp),
            (true, true) => {}
        }
        let mut moved = std::mem::take(&mut self.scratch.moved);
        take_where(&mut self.queues.cones, |c| c.state != ConeState::March, &mut moved);
        if self.ctx.grid_pending() {
            // A first sample marches on the coarse grid for SETTLE_STEPS
            // steps at most, then waits for the planned grid beside those
            // that would split: what each does on the coarse grid depends
            // on itself only, not on when the slowest sample settles, so a
            // tile of the image marches as the whole render does.
            let settled = |c: &Cone| c.state == ConeState::March && c.steps >= SETTLE_STEPS;
            take_where(&mut self.queues.cones, settled, &mut self.queues.before_grid);
        }
        for cone in moved.drain(..) {
            match cone.state {
                ConeState::Background => self.background(&cone),
                _ if self.ctx.grid_pending() => self.queues.before_grid.push(cone),
                _ if cone.rect.w <= 2 && cone.rect.h <= 2 && self.marching_rays() >= self.queues.ray_cap => {
                    self.queues.waiting.push(cone)
                }
                _ => self.split(cone),
            }
        }
        self.scratch.moved = moved;
        self.settle();
        let mut done = std::mem::take(&mut self.scratch.done);
        take_where(&mut self.queues.rays, |r| r.outcome().is_some(), &mut done);
        for r in done.drain(..) {
            if let Some(o) = r.outcome() {
                self.px.finish(r.id, o);
            }
        }
        self.scratch.done = done;
        self.release_waiting();
    }

    /// Takes a new cone: background at birth, or live (active or held).
    fn add_cone(&mut self, cone: Cone) {
        if cone.state == ConeState::Background {
            self.background(&cone);
        } else {
            self.push_cone(cone);
        }
    }

    fn split(&mut self, cone: Cone) {
        for rect in cone.children() {
            self.spawn(rect, Some(&cone), cone.d);
        }
    }

    /// A new sample of `rect` carrying on from `parent` (none: a first, coarse
    /// sample): at pixel size the pixel's own ray, else a cone (which waits
    /// in `newborn` for [`settle`](Self::settle)). A cone whose split radius
    /// is far above `d_hint` (the empty radius its parent just found) would
    /// most likely split at once: its children are spawned instead, saving
    /// that evaluation.
    fn spawn(&mut self, rect: Rect, parent: Option<&Cone>, d_hint: f64) {
        let (r, steps) = parent.map_or((0.0, 0), |p| (p.r, p.steps));
        if !self.ctx.needs(&rect) {
            // Unwanted: left as misses, unmarched (every other sample and
            // ray marches as it would anyway).
            return self.leave(rect, r);
        }
        if rect.w == 1 && rect.h == 1 {
            let i = self.index(rect.x, rect.y);
            self.px.ray_start[i] = r;
            let mut ray = RayMarch::new(i, self.ctx.camera_ray(i, r, steps), &self.ctx.mp);
            if let Some(p) = parent {
                ray.tapes = p.tapes;
            }
            match ray.outcome() {
                Some(o) => self.px.finish(i, o),
                None => self.push_ray(ray),
            }
            return;
        }
        let mut cone = Cone::new(rect, r, steps, parent.is_none(), &self.ctx.view, &self.ctx.mp);
        if let Some(p) = parent {
            cone = cone.within(p.far());
            cone.tapes = p.tapes;
        }
        if cone.state == ConeState::March && d_hint < SKIP_LEVEL * cone.split_radius() {
            for child in cone.children() {
                self.spawn(child, Some(&cone), d_hint);
            }
        } else {
            self.scratch.newborn.push(cone);
        }
    }

    fn background(&mut self, cone: &Cone) {
        self.leave(cone.rect, cone.r);
    }

    /// Finishes the pixels of `rect` as misses, empty up to `r`.
    fn leave(&mut self, rect: Rect, r: f64) {
        let Rect { x, y, w, h } = rect;
        for py in y..y + h {
            for px in x..x + w {
                let i = self.index(px, py);
                self.px.ray_start[i] = r;
                self.px.finish(i, Outcome::Miss);
            }
        }
    }

    fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.ctx.opts.width as usize + x as usize
    }

    /// Shades the current state (no shadows).
    fn preview(&mut self) -> RgbImage {
        let mp = &self.ctx.mp;
        let live: Vec<LiveSample> = self
            .queues
            .cones
            .iter()
            .chain(&self.queues.held_cones)
            .chain(&self.queues.waiting)
            .chain(&self.queues.before_grid)
            .map(|c| (c.rect, c.point(mp.eye), c.axis))
            .chain(self.queues.rays.iter().chain(&self.queues.held_rays).map(|r| {
                let (x, y) = self.ctx.pixel(r.id);
                (Rect::new(x, y, 1, 1), r.point(), r.dir())
            }))
            .collect();
        preview(&self.ctx, &mut self.px, &live)
    }

    fn shading_pass(&mut self) {
        let (image, complete) = shade_final(&self.ctx, &mut self.px, true);
        self.stopped = !complete;
        self.finished = Some(Finished {
            image,
            complete,
            total_s: self.ctx.stop.elapsed_s(),
        });
    }
}

/// Moves the elements of `v` for which `pred` holds to the end of `taken`,
/// moving only those and the elements that fill their places (an
/// order-keeping removal would move every live sample after the first
/// removed one, each round); the rest change order, which nothing depends
/// on. `taken` is a buffer the caller keeps from round to round, so that
/// rounds reuse its pages instead of faulting in fresh ones.
fn take_where<T>(v: &mut Vec<T>, pred: impl Fn(&T) -> bool, taken: &mut Vec<T>) {
    let mut i = 0;
    while i < v.len() {
        if pred(&v[i]) {
            taken.push(v.swap_remove(i));
        } else {
            i += 1;
        }
    }
}
