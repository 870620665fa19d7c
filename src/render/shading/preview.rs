//! Preview frames: finished pixels shaded at their hits, each live sample
//! shaded flat at the front point of its march.

use crate::render::rounds::gradients;
use crate::render::setup::context::Ctx;
use crate::render::setup::options::Rect;
use crate::render::shading::lighting::{facing_normal, is_front, srgb8, ShadePoint};
use crate::render::shading::normals::ensure_normals;
use crate::render::shading::pixels::{hit_point, Pixels};
use glam::DVec3;
use image::RgbImage;
use rayon::prelude::*;

/// A live sample as a preview shows it: the pixels it covers, the front
/// point of its march and its direction.
pub(crate) type LiveSample = (Rect, DVec3, DVec3);

/// The preview of the current state (no shadows): `live` are the samples
/// still marching, drawn where their front is inside the box.
pub(crate) fn preview(ctx: &Ctx, px: &mut Pixels, live: &[LiveSample]) -> RgbImage {
    ensure_normals(ctx, px);
    if px.preview.is_empty() {
        px.preview = vec![None; ctx.len()];
    }
    let bg = srgb8(ctx.lighting.background());
    let Pixels {
        hit_t,
        done,
        normals,
        back,
        preview,
        ..
    } = px;
    preview.par_iter_mut().enumerate().for_each(|(i, c)| {
        if c.is_none() && done[i] {
            *c = Some(match hit_t[i].is_finite() {
                true => {
                    let p = ctx.view.eye + ctx.camera_ray(i, 0.0, 0).dir * hit_t[i];
                    let material = ctx.lighting.material_at(p, !back[i]);
                    let n = normals[i].as_dvec3();
                    srgb8(
                        ctx.lighting
                            .shade(&hit_point(ctx, i, hit_t[i], n, material, !back[i]), 1.0, |_| 1.0),
                    )
                }
                false => bg,
            });
        }
    });
    let mut raw: Vec<u8> = preview.iter().flat_map(|c| c.unwrap_or(bg)).collect();
    let live: Vec<LiveSample> = live.iter().copied().filter(|&(_, p, _)| ctx.mp.clamp(p) == p).collect();
    let points: Vec<DVec3> = live.iter().map(|l| l.1).collect();
    let grads = gradients(&ctx.field, &points);
    let fronts: Vec<bool> = live.iter().zip(&grads).map(|(l, &g)| is_front(g, l.2)).collect();
    let materials = ctx.lighting.materials(&points, &fronts);
    let width = ctx.opts.width as usize;
    for ((&(rect, p, dir), g), material) in live.iter().zip(grads).zip(materials) {
        let pt = ShadePoint {
            p,
            dir,
            w: 0.0,
            n: facing_normal(g, dir),
            material,
            front: is_front(g, dir),
            slope: g.length(),
        };
        let c = srgb8(ctx.lighting.shade(&pt, 1.0, |_| 1.0));
        for y in rect.y..rect.y + rect.h {
            let row = 3 * (y as usize * width + rect.x as usize);
            for px in raw[row..row + 3 * rect.w as usize].chunks_exact_mut(3) {
                px.copy_from_slice(&c);
            }
        }
    }
    RgbImage::from_raw(ctx.opts.width, ctx.opts.height, raw)
        .unwrap_or_else(|| RgbImage::new(ctx.opts.width, ctx.opts.height))
}
