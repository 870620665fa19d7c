//! Per-pixel results and the final shading pass shared by both tracers.

use super::aa;
use super::context::Ctx;
use super::error::RenderError;
use super::field::gradients;
use super::march::Outcome;
use super::shade::{facing_normal, ShadePoint};
use super::shadow::visibility;
use glam::DVec3;
use rayon::prelude::*;

/// What the primary rays found, per pixel.
pub(crate) struct Pixels {
    /// Distance from the eye to the hit; infinite for a miss or an unfinished pixel.
    pub hit_t: Vec<f64>,
    /// Distance up to which the pixel's cone is known empty (where sub-samples start).
    pub ray_start: Vec<f64>,
    /// Whether the pixel is finished.
    pub done: Vec<bool>,
    /// Shading normal at the hit (NaN until computed).
    pub normals: Vec<DVec3>,
    /// Preview colour (sRGB, unshadowed) of a finished pixel, once computed.
    pub preview: Vec<Option<[u8; 3]>>,
}

impl Pixels {
    /// All pixels unfinished.
    pub fn new(ctx: &Ctx) -> Result<Self, RenderError> {
        let n = ctx.len();
        Ok(Self {
            hit_t: ctx.try_filled(n, f64::INFINITY)?,
            ray_start: ctx.try_filled(n, 0.0)?,
            done: ctx.try_filled(n, false)?,
            normals: ctx.try_filled(n, DVec3::NAN)?,
            preview: ctx.try_filled(n, None)?,
        })
    }

    /// Records pixel `i`'s outcome.
    pub fn finish(&mut self, i: usize, outcome: Outcome) {
        self.done[i] = true;
        self.hit_t[i] = match outcome {
            Outcome::Hit(t) => t,
            Outcome::Miss => f64::INFINITY,
        };
    }

    /// Whether pixel `i` is a finished hit.
    pub fn is_hit(&self, i: usize) -> bool {
        self.hit_t[i].is_finite()
    }
}

/// The shading point of pixel `i`'s hit at distance `t` with normal `n`.
pub(crate) fn hit_point(ctx: &Ctx, i: usize, t: f64, n: DVec3) -> ShadePoint {
    let dir = ctx.camera_ray(i, 0.0, 0).dir;
    ShadePoint {
        p: ctx.view.eye + dir * t,
        dir,
        w: ctx.footprint.at(t),
        n,
    }
}

/// Computes the normals of finished hits that lack one.
pub(crate) fn ensure_normals(ctx: &Ctx, px: &mut Pixels) {
    let todo: Vec<usize> = (0..ctx.len())
        .into_par_iter()
        .filter(|&i| px.is_hit(i) && px.normals[i].is_nan())
        .collect();
    let dirs: Vec<DVec3> = todo.iter().map(|&i| ctx.camera_ray(i, 0.0, 0).dir).collect();
    let points: Vec<DVec3> = todo
        .iter()
        .zip(&dirs)
        .map(|(&i, d)| ctx.view.eye + *d * px.hit_t[i])
        .collect();
    let grads = gradients(&ctx.field, &points);
    for ((&i, g), d) in todo.iter().zip(grads).zip(dirs) {
        px.normals[i] = facing_normal(g, d);
    }
}

/// Linear colours of `pts`, with shadows if asked; false if shadows were stopped
/// (the colours are then unshadowed).
pub(crate) fn shade_points(ctx: &Ctx, pts: &[ShadePoint], shadows: bool) -> (Vec<DVec3>, bool) {
    let lit = if shadows { visibility(ctx, pts) } else { None };
    let nl = ctx.lighting.lights().len();
    let colours = pts
        .par_iter()
        .enumerate()
        .map(|(i, pt)| {
            ctx.lighting.shade(pt, |j| match &lit {
                Some(lit) if !lit[i * nl + j] => 0.0,
                _ => 1.0,
            })
        })
        .collect();
    (colours, !shadows || lit.is_some())
}

/// Final linear colours of all pixels. With `extras`, adds shadows and
/// anti-aliasing as the options ask; returns false if those were stopped.
pub(crate) fn shade_final(ctx: &Ctx, px: &mut Pixels, extras: bool) -> (Vec<DVec3>, bool) {
    ensure_normals(ctx, px);
    let hits: Vec<usize> = (0..ctx.len()).filter(|&i| px.is_hit(i)).collect();
    let pts: Vec<ShadePoint> = hits
        .iter()
        .map(|&i| hit_point(ctx, i, px.hit_t[i], px.normals[i]))
        .collect();
    let (shaded, mut complete) = shade_points(ctx, &pts, extras && ctx.opts.shadows);
    let mut colours = vec![ctx.lighting.background(); ctx.len()];
    for (&i, c) in hits.iter().zip(shaded) {
        colours[i] = c;
    }
    if extras && complete && ctx.opts.aa > 1 {
        complete = aa::antialias(ctx, px, &mut colours);
    }
    (colours, complete)
}
