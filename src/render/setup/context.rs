//! Everything one render needs, validated once: counted field, view, marching
//! parameters, lighting, options and clock.

use crate::cache::CacheUse;
use crate::render::bounds::cell::Build;
use crate::render::bounds::local::{Active, LocalBounds};
use crate::render::bounds::plan::looseness;
use crate::render::bounds::plan::Plan;
use crate::render::bounds::store::{grid_key, load_grid, store_grid};
use crate::render::counting::CountingField;
use crate::render::error::RenderError;
use crate::render::field::Field;
use crate::render::march::{Footprint, MarchParams, RaySpec};
use crate::render::setup::camera::View;
use crate::render::setup::options::{BoundMode, Method, Rect, RenderOptions, LOCAL_LOOSENESS};
use crate::render::setup::scene::Scene;
use crate::render::setup::stop::Stop;
use crate::render::shading::lighting::Lighting;
use crate::render::stats::Stats;

/// The validated setting of one render.
pub(crate) struct Ctx<'f> {
    /// The field, counting every evaluation.
    pub field: CountingField<'f>,
    /// Camera bound to the image.
    pub view: View,
    /// Marching parameters.
    pub mp: MarchParams,
    /// Seconds spent building local bounds (part of the render's time).
    pub bound_build_s: f64,
    /// Cells per axis of the local bounds' grid (0: none).
    pub local_cells: u32,
    /// Fine cells per grid cell along each axis (0: no grid, 1: none).
    pub local_refine: u32,
    /// Grid cells that have fine cells.
    pub refined_cells: u64,
    /// The bounds in use (global when the field offers no local ones).
    pub bound: BoundMode,
    /// Lights and colours.
    pub lighting: Lighting,
    /// Footprint of a camera pixel ray.
    pub footprint: Footprint,
    /// The options as given.
    pub opts: RenderOptions,
    /// Clock and stop conditions.
    pub stop: Stop,
    /// What is still to build of the planned grid of local bounds.
    pending: Option<Pending>,
    /// What the cache of grids did for the last grid built.
    grid_cache: CacheUse,
}

/// Cells per axis of the first grid of a [`Grids::CoarseFirst`] render: a
/// 64th or less of the planned grid's jets, so the first preview comes
/// soon.
const FIRST_CELLS: u32 = 8;

/// What a [`Grids::CoarseFirst`] render does once its first preview is
/// ready; until then its first samples that would split wait.
#[derive(Clone, Copy, Debug)]
enum Pending {
    /// Build the planned grid of local bounds.
    Grid(Plan),
    /// Nothing (a render by the global bound): the first samples wait only
    /// so that the first preview comes as soon as with a grid to build.
    Preview,
}

/// Which grids of local bounds a render builds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Grids {
    /// The planned grid, before anything is marched.
    Planned,
    /// A coarse grid of [`FIRST_CELLS`] per axis, without fine cells,
    /// first; the planned one when [`Ctx::finish_grid`] is called (the
    /// progressive render calls it once its first preview is ready).
    CoarseFirst,
}

/// Refuses a grid of local bounds larger than the memory the system has
/// free (Linux's `MemAvailable`; no check where it is unknown): building
/// it would be killed, or abort, part way.
fn check_grid_memory(cells: u32) -> Result<(), RenderError> {
    let need = LocalBounds::build_bytes(cells);
    let Some(free) = available_memory() else {
        return Ok(());
    };
    if need <= free {
        return Ok(());
    }
    let gb = |b: u64| b as f64 / 1e9;
    Err(RenderError::BadOption(format!(
        "local_cells {cells} needs about {:.1} GB for its grid, and {:.1} GB of memory is available: use fewer cells",
        gb(need),
        gb(free)
    )))
}

/// The memory available for new allocations, from `/proc/meminfo`.
fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

