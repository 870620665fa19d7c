//! Preview frames: finished pixels shaded at their hits, each live sample
//! shaded flat at the front point of its march.

use crate::render::field::Field;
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

/// A live sample's front lies this many of its widths from a neighbour's,
/// at most, for the two to be taken as one smooth shell.
const SHELL_SLOPE: f64 = 4.0;

/// Samples this many pixels wide or more take the shell's normal: the
/// first, coarsest ones, whose fronts are far from the surface. Smaller
/// ones are nearer, and the shell of their fronts is as rough as their
/// depths.
const SHELL_MIN_WIDTH: u32 = 8;

/// The normals of the shell that the live samples' fronts (and the hits
/// of finished pixels) make around each sample, one sample's width
/// apart: the surface as the samples close in on it, a blurred shape. The
/// gradient at a front is no estimate of the surface's normal there (a
/// noise's is random, and the first previews of a hypertexture were
/// static). `None` for a sample with no neighbour on an axis, or narrower
/// than [`SHELL_MIN_WIDTH`].
fn front_normals(ctx: &Ctx, px: &Pixels, live: &[LiveSample]) -> Vec<Option<DVec3>> {
    if live.iter().all(|&(rect, _, _)| rect.w.max(rect.h) < SHELL_MIN_WIDTH) {
        return vec![None; live.len()];
    }
    let (w, h) = (ctx.opts.width as usize, ctx.opts.height as usize);
    // The live sample covering each pixel (finished pixels have none): 4
    // bytes a pixel, and a hit's point computed only where it is looked at.
    let mut owner = vec![u32::MAX; w * h];
    for (k, &(rect, _, _)) in live.iter().enumerate() {
        for y in rect.y..rect.y + rect.h {
            let row = y as usize * w;
            owner[row + rect.x as usize..row + (rect.x + rect.w) as usize].fill(k as u32);
        }
    }
    let front = |i: usize| match owner[i] {
        u32::MAX => px
            .is_hit(i)
            .then(|| ctx.view.eye + ctx.camera_ray(i, 0.0, 0).dir * px.hit_t[i]),
        k => Some(live[k as usize].1),
    };
    live.par_iter()
        .map(|&(rect, p, dir)| {
            if rect.w.max(rect.h) < SHELL_MIN_WIDTH {
                return None;
            }
            let (cx, cy) = (i64::from(rect.x + rect.w / 2), i64::from(rect.y + rect.h / 2));
            let reach = SHELL_SLOPE * ctx.footprint.at((p - ctx.view.eye).length()) * f64::from(rect.w.max(rect.h));
            let at = |x: i64, y: i64| {
                let inside = (0..w as i64).contains(&x) && (0..h as i64).contains(&y);
                let q = if inside {
                    front(y as usize * w + x as usize)
                } else {
                    None
                };
                q.filter(|q| q.is_finite() && q.distance(p) <= reach)
            };
            let tangent = |before: Option<DVec3>, after: Option<DVec3>| match (before, after) {
                (Some(b), Some(a)) => Some(a - b),
                (None, Some(a)) => Some(a - p),
                (Some(b), None) => Some(p - b),
                (None, None) => None,
            };
            let (dx, dy) = (i64::from(rect.w), i64::from(rect.h));
            let across = tangent(at(cx - dx, cy), at(cx + dx, cy))?;
            let down = tangent(at(cx, cy - dy), at(cx, cy + dy))?;
            let n = across.cross(down).try_normalize()?;
            Some(if n.dot(dir) > 0.0 { -n } else { n })
        })
        .collect()
}

/// Samples this many pixels wide or more take the smoothed normal; on
/// smaller ones, near the surface, the gradient is the better normal.
const SMOOTH_MIN_WIDTH: u32 = 2;

/// The normals of f smoothed over each live sample's width: central
/// differences of f a half width either side of the front along each
/// axis. The gradient at a front is no estimate of the surface's normal
/// there when f varies faster than the sample is wide (a noise's is
/// random, and the first previews of a hypertexture were static); the
/// differences see only what varies slower. `None` for a sample narrower
/// than [`SMOOTH_MIN_WIDTH`] or as wide as [`SHELL_MIN_WIDTH`], or where
/// the differences have no direction.
fn smooth_normals(ctx: &Ctx, live: &[LiveSample]) -> Vec<Option<DVec3>> {
    let wide: Vec<usize> = (0..live.len())
        .filter(|&k| (SMOOTH_MIN_WIDTH..SHELL_MIN_WIDTH).contains(&live[k].0.w.max(live[k].0.h)))
        .collect();
    let half = |k: usize| {
        let (rect, p, _) = live[k];
        0.5 * ctx.footprint.at((p - ctx.view.eye).length()) * f64::from(rect.w.max(rect.h))
    };
    let points: Vec<DVec3> = wide
        .iter()
        .flat_map(|&k| {
            let (p, h) = (live[k].1, half(k));
            [DVec3::X, DVec3::Y, DVec3::Z]
                .into_iter()
                .flat_map(move |e| [p + e * h, p - e * h])
        })
        .collect();
    let mut values = vec![0.0; points.len()];
    values
        .par_chunks_mut(6 * 64)
        .zip(points.par_chunks(6 * 64))
        .for_each(|(out, pts)| {
            let [xs, ys, zs] = [0, 1, 2].map(|a| pts.iter().map(|p| p[a]).collect::<Vec<f64>>());
            ctx.field.eval_batch(&xs, &ys, &zs, out);
        });
    let mut normals = vec![None; live.len()];
    for (j, &k) in wide.iter().enumerate() {
        let v = &values[6 * j..6 * j + 6];
        let g = DVec3::new(v[0] - v[1], v[2] - v[3], v[4] - v[5]);
        if g.is_finite() && g != DVec3::ZERO {
            normals[k] = Some(facing_normal(g, live[k].2));
        }
    }
    normals
}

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
    // The shell's normal for the coarsest samples, f's smoothed over the
    // sample for smaller ones, the gradient for single pixels.
    let shell = front_normals(ctx, px, &live);
    let smooth = smooth_normals(ctx, &live);
    let normals = shell.into_iter().zip(smooth).map(|(a, b)| a.or(b));
    for (((&(rect, p, dir), g), material), n) in live.iter().zip(grads).zip(materials).zip(normals) {
        let pt = ShadePoint {
            p,
            dir,
            w: 0.0,
            n: n.unwrap_or_else(|| facing_normal(g, dir)),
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
