//! What the primary rays found, per pixel, and the shading point of a hit.

use crate::render::error::RenderError;
use crate::render::march::Outcome;
use crate::render::setup::context::Ctx;
use crate::render::setup::options::Shadows;
use crate::render::shading::lighting::{Material, ShadePoint};
use glam::{DVec3, Vec3};

/// What the primary rays found, per pixel.
pub(crate) struct Pixels {
    /// Distance from the eye to the hit; infinite for a miss or an unfinished pixel.
    pub hit_t: Vec<f64>,
    /// Distance up to which the pixel's cone is known empty (where sub-samples start).
    pub ray_start: Vec<f64>,
    /// Whether the pixel is finished.
    pub done: Vec<bool>,
    /// Shading normal at the hit (NaN until computed), in `f32`: a unit
    /// vector to 6e-8, far below what 8-bit shading shows, at half the
    /// memory.
    pub normals: Vec<Vec3>,
    /// Whether the hit is on the surface's back ([`is_front`] is false),
    /// set with its normal.
    ///
    /// [`is_front`]: crate::render::shading::lighting::is_front
    pub back: Vec<bool>,
    /// |grad f| at the hit, set with its normal, when occlusion or soft
    /// shadows need it (else empty).
    pub slopes: Vec<f32>,
    /// Preview colour (sRGB, unshadowed) of a finished pixel, once computed;
    /// empty until the first preview (a render without previews never
    /// pays for it).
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
            normals: ctx.try_filled(n, Vec3::NAN)?,
            back: ctx.try_filled(n, false)?,
            slopes: match ctx.opts.occlusion.is_some() || matches!(ctx.opts.shadows, Shadows::Soft { .. }) {
                true => ctx.try_filled(n, f32::NAN)?,
                false => Vec::new(),
            },
            preview: Vec::new(),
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

    /// The shading point of pixel `i`'s hit (its normal computed), of
    /// `material`.
    pub fn shade_point(&self, ctx: &Ctx, i: usize, material: Material) -> ShadePoint {
        let n = self.normals[i].as_dvec3();
        ShadePoint {
            slope: self.slopes.get(i).map_or(f64::NAN, |&s| f64::from(s)),
            ..hit_point(ctx, i, self.hit_t[i], n, material, !self.back[i])
        }
    }
}

/// The shading point of pixel `i`'s hit at distance `t` with normal `n`,
/// of `material`, on the front if `front`.
pub(crate) fn hit_point(ctx: &Ctx, i: usize, t: f64, n: DVec3, material: Material, front: bool) -> ShadePoint {
    let dir = ctx.camera_ray(i, 0.0, 0).dir;
    ShadePoint {
        p: ctx.view.eye + dir * t,
        dir,
        w: ctx.footprint.at(t),
        n,
        material,
        front,
        slope: f64::NAN,
    }
}

/// The materials of pixels `hits`' hits, in one batch.
pub(crate) fn hit_materials(ctx: &Ctx, px: &Pixels, hits: &[usize]) -> Vec<Material> {
    let points: Vec<DVec3> = hits
        .iter()
        .map(|&i| ctx.view.eye + ctx.camera_ray(i, 0.0, 0).dir * px.hit_t[i])
        .collect();
    let fronts: Vec<bool> = hits.iter().map(|&i| !px.back[i]).collect();
    ctx.lighting.materials(&points, &fronts)
}

/// Pixels shaded together (normals, the final pass): the per-hit
/// temporaries (points, gradients, shading points of 80 bytes) stay a few
/// megabytes however large the image, instead of gigabytes of fresh pages.
pub(crate) const SHADE_CHUNK: usize = 1 << 16;

/// Pixels finished with the exact hits of the unit sphere seen from `eye`.
#[cfg(test)]
pub(crate) fn sphere_hits(ctx: &Ctx, eye: DVec3) -> Pixels {
    let mut px = Pixels::new(ctx).expect("pixels");
    for i in 0..ctx.len() {
        let d = ctx.camera_ray(i, 0.0, 0).dir;
        let b = eye.dot(d);
        let disc = b * b - (eye.length_squared() - 1.0);
        px.finish(
            i,
            if disc > 0.0 {
                Outcome::Hit(-b - disc.sqrt())
            } else {
                Outcome::Miss
            },
        );
    }
    px
}