impl<'f> Ctx<'f> {
    /// Validates everything and starts the clock.
    pub fn new(field: &'f dyn Field, scene: &Scene, opts: &RenderOptions, grids: Grids) -> Result<Self, RenderError> {
        opts.validate()?;
        scene.validate()?;
        let (lo, hi) = field.bounds();
        if !(lo.is_finite() && hi.is_finite() && lo.cmple(hi).all()) {
            return Err(RenderError::BadBounds {
                lo: lo.to_array(),
                hi: hi.to_array(),
            });
        }
        let (full_width, full_height) = opts.full_size();
        let view = View::new(&scene.camera, full_width, full_height);
        let view = opts.part.map_or(view, |p| view.part(p.x, p.y));
        // The scene's own size (not at least 1: a scene 1e-11 across got
        // footprints of 1e-9, blocky and swollen); the box is valid, so the
        // distance is positive but for boxes below 1e-300 or so.
        let scale = lo
            .distance(hi)
            .max(scene.camera.eye.distance(lo))
            .max(f64::MIN_POSITIVE);
        let stop = Stop::new(opts.time_limit, opts.cancel.clone());
        let mp = MarchParams::new(opts.lipschitz, (lo, hi), view.eye, opts.max_steps);
        // Counted from here on: the local bounds' probe of f is evaluations too.
        let counting = CountingField::new(field);
        let mut ctx = Self {
            field: counting,
            view,
            bound_build_s: 0.0,
            local_cells: 0,
            local_refine: 0,
            refined_cells: 0,
            bound: BoundMode::Global,
            mp,
            lighting: Lighting::new(scene, lo, hi),
            footprint: Footprint {
                per_unit: view.pixel_angle(),
                min: 1e-9 * scale,
            },
            opts: opts.clone(),
            stop,
            pending: None,
            grid_cache: CacheUse::Off,
        };
        // Auto needs the looseness at once; local bounds only to size a
        // grid finer than 8^3 (a render's evaluations count it).
        let auto = (opts.bound == BoundMode::Auto).then(|| looseness(&ctx.field, opts.lipschitz));
        let local = match opts.bound {
            BoundMode::Global => false,
            BoundMode::Local => true,
            BoundMode::Auto => auto.is_some_and(|l| l >= LOCAL_LOOSENESS),
        };
        if local {
            let plan = ctx.plan_grid(|| auto.unwrap_or_else(|| looseness(&ctx.field, opts.lipschitz)));
            check_grid_memory(plan.cells)?;
            let first = Plan {
                cells: FIRST_CELLS,
                budget: 0.0,
            };
            match grids {
                Grids::CoarseFirst if plan.cells > FIRST_CELLS => {
                    ctx.build_grid(first, Some(1), false);
                    ctx.pending = Some(Pending::Grid(plan));
                }
                // The planned grid is as coarse as the first would be: the
                // first preview marches by the global bound alone (a
                // noise's 8^3 grid took 80 ms of landscape's first 130).
                Grids::CoarseFirst if plan.cells <= FIRST_CELLS => ctx.pending = Some(Pending::Grid(plan)),
                _ => ctx.build_grid(plan, opts.local_refine, true),
            }
            if ctx.bound == BoundMode::Local {
                // The plan's sampling of f is part of the build.
                ctx.bound_build_s = ctx.stop.elapsed_s();
            }
        } else if grids == Grids::CoarseFirst {
            ctx.pending = Some(Pending::Preview);
        }
        Ok(ctx)
    }

    /// How fine a grid of local bounds the options and the field ask for,
    /// with the global bound `looseness()` times |grad f| near the surface.
    fn plan_grid(&self, looseness: impl FnOnce() -> f64) -> Plan {
        let opts = &self.opts;
        let (full_width, full_height) = opts.full_size();
        // The whole image's: every part of it gets the same grid.
        let pixels = full_width as usize * full_height as usize;
        match (opts.local_cells, opts.local_refine) {
            (Some(cells), Some(_)) => Plan { cells, budget: 0.0 },
            (cells, _) => {
                let plan = crate::render::bounds::plan::plan(
                    &self.field,
                    crate::render::bounds::local::DEFAULT_CELLS,
                    pixels,
                    looseness,
                );
                Plan {
                    cells: cells.unwrap_or(plan.cells),
                    ..plan
                }
            }
        }
    }

    /// Builds the grid of `plan` (`refine` fine cells per cell if given, else
    /// as the plan affords) and marches with it from now on; keeps the
    /// bounds held if the field has no local bounds or the render stopped.
    /// Only the planned grid's build is `reported` to the options' progress
    /// line: the first, coarse one is too short to show.
    fn build_grid(&mut self, plan: Plan, refine: Option<u32>, reported: bool) {
        let start = self.stop.elapsed_s();
        let cost = self.field.local_cost();
        let refine_given = refine;
        let refine = |active: &Active| {
            refine.unwrap_or_else(|| crate::render::bounds::plan::affordable_refine(&plan, cost, active))
        };
        let opts = &self.opts;
        // The cells' jets take most of a build; their merges into
        // neighbourhoods, the last tenth shown, the rest.
        let report = |share: f64| {
            if let Some(p) = opts.build_progress.as_ref().filter(|_| reported) {
                (p.0)(share);
            }
        };
        let progress = |share: f64| report(0.9 * share);
        let stop = &self.stop;
        let cancelled = || stop.should_stop();
        let build = Build {
            cancelled: &cancelled,
            progress: &progress,
            prune: opts.prune,
        };
        // The key hashes the whole tape: only worked out for a cache.
        let cache = opts
            .cache
            .as_ref()
            .and_then(|c| Some((c, self.grid_key(plan, refine_given)?)));
        let loaded = cache.and_then(|(cache, key)| load_grid(cache, key));
        let built = match loaded {
            Some((local, counts)) => {
                self.field.add_counts(counts);
                self.grid_cache = CacheUse::Loaded;
                Some(local)
            }
            None => {
                let before = self.field.build_counts();
                let built = match refine_given {
                    Some(1) => LocalBounds::build_without_fine(&self.field, opts.lipschitz, plan.cells, &build),
                    _ => LocalBounds::build_with(&self.field, opts.lipschitz, plan.cells, &refine, &build),
                };
                // A build that a stop cut short may lack its fine cells.
                if let (Some((cache, key)), Some(local), false) = (cache, &built, stop.should_stop()) {
                    let counts = self.field.build_counts().since(before);
                    self.grid_cache = CacheUse::of_store(store_grid(cache, key, local, counts));
                }
                built
            }
        };
        report(1.0);
        if let Some(local) = built {
            (self.local_refine, self.refined_cells) = (local.refine() as u32, local.refined_cells() as u64);
            if self.bound == BoundMode::Local {
                self.mp.replace_local(local);
            } else {
                self.mp = self.mp.clone().with_local(local);
                if opts.segments {
                    self.mp = self.mp.clone().with_segments(cost);
                }
            }
            (self.bound, self.local_cells) = (BoundMode::Local, plan.cells);
        }
        self.bound_build_s += self.stop.elapsed_s() - start;
    }

