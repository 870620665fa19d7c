//! The queues of live samples: active ones march; held ones (outside the
//! active regions) wait for the regions to finish; cones about to split into
//! pixel rays wait while the most rays allowed are marching.

use super::ProgressiveRender;
use crate::render::march::RayMarch;
use crate::render::progressive::cone::{Cone, ConeState};
use crate::render::progressive::SETTLE_STEPS;
use crate::render::setup::options::Rect;

/// Most pixel rays marching at once. A cone whose children would be pixel
/// rays waits (it has stopped marching) while there are as many, so that a
/// large image's whole wavefront of rays is never held at once. Each ray
/// marches as it would anyway: the image and the evaluations are the same.
const RAY_CAP: usize = 1 << 20;

/// The live samples and rays of a render, by queue.
pub(super) struct Queues {
    /// The active regions (empty: the whole image).
    pub regions: Vec<Rect>,
    /// True when no live sample touches the regions (everything refines).
    pub regions_done: bool,
    pub cones: Vec<Cone>,
    pub held_cones: Vec<Cone>,
    /// Cones that would split into pixel rays, waiting for fewer marching
    /// rays than `ray_cap`.
    pub waiting: Vec<Cone>,
    /// Cones that would split before the render's planned grid of local
    /// bounds is built: they split by its facts once it is (so that the
    /// coarse first grid's weaker bounds do not split them early, which
    /// would cost their descendants' steps for the rest of the render).
    pub before_grid: Vec<Cone>,
    /// Most pixel rays marching at once ([`RAY_CAP`]).
    pub ray_cap: usize,
    pub rays: Vec<RayMarch>,
    pub held_rays: Vec<RayMarch>,
}

impl Queues {
    /// The queues of a render starting with `cones` (as yet empty, with
    /// room for the first samples) and the active `regions`.
    pub fn new(cones: Vec<Cone>, regions: Vec<Rect>) -> Self {
        Self {
            regions_done: regions.is_empty(),
            regions,
            cones,
            held_cones: Vec::new(),
            waiting: Vec::new(),
            before_grid: Vec::new(),
            ray_cap: RAY_CAP,
            rays: Vec::new(),
            held_rays: Vec::new(),
        }
    }
}

impl ProgressiveRender<'_> {
    pub(super) fn wanted(&self, rect: &Rect) -> bool {
        self.queues.regions_done || self.queues.regions.iter().any(|r| r.intersects(rect))
    }

    /// Splits live samples and rays into active (touching a region) and held.
    pub(super) fn activate(&mut self) {
        if self.queues.regions.is_empty() && self.queues.regions_done {
            self.release_held();
            return;
        }
        self.queues.regions_done = self.queues.regions.is_empty();
        let cones: Vec<Cone> = self
            .queues
            .cones
            .drain(..)
            .chain(self.queues.held_cones.drain(..))
            .collect();
        let rays: Vec<RayMarch> = self
            .queues
            .rays
            .drain(..)
            .chain(self.queues.held_rays.drain(..))
            .collect();
        for cone in cones {
            self.push_cone(cone);
        }
        for ray in rays {
            self.push_ray(ray);
        }
        if self.queues.cones.is_empty() && self.queues.rays.is_empty() {
            self.release_held();
        }
    }

    /// All region samples are done: everything else refines.
    pub(super) fn release_held(&mut self) {
        self.queues.regions_done = true;
        self.queues.cones.append(&mut self.queues.held_cones);
        self.queues.rays.append(&mut self.queues.held_rays);
    }

    /// A coarse sample still settling is never held: the first full preview
    /// covers the whole image, regions or not, and is cheap.
    pub(super) fn push_cone(&mut self, cone: Cone) {
        if self.wanted(&cone.rect) || (cone.coarse && cone.steps < SETTLE_STEPS) {
            self.queues.cones.push(cone);
        } else {
            self.queues.held_cones.push(cone);
        }
    }

    pub(super) fn push_ray(&mut self, ray: RayMarch) {
        let (x, y) = self.ctx.pixel(ray.id);
        if self.wanted(&Rect::new(x, y, 1, 1)) {
            self.queues.rays.push(ray);
        } else {
            self.queues.held_rays.push(ray);
        }
    }

    /// Pixel rays marching now. Held rays (outside the active regions) do
    /// not count: a cone in a region must not wait for them, which only
    /// march once the regions are done.
    pub(super) fn marching_rays(&self) -> usize {
        self.queues.rays.len()
    }

    /// The cones that waited for the planned grid march again, and split
    /// if its bounds say so at their next step.
    pub(super) fn release_before_grid(&mut self) {
        for mut cone in std::mem::take(&mut self.queues.before_grid) {
            cone.state = ConeState::March;
            // It wanted to split, which is settled for the preview: no
            // longer a first sample that marches outside the regions.
            cone.coarse = false;
            self.push_cone(cone);
        }
    }

    /// Splits waiting cones into their pixel rays while fewer than
    /// `ray_cap` rays march.
    pub(super) fn release_waiting(&mut self) {
        while self.marching_rays() < self.queues.ray_cap {
            let Some(cone) = self.queues.waiting.pop() else {
                return;
            };
            self.split(cone);
        }
    }
}
