//! The final image: every hit shaded, with shadows and anti-aliasing as asked.

use crate::render::setup::context::Ctx;
use crate::render::shading::antialias::antialias;
use crate::render::shading::lighting::{srgb8, ShadePoint};
use crate::render::shading::normals::ensure_normals;
use crate::render::shading::pixels::{hit_materials, Pixels, SHADE_CHUNK};
use crate::render::shading::shadow::shade_points;
use image::RgbImage;
use rayon::prelude::*;

/// Shades the hits into `raw` (8-bit sRGB, 3 bytes a pixel),
/// [`SHADE_CHUNK`] pixels at a time, with shadows and occlusion as asked
/// if `extras`; false (at once) if shadows were stopped.
fn shade_hits(ctx: &Ctx, px: &Pixels, raw: &mut [u8], extras: bool) -> bool {
    for (k, chunk) in raw.chunks_mut(3 * SHADE_CHUNK).enumerate() {
        let start = k * SHADE_CHUNK;
        let hits: Vec<usize> = (start..start + chunk.len() / 3)
            .into_par_iter()
            .filter(|&i| px.is_hit(i))
            .collect();
        let materials = hit_materials(ctx, px, &hits);
        let pts: Vec<ShadePoint> = hits
            .par_iter()
            .zip(materials)
            .map(|(&i, a)| px.shade_point(ctx, i, a))
            .collect();
        let (shaded, complete) = shade_points(ctx, &pts, extras);
        if !complete {
            return false;
        }
        for (&i, c) in hits.iter().zip(shaded) {
            let at = 3 * (i - start);
            chunk[at..at + 3].copy_from_slice(&srgb8(c));
        }
    }
    true
}

/// The final image (8-bit sRGB, no linear colour buffer: at 4096x4096 that
/// took 400 MB). With `extras`, adds shadows and anti-aliasing as the
/// options ask; returns false if those were stopped.
pub(crate) fn shade_final(ctx: &Ctx, px: &mut Pixels, extras: bool) -> (RgbImage, bool) {
    ensure_normals(ctx, px);
    let bg = srgb8(ctx.lighting.background());
    let mut raw = vec![0; 3 * ctx.len()];
    raw.par_chunks_mut(3).for_each(|c| c.copy_from_slice(&bg));
    // Shadows that were stopped are left out of the whole image.
    let mut complete = shade_hits(ctx, px, &mut raw, extras);
    if !complete {
        shade_hits(ctx, px, &mut raw, false);
    }
    if extras && complete && ctx.opts.aa > 1 {
        complete = antialias(ctx, px, &mut raw);
    }
    let (w, h) = (ctx.opts.width, ctx.opts.height);
    (
        RgbImage::from_raw(w, h, raw).unwrap_or_else(|| RgbImage::new(w, h)),
        complete,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::setup::context::Grids;
    use crate::render::shading::lighting::facing_normal;
    use crate::render::shading::pixels::{hit_point, sphere_hits};
    use crate::render::testutil::sdf_sphere;
    use crate::render::{Camera, RenderOptions, Scene};
    use glam::DVec3;

    #[test]
    fn the_final_pass_shades_every_pixel_across_its_chunks() {
        // Over two chunks, the second one partial.
        let (w, h) = (320, 250);
        assert!(w * h > SHADE_CHUNK && w * h < 2 * SHADE_CHUNK);
        let eye = DVec3::new(0.4, 0.7, 2.6);
        let scene = Scene::new(Camera::new(eye, DVec3::ZERO, 60.0));
        let field = sdf_sphere(DVec3::ZERO, 1.0);
        let ctx = Ctx::new(
            &field,
            &scene,
            &RenderOptions::new(w as u32, h as u32, 1.0),
            Grids::Planned,
        )
        .expect("context");
        let mut px = sphere_hits(&ctx, eye);
        let (image, complete) = shade_final(&ctx, &mut px, true);
        assert!(complete);
        let mut hits = [0; 2];
        for (i, c) in image.pixels().enumerate() {
            let expected = if px.is_hit(i) {
                hits[i / SHADE_CHUNK] += 1;
                let p = eye + ctx.camera_ray(i, 0.0, 0).dir * px.hit_t[i];
                let n = facing_normal(p, ctx.camera_ray(i, 0.0, 0).dir);
                let material = ctx.lighting.material_at(p, true);
                ctx.lighting
                    .shade(&hit_point(&ctx, i, px.hit_t[i], n, material, true), 1.0, |_| 1.0)
            } else {
                ctx.lighting.background()
            };
            // The gradient's normal and the exact one may round apart.
            let off = c.0.iter().zip(srgb8(expected)).map(|(&a, b)| a.abs_diff(b)).max();
            assert!(off <= Some(1), "pixel {i}: {:?} against {:?}", c.0, srgb8(expected));
        }
        assert!(hits[0] > 1000 && hits[1] > 100, "{hits:?}");
    }
}
