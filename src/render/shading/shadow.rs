//! Shadows: rays toward each light with the same Lipschitz stepping and hit
//! rule, hard (a hit is dark) or soft (also dimmed where the ray passes near
//! the surface), and the colours of points lit with them.

use crate::render::field::Field;
use crate::render::march::{run_rays, Footprint, MarchParams, Outcome, RayMarch, RaySpec};
use crate::render::rounds::{eval_round, Probe, SegmentFact};
use crate::render::setup::context::Ctx;
use crate::render::setup::options::Shadows;
use crate::render::setup::stop::Stop;
use crate::render::shading::lighting::ShadePoint;
use crate::render::shading::occlusion::occlusion;
use crate::render::tapes::TapeId;
use glam::DVec3;
use rayon::prelude::*;

/// Shadow rays start this many footprints off the surface, along the normal.
const OFFSET_FOOTPRINTS: f64 = 2.0;

/// Points whose shadow rays are marched at once (bounds memory on huge images).
const POINTS_PER_BATCH: usize = 1 << 18;

/// A soft shadow ray stops once its light is dimmed below this share: the
/// rest of it could only dim it further, to no visible end (an 8-bit
/// channel's step is 1/255 of full light).
const DARK: f64 = 1.0 / 1024.0;

/// Per point and light (index `point * lights + light`): the share of the
/// light that reaches the point, 0 (shadowed) to 1. Lights behind the
/// surface are left 1 (shading ignores them). `None` if the render was
/// stopped meanwhile.
pub(crate) fn visibility(ctx: &Ctx, pts: &[ShadePoint]) -> Option<Vec<f64>> {
    let nl = ctx.lighting.lights().len();
    let mut lit = vec![1.0; pts.len() * nl];
    for (b, batch) in pts.chunks(POINTS_PER_BATCH).enumerate() {
        let first = b * POINTS_PER_BATCH * nl;
        let rays = shadow_rays(ctx, batch);
        let done = match ctx.opts.shadows {
            Shadows::Soft { spread_deg } => {
                let tan_spread = spread_deg.to_radians().tan();
                let soft = rays
                    .into_iter()
                    .map(|(ray, pt)| SoftRay::new(ray, pt, tan_spread))
                    .collect();
                run_soft(&ctx.field, soft, &ctx.mp, &ctx.stop, |id, share| {
                    lit[first + id] = share
                })
            }
            _ => {
                let rays = rays.into_iter().map(|(ray, _)| ray).collect();
                let (_, done) = run_rays(&ctx.field, rays, &ctx.mp, &ctx.stop, |id, o| {
                    if let Outcome::Hit(_) = o {
                        lit[first + id] = 0.0;
                    }
                });
                done
            }
        };
        if !done {
            return None;
        }
    }
    Some(lit)
}

/// Rays from each point toward each light it faces, tagged `point * lights +
/// light`, each with the point it leaves.
fn shadow_rays<'p>(ctx: &Ctx, pts: &'p [ShadePoint]) -> Vec<(RayMarch, &'p ShadePoint)> {
    let lights = ctx.lighting.lights();
    let mut rays = Vec::new();
    for (i, pt) in pts.iter().enumerate() {
        for (j, light) in lights.iter().enumerate() {
            let (dir, facing) = ctx.lighting.toward(j, pt);
            if !facing {
                continue;
            }
            let origin = pt.p + pt.n * (OFFSET_FOOTPRINTS * pt.w);
            let spec = RaySpec {
                origin,
                dir,
                t_start: 0.0,
                t_end: light.position.distance(origin),
                footprint: Footprint {
                    per_unit: 0.0,
                    min: pt.w,
                },
                steps: 0,
            };
            rays.push((RayMarch::new(i * lights.len() + j, spec, &ctx.mp), pt));
        }
    }
    rays
}