    /// The key of the grid of `plan` with `refine` fine cells (`None`: as
    /// the plan affords) in a cache of grids, if the field has a key.
    fn grid_key(&self, plan: Plan, refine: Option<u32>) -> Option<u128> {
        let field = self.field.content_key()?;
        let refine = refine.map_or(u64::MAX, u64::from);
        let settings = [
            u64::from(plan.cells),
            plan.budget.to_bits(),
            refine,
            u64::from(self.opts.prune),
        ];
        Some(grid_key(field, self.opts.lipschitz, &settings))
    }

    /// True until [`Self::finish_grid`] in a [`Grids::CoarseFirst`] render:
    /// its first samples that would split wait meanwhile.
    pub fn grid_pending(&self) -> bool {
        self.pending.is_some()
    }

    /// Builds the planned grid of local bounds, if still pending, and
    /// marches with it from now on.
    pub fn finish_grid(&mut self) {
        if let Some(Pending::Grid(plan)) = self.pending.take() {
            self.build_grid(plan, self.opts.local_refine, true);
        }
    }

    /// Whether any pixel of `rect` is wanted ([`RenderOptions::needed`]).
    pub fn needs(&self, rect: &Rect) -> bool {
        self.opts.needed.is_none_or(|n| n.intersects(rect))
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.opts.width as usize * self.opts.height as usize
    }

    /// Column and row of pixel index `i`.
    pub fn pixel(&self, i: usize) -> (u32, u32) {
        let w = self.opts.width as usize;
        ((i % w) as u32, (i / w) as u32)
    }

    /// The camera ray through the centre of pixel `i`, known empty up to `t_start`.
    pub fn camera_ray(&self, i: usize, t_start: f64, steps: u32) -> RaySpec {
        let (x, y) = self.pixel(i);
        RaySpec {
            origin: self.view.eye,
            dir: self.view.pixel_dir(x, y),
            t_start,
            t_end: f64::INFINITY,
            footprint: self.footprint,
            steps,
        }
    }

    /// Stats of this render so far; without a first frame, `first_frame_s` is the total time.
    pub fn stats(&self, method: Method, passes: u64, first_frame_s: Option<f64>, complete: bool) -> Stats {
        let total_s = self.stop.elapsed_s();
        Stats {
            method,
            width: self.opts.width,
            height: self.opts.height,
            lipschitz: self.opts.lipschitz,
            bound: self.bound,
            bound_build_s: self.bound_build_s,
            local_cells: self.local_cells,
            local_refine: self.local_refine,
            refined_cells: self.refined_cells,
            evaluations: self.field.count(),
            mean_tape_len: self.field.mean_tape_len(),
            prunes: self.field.prunes(),
            segment_jets: self.field.segments(),
            segment_intervals: self.field.segment_intervals(),
            capped_rays: self.mp.capped_rays(),
            passes,
            first_frame_s: first_frame_s.unwrap_or(total_s),
            total_s,
            complete,
            grid_cache: self.grid_cache.clone(),
        }
    }

    /// A vector of `n` copies of `value`, or an error instead of an abort when it
    /// cannot be allocated.
    pub fn try_filled<T: Clone>(&self, n: usize, value: T) -> Result<Vec<T>, RenderError> {
        let mut v = Vec::new();
        v.try_reserve_exact(n).map_err(|e| RenderError::TooLarge {
            width: self.opts.width,
            height: self.opts.height,
            reason: format!("cannot allocate buffers: {e}"),
        })?;
        v.resize(n, value);
        Ok(v)
    }
}
