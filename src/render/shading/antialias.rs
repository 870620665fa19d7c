//! Anti-aliasing (the paper's appendix): pixels on a silhouette or a depth jump
//! are subdivided into `aa x aa` sub-samples whose colours are averaged.

use crate::render::march::{run_rays, Footprint, Outcome, RayMarch, RaySpec};
use crate::render::rounds::gradients;
use crate::render::setup::context::Ctx;
use crate::render::shading::lighting::{facing_normal, is_front, srgb8, ShadePoint};
use crate::render::shading::pixels::Pixels;
use crate::render::shading::shadow::shade_points;
use glam::DVec3;
use rayon::prelude::*;

/// Depth difference, in footprints, between neighbouring hits that marks an edge.
const DEPTH_JUMP: f64 = 8.0;

/// Pixels whose hit/miss differs from a 4-neighbour's, or whose depth jumps.
pub(crate) fn edge_pixels(hit_t: &[f64], width: usize, fp: &Footprint) -> Vec<usize> {
    let height = hit_t.len() / width.max(1);
    let differs = |a: f64, b: f64| {
        a.is_finite() != b.is_finite() || (a.is_finite() && (a - b).abs() > DEPTH_JUMP * fp.at(a.min(b)))
    };
    (0..hit_t.len())
        .into_par_iter()
        .filter(|&i| {
            let (x, y) = (i % width, i / width);
            let t = hit_t[i];
            (x > 0 && differs(t, hit_t[i - 1]))
                || (x + 1 < width && differs(t, hit_t[i + 1]))
                || (y > 0 && differs(t, hit_t[i - width]))
                || (y + 1 < height && differs(t, hit_t[i + width]))
        })
        .collect()
}

/// Sub-sample rays marched at once (bounds memory on huge images).
const RAYS_PER_BATCH: usize = 1 << 20;

/// Replaces the colours of edge pixels in `raw` (8-bit sRGB, 3 bytes a
/// pixel) by the average of their sub-samples' linear colours. Returns
/// false if the render was stopped meanwhile (some colours then unchanged).
pub(crate) fn antialias(ctx: &Ctx, px: &Pixels, raw: &mut [u8]) -> bool {
    let n = ctx.opts.aa as usize;
    let edges = edge_pixels(&px.hit_t, ctx.opts.width as usize, &ctx.footprint);
    edges
        .chunks((RAYS_PER_BATCH / (n * n)).max(1))
        .all(|batch| antialias_batch(ctx, px, batch, raw))
}

/// Anti-aliases the pixels `edges`; false if stopped.
fn antialias_batch(ctx: &Ctx, px: &Pixels, edges: &[usize], raw: &mut [u8]) -> bool {
    let n = ctx.opts.aa as usize;
    let per_pixel = n * n;
    let footprint = Footprint {
        per_unit: ctx.footprint.per_unit / n as f64,
        min: ctx.footprint.min,
    };
    let specs: Vec<RaySpec> = edges
        .par_iter()
        .flat_map_iter(|&i| {
            let (x, y) = ctx.pixel(i);
            (0..per_pixel).map(move |s| {
                let fx = ((s % n) as f64 + 0.5) / n as f64;
                let fy = ((s / n) as f64 + 0.5) / n as f64;
                RaySpec {
                    origin: ctx.view.eye,
                    dir: ctx.view.sub_pixel_dir(x, y, fx, fy),
                    t_start: px.ray_start[i],
                    t_end: f64::INFINITY,
                    footprint,
                    steps: 0,
                }
            })
        })
        .collect();
    let rays = specs
        .iter()
        .enumerate()
        .map(|(id, &spec)| RayMarch::new(id, spec, &ctx.mp))
        .collect();
    let mut sub_t = vec![f64::INFINITY; specs.len()];
    let (_, done) = run_rays(&ctx.field, rays, &ctx.mp, &ctx.stop, |id, o| {
        if let Outcome::Hit(t) = o {
            sub_t[id] = t;
        }
    });
    if !done {
        return false;
    }
    let hits: Vec<usize> = (0..specs.len()).filter(|&s| sub_t[s].is_finite()).collect();
    let points: Vec<DVec3> = hits
        .iter()
        .map(|&s| specs[s].origin + specs[s].dir * sub_t[s])
        .collect();
    let grads = gradients(&ctx.field, &points);
    let fronts: Vec<bool> = hits
        .iter()
        .zip(&grads)
        .map(|(&s, &g)| is_front(g, specs[s].dir))
        .collect();
    let materials = ctx.lighting.materials(&points, &fronts);
    let pts: Vec<ShadePoint> = hits
        .iter()
        .zip(points)
        .zip(grads)
        .zip(materials)
        .map(|(((&s, p), g), material)| ShadePoint {
            p,
            dir: specs[s].dir,
            w: footprint.at(sub_t[s]),
            n: facing_normal(g, specs[s].dir),
            material,
            front: is_front(g, specs[s].dir),
            slope: g.length(),
        })
        .collect();
    let (shaded, complete) = shade_points(ctx, &pts, true);
    if !complete {
        return false;
    }
    let mut sub = vec![ctx.lighting.background(); specs.len()];
    for (&s, c) in hits.iter().zip(shaded) {
        sub[s] = c;
    }
    for (e, &i) in edges.iter().enumerate() {
        let sum: DVec3 = sub[e * per_pixel..(e + 1) * per_pixel].iter().sum();
        raw[3 * i..3 * i + 3].copy_from_slice(&srgb8(sum / per_pixel as f64));
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_are_silhouettes_and_depth_jumps() {
        let inf = f64::INFINITY;
        let fp = Footprint {
            per_unit: 0.01,
            min: 0.0,
        };
        // 4 x 2: a miss at (0,0), a depth jump between (2,*) and (3,*).
        let hit_t = vec![inf, 5.0, 5.0, 9.0, 5.0, 5.0, 5.01, 9.0];
        let edges = edge_pixels(&hit_t, 4, &fp);
        assert_eq!(edges, vec![0, 1, 2, 3, 4, 6, 7]);
    }
}
