//! Ambient occlusion: how much of the space along a hit's normal the
//! surface fills, from f at a few points there.

use crate::render::field::Field;
use crate::render::setup::context::Ctx;
use crate::render::shading::lighting::ShadePoint;
use crate::render::shading::normals::prunes_at_hits;
use glam::DVec3;
use rayon::prelude::*;

/// Points along the normal, at `reach k / SAMPLES` for `k = 1..=SAMPLES`.
const SAMPLES: usize = 5;

/// Hits whose points share one tape, pruned to the box around them
/// (consecutive hits lie on a row of the image, mostly on one part).
const GROUP: usize = 64;

/// The share of the ambient light (0 to 1) that reaches each of `pts`.
/// At the point `h` along the normal, a surface no nearer than `h` leaves
/// it free; one nearer occludes by `1 - free / h`, nearer points weighing
/// twice the next. The free distance is the larger of the sound empty
/// radius there and f's growth against a plane's (`f / |grad f|` with the
/// gradient at the hit), so that a loose bound does not darken a flat or
/// convex surface; inside the solid (f of the other sign) it is 0. Points
/// outside the box or where f is undefined are free.
pub(crate) fn occlusion(ctx: &Ctx, pts: &[ShadePoint], reach: f64) -> Vec<f64> {
    let height = |k: usize| reach * (k + 1) as f64 / SAMPLES as f64;
    let points: Vec<DVec3> = pts
        .iter()
        .flat_map(|pt| (0..SAMPLES).map(move |k| pt.p + pt.n * height(k)))
        .collect();
    let values = values_in_groups(ctx, &points, GROUP * SAMPLES);
    pts.par_iter()
        .enumerate()
        .map(|(i, pt)| {
            let side = if pt.front { 1.0 } else { -1.0 };
            let (mut occluded, mut total, mut weight) = (0.0, 0.0, 1.0);
            for k in 0..SAMPLES {
                let (q, f, h) = (points[i * SAMPLES + k], side * values[i * SAMPLES + k], height(k));
                let free = if ctx.mp.clamp(q) != q || f.is_nan() {
                    h
                } else if f > 0.0 {
                    let along = if pt.slope > 0.0 { f / pt.slope } else { 0.0 };
                    ctx.mp.empty_radius(q, f).max(along)
                } else {
                    0.0
                };
                occluded += weight * (1.0 - free / h).clamp(0.0, 1.0);
                total += weight;
                weight *= 0.5;
            }
            1.0 - occluded / total
        })
        .collect()
}

/// f at `points`, in parallel groups of `group` points, each by the tape
/// pruned to the part of the box around the group.
fn values_in_groups(ctx: &Ctx, points: &[DVec3], group: usize) -> Vec<f64> {
    let field = &ctx.field;
    let prune = prunes_at_hits(ctx);
    let mut out = vec![0.0; points.len()];
    points
        .par_chunks(group)
        .zip(out.par_chunks_mut(group))
        .for_each(|(pts, out)| {
            let xs: Vec<f64> = pts.iter().map(|p| p.x).collect();
            let ys: Vec<f64> = pts.iter().map(|p| p.y).collect();
            let zs: Vec<f64> = pts.iter().map(|p| p.z).collect();
            let inside = pts.iter().map(|&p| ctx.mp.clamp(p));
            let (lo, hi) = inside.fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(l, h), p| (l.min(p), h.max(p)));
            match prune.then(|| field.prune(None, lo, hi)).flatten().and_then(|p| p.tape) {
                Some(tape) => field.eval_tape(&tape, &xs, &ys, &zs, out),
                None => field.eval_batch(&xs, &ys, &zs, out),
            }
        });
    out
}