/// A soft shadow ray: a shadow ray that also keeps the least, over the
/// points it evaluates, of the free distance there against `tan(spread)`
/// times the point's distance from the surface point it left. Below 1 the
/// surface covers part of the light's ball as seen from there. The free
/// distance is the larger of the sound empty radius and `|f| / |grad f|`
/// with the gradient at the lit point: near that point its own surface is
/// the nearest, and a bound far above |grad f| (a noise's, or beside a
/// singular point) would otherwise dim every light that is not overhead.
struct SoftRay {
    ray: RayMarch,
    from: DVec3,
    /// |grad f| at `from`, or NaN.
    slope: f64,
    tan_spread: f64,
    least: f64,
}

impl SoftRay {
    fn new(ray: RayMarch, from: &ShadePoint, tan_spread: f64) -> Self {
        Self {
            ray,
            from: from.p,
            slope: from.slope,
            tan_spread,
            least: 1.0,
        }
    }

    /// The share of the light that reaches the surface point, once known:
    /// 0 for a hit, else the covered share of the light's ball by a smooth
    /// step of `least`.
    fn share(&self) -> Option<f64> {
        if self.least <= DARK {
            return Some(0.0);
        }
        match self.ray.outcome()? {
            Outcome::Hit(_) => Some(0.0),
            Outcome::Miss => {
                let s = self.least.clamp(0.0, 1.0);
                Some(s * s * (3.0 - 2.0 * s))
            }
        }
    }
}

impl Probe for SoftRay {
    type Shared = MarchParams;

    fn tape(&self) -> TapeId {
        self.ray.tape()
    }

    fn query(&self, mp: &MarchParams) -> DVec3 {
        self.ray.query(mp)
    }

    fn advance(&mut self, f: f64, mp: &MarchParams) {
        let q = self.ray.query(mp);
        let away = q.distance(self.from) * self.tan_spread;
        if f.is_finite() && away > 0.0 {
            let along = if self.slope > 0.0 { f.abs() / self.slope } else { 0.0 };
            self.least = self.least.min(mp.empty_radius(q, f).max(along) / away);
        }
        self.ray.advance(f, mp);
    }

    fn segment(&self, mp: &MarchParams) -> Option<[DVec3; 2]> {
        self.ray.segment(mp)
    }

    fn advance_segment(&mut self, fact: &SegmentFact, mp: &MarchParams) {
        self.ray.advance_segment(fact, mp);
    }
}

/// Marches soft shadow rays to the end, calling `on_done(id, share)` for
/// each; false if stopped first.
fn run_soft(
    field: &dyn Field,
    mut rays: Vec<SoftRay>,
    mp: &MarchParams,
    stop: &Stop,
    mut on_done: impl FnMut(usize, f64),
) -> bool {
    loop {
        rays.retain(|r| match r.share() {
            Some(share) => {
                on_done(r.ray.id, share);
                false
            }
            None => true,
        });
        if rays.is_empty() {
            return true;
        }
        if stop.should_stop() {
            return false;
        }
        eval_round(field, &mut rays, mp);
    }
}

/// Linear colours of `pts`, with shadows and occlusion as the options ask
/// when `extras`; false if those were stopped (the colours are then plain).
pub(crate) fn shade_points(ctx: &Ctx, pts: &[ShadePoint], extras: bool) -> (Vec<DVec3>, bool) {
    let shadows = extras && ctx.opts.shadows.any();
    let lit = if shadows { visibility(ctx, pts) } else { None };
    let ambient = match ctx.opts.occlusion {
        Some(reach) if extras => occlusion(ctx, pts, reach),
        _ => Vec::new(),
    };
    let nl = ctx.lighting.lights().len();
    let colours = pts
        .par_iter()
        .enumerate()
        .map(|(i, pt)| {
            let sky = ambient.get(i).copied().unwrap_or(1.0);
            ctx.lighting
                .shade(pt, sky, |j| lit.as_ref().map_or(1.0, |lit| lit[i * nl + j]))
        })
        .collect();
    (colours, !shadows || lit.is_some())
}
