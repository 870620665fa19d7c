//! The baseline: conventional per-pixel Lipschitz ray casting, as a wavefront.

use crate::render::error::RenderError;
use crate::render::field::Field;
use crate::render::frame::RenderOutput;
use crate::render::march::{run_rays, Outcome, RayMarch};
use crate::render::setup::context::{Ctx, Grids};
use crate::render::setup::options::{Method, Rect, RenderOptions};
use crate::render::setup::scene::Scene;
use crate::render::shading::image::shade_final;
use crate::render::shading::pixels::Pixels;
use rayon::prelude::*;

/// Renders with one ray per pixel from where it enters the bounds box, all live
/// rays stepped together (one batched round per step) with the shared hit rule.
/// A stop leaves unfinished pixels as background and `complete: false`.
pub(crate) fn render(field: &dyn Field, scene: &Scene, opts: &RenderOptions) -> Result<RenderOutput, RenderError> {
    let ctx = Ctx::new(field, scene, opts, Grids::Planned)?;
    let mut px = Pixels::new(&ctx)?;
    let mut rays = Vec::new();
    rays.try_reserve_exact(ctx.len()).map_err(|e| RenderError::TooLarge {
        width: opts.width,
        height: opts.height,
        reason: format!("cannot allocate rays: {e}"),
    })?;
    let needed = |i: usize| {
        let (x, y) = ctx.pixel(i);
        ctx.needs(&Rect::new(x, y, 1, 1))
    };
    rays.par_extend(
        (0..ctx.len())
            .into_par_iter()
            .filter(|&i| needed(i))
            .map(|i| RayMarch::new(i, ctx.camera_ray(i, 0.0, 0), &ctx.mp)),
    );
    for i in (0..ctx.len()).filter(|&i| !needed(i)) {
        px.finish(i, Outcome::Miss);
    }
    let (rounds, finished) = run_rays(&ctx.field, rays, &ctx.mp, &ctx.stop, |i, o| px.finish(i, o));
    let (image, extras_done) = shade_final(&ctx, &mut px, finished);
    let stats = ctx.stats(Method::Raycast, rounds, None, finished && extras_done);
    Ok(RenderOutput::new(image, px.hit_t, stats))
}
