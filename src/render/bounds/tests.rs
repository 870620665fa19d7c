//! Local bounds on compiled surfaces: sound cells and radii, the same images
//! as the global bound (and as exact references), far fewer evaluations.

use crate::compile::{compile_source, Surface};
use crate::eval::{GradEval, PointEval};
use crate::lipschitz::{global_bound, Rng, SearchOptions};
use crate::render::setup::camera::View;
use crate::render::tests::{against_reference, agreement};
use crate::render::testutil::{sphere_reference, torus_axis_reference};
use crate::render::*;
use glam::DVec3;

const TORUS: &str = "bounds [-1.6, -1.6, -1.6] .. [1.6, 1.6, 1.6];
    surface (x^2 + y^2 + z^2 + 1 - 0.16)^2 - 4 * (x^2 + z^2);";
const BARTH: &str = "bounds [-1.6, -1.6, -1.6] .. [1.6, 1.6, 1.6];
    let phi = (1 + sqrt(5)) / 2;
    surface 4 * (phi^2 * x^2 - y^2) * (phi^2 * y^2 - z^2) * (phi^2 * z^2 - x^2)
        - (1 + 2 * phi) * (x^2 + y^2 + z^2 - 1)^2;";
const BLOBS: &str = "bounds [-2, -2, -2] .. [2, 2, 2];
    blobs b { kernel wyvill; blob [-0.6, 0, 0] radius 1; blob [0.5, 0.2, 0.1] radius 0.8;
        blob [0, -0.5, 0.4] radius 0.7; blob [0.1, 0.7, -0.3] radius 0.6; blob [0.9, -0.6, -0.5] radius 0.5; }
    surface 0.3 - b(p);";
const CSG: &str = "bounds [-2, -2, -2] .. [2, 2, 2];
    surface max(min(sphere(p - [-0.5, 0.2, 0], 0.9), box(p - [0.6, -0.3, 0.1], [0.7, 0.5, 0.6])),
        0.35 - hypot(x, y));";
const TANGLE: &str = "bounds [-2.5, -2.5, -2.5] .. [2.5, 2.5, 2.5];
    surface x^4 - 5*x^2 + y^4 - 5*y^2 + z^4 - 5*z^2 + 11.8;";

/// A sheet of Clebsch's cubic over a rational weight, cut by a ball: its
/// cells are loose, so rays grazing its silhouettes crawl.
const CLEBSCH: &str = "bounds [-1.4, -1.4, -1.4] .. [1.4, 1.4, 1.4];
    let c = 81 * (x^3 + y^3 + z^3) - 189 * (x^2*y + x^2*z + y^2*x + y^2*z + z^2*x + z^2*y)
        + 54 * x*y*z + 126 * (x*y + y*z + z*x) - 9 * (x^2 + y^2 + z^2) - 9 * (x + y + z) + 1;
    surface max(abs(c / (1 + 9 * (x^2 + y^2 + z^2))) - 0.6, length(p) - 1.25);";

fn surface(src: &str) -> Surface {
    compile_source(src).expect("compiles")
}

/// The automatic global bound, as `imp render` computes it.
fn global(s: &Surface) -> f64 {
    let opts = SearchOptions {
        tolerance: 1.02,
        max_cells: 20_000,
        ..SearchOptions::default()
    };
    global_bound(&s.tape, s.bounds.lo, s.bounds.hi, opts)
        .value
        .expect("bounded")
}

fn render_with(s: &Surface, scene: &Scene, size: (u32, u32), method: Method, bound: BoundMode) -> RenderOutput {
    render_segments(s, scene, size, method, bound, true)
}

fn render_segments(
    s: &Surface,
    scene: &Scene,
    (w, h): (u32, u32),
    method: Method,
    bound: BoundMode,
    segments: bool,
) -> RenderOutput {
    let mut opts = RenderOptions::new(w, h, global(s));
    opts.method = method;
    opts.bound = bound;
    opts.segments = segments;
    let out = render(&TapeField::new(s), scene, &opts, None).expect("render");
    assert!(out.stats.complete);
    assert_eq!(out.stats.bound, bound);
    out
}

const METHODS: [Method; 2] = [Method::Progressive, Method::Raycast];

/// Fraction of the pixels hit in both renders whose depths agree within half a
/// footprint, or where `local` is deeper and f keeps one sign from the global
/// hit to just before the local one: with a loose global bound, a ray passing
/// close to the surface without crossing it can end as a graze (1e-3 footprints
/// of empty radius), where the local bound lets it pass on to the real crossing.
fn same_depth(s: &Surface, view: &View, local: &RenderOutput, global: &RenderOutput) -> f64 {
    let mut f = PointEval::new(&s.tape);
    let (w, _) = local.image.dimensions();
    let both: Vec<usize> = (0..local.hit.len())
        .filter(|&i| local.hit[i] && global.hit[i])
        .collect();
    let same = both
        .iter()
        .filter(|&&i| {
            let (tl, tg) = (local.depth[i], global.depth[i]);
            let fp = view.pixel_angle() * tg;
            if (tl - tg).abs() <= 0.5 * fp {
                return true;
            }
            let dir = view.pixel_dir(i as u32 % w, i as u32 / w);
            let mut at = |t: f64| f.eval((view.eye + dir * t).to_array());
            let sign = at(tg) > 0.0;
            let steps = (4.0 * (tl - tg) / fp).ceil() as usize;
            tl > tg && (0..=steps).all(|k| (at(tg + (tl - 0.5 * fp - tg) * k as f64 / steps as f64) > 0.0) == sign)
        })
        .count();
    same as f64 / both.len().max(1) as f64
}

#[test]
fn local_and_global_renders_agree_and_local_is_cheaper() {
    let (w, h) = (96, 72);
    for (name, src, algebraic) in [
        ("quartic torus", TORUS, true),
        ("barth sextic", BARTH, true),
        ("tanglecube", TANGLE, true),
        ("blobs", BLOBS, false),
        ("csg", CSG, false),
    ] {
        let s = surface(src);
        let scene = scene_of(&s, w, h);
        let view = View::new(&scene.camera, w, h);
        for method in METHODS {
            let g = render_with(&s, &scene, (w, h), method, BoundMode::Global);
            let l = render_with(&s, &scene, (w, h), method, BoundMode::Local);
            let (frac, worst) = agreement(&l, &g, view.pixel_angle());
            let depth = same_depth(&s, &view, &l, &g);
            let ratio = l.stats.evaluations as f64 / g.stats.evaluations as f64;
            eprintln!(
                "{name} {method}: agreement {frac:.4}, same depth {depth:.4}, worst {worst:.3} footprints, evals/px global {:.1} local {:.1} (ratio {ratio:.3}), build {:.3}s",
                g.stats.evaluations_per_pixel(),
                l.stats.evaluations_per_pixel(),
                l.stats.bound_build_s
            );
            assert!(frac >= 0.995, "{name} {method}: agreement {frac}");
            assert!(depth >= 0.995, "{name} {method}: same depth on {depth}");
            assert!(ratio <= 1.0, "{name} {method}: local costs more ({ratio})");
            if algebraic {
                assert!(ratio < 0.5, "{name} {method}: local/global evaluations {ratio}");
            }
        }
    }
}

#[test]
fn segment_tests_cut_the_crawl_and_change_no_hit() {
    let (w, h) = (128, 96);
    for (name, src) in [("clebsch", CLEBSCH), ("barth sextic", BARTH)] {
        let s = surface(src);
        let scene = scene_of(&s, w, h);
        let view = View::new(&scene.camera, w, h);
        for method in METHODS {
            let off = render_segments(&s, &scene, (w, h), method, BoundMode::Local, false);
            let on = render_segments(&s, &scene, (w, h), method, BoundMode::Local, true);
            let (frac, worst) = agreement(&on, &off, view.pixel_angle());
            let depth = same_depth(&s, &view, &on, &off);
            let ratio = on.stats.evaluations as f64 / off.stats.evaluations as f64;
            eprintln!(
                "{name} {method}: agreement {frac:.4}, same depth {depth:.4}, worst {worst:.3}, evals/px {:.1} -> {:.1}, jets/px {:.3}",
                off.stats.evaluations_per_pixel(),
                on.stats.evaluations_per_pixel(),
                on.stats.segment_jets as f64 / f64::from(w * h)
            );
            assert_eq!(off.stats.segment_jets, 0);
            assert!(on.stats.segment_jets > 0, "{name} {method}: no segment tests");
            assert!(frac >= 0.995 && depth >= 0.995, "{name} {method}: {frac} {depth}");
            assert!(ratio < 0.9, "{name} {method}: evaluations {ratio} of those without");
        }
    }
}

#[test]
fn rays_cross_regions_where_f_is_below_the_resolution_of_t() {
    // Inside the slab |y| < 0.5, f is -c: for c = 1e-20 or 1e-300 the
    // bound's steps |f| / L cannot move a ray at all (t + |f| = t), yet the
    // rays that enter through the box's sides must find where they leave
    // the slab, as they do for c = 1e-3 (a march without the rule capped
    // about a quarter of the rays at c = 1e-20).
    let (w, h) = (128, 96);
    let slab = |c: &str| {
        surface(&format!(
            "bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5];
             surface max(abs(y) - 0.5, 0) - {c};
             camera eye [0.3, 1.2, 4.5] target [0, 0, 0] fov 35;"
        ))
    };
    let reference = slab("1e-3");
    let scene = scene_of(&reference, w, h);
    let view = View::new(&scene.camera, w, h);
    for method in METHODS {
        let want = render_with(&reference, &scene, (w, h), method, BoundMode::Local);
        for c in ["1e-20", "1e-300"] {
            let got = render_with(&slab(c), &scene, (w, h), method, BoundMode::Local);
            let (frac, _) = agreement(&got, &want, view.pixel_angle());
            assert_eq!(got.stats.capped_rays, 0, "{c} {method}");
            assert!(frac >= 0.995, "{c} {method}: {frac}");
            assert!(
                got.stats.evaluations_per_pixel() < 100.0,
                "{c} {method}: {:?}",
                got.stats
            );
        }
    }
}

#[test]
fn a_sheet_thinner_than_a_footprint_hides_what_lies_behind_it() {
    // Walls 0.002 to 0.004 thick, a footprint about 0.015 at 160x120, and a
    // sphere or box a few footprints inside: probes a footprint apart pass
    // the wall, and a ray that found the sign change of what lies behind
    // drew that (hundreds to thousands of wrong pixels of 160x120). The
    // first crossing is the wall's.
    let (w, h) = (160, 120);
    let scene = "camera eye [0.3, 0.2, 3] target [0, 0, 0] fov 40;";
    for (shell, inside) in [
        ("abs(box(p, [0.5, 0.5, 0.5])) - 0.002", "length(p) - 0.47"),
        ("abs(box(p, [0.5, 0.5, 0.5])) - 0.001", "box(p, [0.44, 0.44, 0.44])"),
        ("abs(length(p) - 0.8) - 0.001", "length(p) - 0.76"),
    ] {
        let only = surface(&format!("bounds [-1, -1, -1] .. [1, 1, 1]; surface {shell}; {scene}"));
        let both = surface(&format!(
            "bounds [-1, -1, -1] .. [1, 1, 1]; surface min({shell}, {inside}); {scene}"
        ));
        let scene = scene_of(&only, w, h);
        let footprint = View::new(&scene.camera, w, h).pixel_angle() * 3.5;
        for method in METHODS {
            for bound in [BoundMode::Local, BoundMode::Global] {
                let want = render_with(&only, &scene, (w, h), method, bound);
                let got = render_with(&both, &scene, (w, h), method, bound);
                let behind = want
                    .depth
                    .iter()
                    .zip(&got.depth)
                    .filter(|(a, b)| a.is_finite() && (*b - *a) > footprint)
                    .count();
                assert_eq!(behind, 0, "{shell} around {inside}, {method} {bound:?}");
            }
        }
    }
}

#[test]
fn local_hits_are_within_a_sixteenth_of_a_footprint() {
    // Brackets closed by the slope bounds (no refinement evaluation) must be
    // as exact as refined ones: a gently curved sheet (its cells' slopes
    // are tight, so most brackets close that way) and a sphere, against
    // the first crossing found by dense sampling and bisection.
    let (w, h) = (96, 72);
    for (src, eye) in [
        (
            "bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5]; surface z - 0.2 + 0.15 * (x^2 + y^2) + 0.1 * x * y;",
            DVec3::new(0.2, 0.3, 4.0),
        ),
        (
            "bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5]; surface x^2 + y^2 + z^2 - 1;",
            DVec3::new(0.3, 0.4, 4.0),
        ),
    ] {
        let s = surface(src);
        let camera = Camera::new(eye, DVec3::ZERO, 40.0);
        let view = View::new(&camera, w, h);
        let mut f = PointEval::new(&s.tape);
        for method in METHODS {
            let out = render_with(&s, &Scene::new(camera), (w, h), method, BoundMode::Local);
            let mut checked = 0;
            for i in (0..(w * h) as usize).step_by(7) {
                let dir = view.pixel_dir(i as u32 % w, i as u32 / w);
                let mut at = |t: f64| f.eval((eye + dir * t).to_array());
                // The first sign change at 1/4000 of [2, 6], then bisection.
                let Some(k) = (0..4000).find(|&k| at(2.0 + k as f64 * 1e-3) * at(2.0 + (k + 1) as f64 * 1e-3) <= 0.0)
                else {
                    continue;
                };
                let (mut lo, mut hi) = (2.0 + k as f64 * 1e-3, 2.0 + (k + 1) as f64 * 1e-3);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if at(mid) * at(lo) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let fp = view.pixel_angle() * lo;
                // Skip grazing rays (near silhouettes): |slope| along the ray small.
                let slope = (at(lo + fp) - at(lo - fp)) / (2.0 * fp);
                if !(out.hit[i] && slope.abs() > 0.2) {
                    continue;
                }
                assert!(
                    (out.depth[i] - lo).abs() <= fp / 16.0,
                    "{src} {method}: pixel {i} at {} not {lo}",
                    out.depth[i]
                );
                checked += 1;
            }
            assert!(checked > 150, "{src} {method}: only {checked} pixels checked");
        }
    }
}

#[test]
fn local_renders_are_exact_against_references() {
    // The unit sphere as a polynomial (not a distance: local bounds matter).
    let s = surface("bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5]; surface x^2 + y^2 + z^2 - 1;");
    let camera = Camera::new(DVec3::new(0.3, 0.4, 4.0), DVec3::ZERO, 40.0);
    for method in METHODS {
        let out = render_with(&s, &Scene::new(camera), (96, 72), method, BoundMode::Local);
        let (all, outside) = against_reference(&out, &camera, 4.0, 0.01, |e, d| {
            sphere_reference(e, d, DVec3::ZERO, 1.0)
        });
        eprintln!("polynomial sphere {method}: {all} mismatches");
        assert_eq!(outside, 0, "sphere {method}");
    }
    // The quartic torus seen down its axis.
    let s = surface(TORUS);
    let camera = Camera::new(DVec3::new(0.0, 3.2, 0.0), DVec3::ZERO, 55.0);
    for method in METHODS {
        let out = render_with(&s, &Scene::new(camera), (80, 80), method, BoundMode::Local);
        let (all, outside) = against_reference(&out, &camera, 3.2, 0.01, |e, d| torus_axis_reference(e, d, 1.0, 0.4));
        eprintln!("quartic torus {method}: {all} mismatches");
        assert_eq!(outside, 0, "torus {method}");
    }
}

/// Polynomial and trigonometric terms of random weights, and two steep ramps
/// (above a plane of y, below a plane of x): gradients that vary strongly,
/// and differently along each axis and direction.
fn random_source(a: f64, b: f64, c: f64, d: f64) -> String {
    format!(
        "bounds [-1.5, -1, -2] .. [1, 2, 1.5];
        surface {a} * x^4 + {b} * y^3 * z - {c} * (x - z)^2 + sin({d} * y) * x - 0.3
            + {e} * max(y - {c}, 0) + {e} * max({b} / 2 - x, 0);",
        e = 3.0 * d
    )
}

/// The surface of [`random_source`], its automatic bound and its local
/// bounds on `cells^3` cells.
/// A random field's local bounds on `cells^3` cells, with `refine^3` fine
/// cells where f may vanish.
fn random_case(a: f64, b: f64, c: f64, d: f64, cells: u32, refine: u32) -> (Surface, f64, LocalBounds) {
    let s = surface(&random_source(a, b, c, d));
    let l = global(&s);
    let local = LocalBounds::build(&TapeField::new(&s), l, cells, &|_| refine, &|| false)
        .expect("tape fields have local bounds");
    (s, l, local)
}

/// The surface of a random expression (`vm`: a random `.vm` tape), its
/// automatic bound and its local bounds on `cells^3` cells; `None` where
/// the bound is unbounded or the field has no local bounds.
fn expression_case(source: &str, vm: bool, cells: u32, refine: u32) -> Option<(Surface, f64, LocalBounds)> {
    let s = if vm {
        crate::compile::compile_vm(source).expect("compiles")
    } else {
        surface(&format!("bounds [-1.5, -1, -2] .. [1, 2, 1.5]; surface {source};"))
    };
    let opts = SearchOptions {
        max_cells: 2_000,
        ..SearchOptions::default()
    };
    let l = global_bound(&s.tape, s.bounds.lo, s.bounds.hi, opts).value?;
    let local = LocalBounds::build(&TapeField::new(&s), l, cells, &|_| refine, &|| false)?;
    Some((s, l, local))
}

/// A cone for the empty-distance tests: its front at `p`, its apex `r`
/// before it along `axis`, half-angle `half`.
#[derive(Debug)]
struct ConeSample {
    p: DVec3,
    axis: DVec3,
    r: f64,
    half: f64,
}

impl ConeSample {
    /// The `k`th of a test's cones at `p`: any axis, apex distances and
    /// half-angles (up to 0.6 rad) over three scales each.
    fn random(p: DVec3, k: usize, rng: &mut Rng) -> ConeSample {
        let axis = DVec3::from(rng.point([-1.0; 3], [1.0; 3])).normalize_or(DVec3::X);
        let r = [0.01, 1.0, 10.0][k % 3] * rng.unit();
        let half = [0.02, 0.2, 0.6][(k / 3) % 3] * rng.unit();
        ConeSample { p, axis, r, half }
    }

    /// The `j`th sample of the cone between `r` and `r + free` from its
    /// apex: on the rim, the axis, or between; at the front's cap, the far
    /// end, or between.
    fn point(&self, j: usize, free: f64, rng: &mut Rng) -> DVec3 {
        let apex = self.p - self.axis * self.r;
        let across = self.axis.any_orthonormal_pair();
        let theta = self.half * [1.0, 0.0, rng.unit()][j % 3];
        let phi = std::f64::consts::TAU * rng.unit();
        let dir = self.axis * theta.cos() + (across.0 * phi.cos() + across.1 * phi.sin()) * theta.sin();
        apex + dir * (self.r + free * [0.0, 1.0, rng.unit()][(j / 3) % 3])
    }
}

/// Checks `facts`, the facts of the box `lo..hi`, at 8 points sampled in it.
fn check_facts(
    facts: &CellFacts,
    lo: DVec3,
    hi: DVec3,
    l: f64,
    grads: &mut GradEval,
    rng: &mut Rng,
) -> Result<(), String> {
    // The cap, rounded up to the f32 the grid keeps.
    if facts.k > crate::render::bounds::cell::f32_up(l) {
        return Err(format!("bound {} above the global {l}", facts.k));
    }
    let mut sign = None;
    for _ in 0..8 {
        let p = rng.point(lo.to_array(), hi.to_array());
        let g = grads.eval(p);
        if g.v.is_nan() {
            // f is undefined here: no value, slope or zero to hold.
            continue;
        }
        // The chain rule can give `inf * 0` (acos at 1 of a step): a NaN
        // partial where the slope is 0, which bounds nothing.
        let slopes = g.d.iter().all(|d| d.is_finite());
        if slopes && g.norm() > f64::from(facts.k) {
            return Err(format!("|grad f({p:?})| = {} > {}", g.norm(), facts.k));
        }
        for axis in (0..3).filter(|_| slopes) {
            if !(f64::from(facts.g_lo[axis]) <= g.d[axis] && g.d[axis] <= f64::from(facts.g_hi[axis])) {
                return Err(format!(
                    "partial {axis} = {} outside {}..{}",
                    g.d[axis], facts.g_lo[axis], facts.g_hi[axis]
                ));
            }
        }
        if !facts.may_vanish {
            let positive = g.v > 0.0;
            if g.v == 0.0 || *sign.get_or_insert(positive) != positive {
                return Err(format!("f vanishes or changes sign at {p:?}"));
            }
        }
    }
    Ok(())
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
    /// Every cell's facts hold at points sampled anywhere in the cell: its
    /// bound is at least |grad f|, its enclosures hold each partial, and where
    /// it says f does not vanish f keeps one sign.
    #[test]
    fn cell_facts_hold_at_sampled_points(
        a in 0.1f64..3.0, b in -2.0f64..2.0, c in 0.0f64..2.0, d in 0.5f64..6.0,
        cells in 1u32..10, refine in 1u32..5, seed in 0u64..1000,
    ) {
        let (s, l, local) = random_case(a, b, c, d, cells, refine);
        let mut grads = GradEval::new(&s.tape);
        let mut rng = Rng::new(seed);
        let n = local.cells();
        proptest::prop_assert_eq!(n, cells as usize);
        for i in 0..n * n * n {
            let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
            let (lo, hi) = local.cell_box(x, y, z);
            let r = check_facts(&local.cell(x, y, z), lo, hi, l, &mut grads, &mut rng);
            proptest::prop_assert!(r.is_ok(), "cell {:?}: {}", (x, y, z), r.unwrap_err());
        }
        let nf = n * local.refine();
        let mut fine = 0;
        for i in 0..nf * nf * nf {
            let (x, y, z) = (i % nf, (i / nf) % nf, i / (nf * nf));
            if let Some(facts) = local.fine_cell(x, y, z) {
                let (lo, hi) = local.fine_cell_box(x, y, z);
                let r = check_facts(&facts, lo, hi, l, &mut grads, &mut rng);
                proptest::prop_assert!(r.is_ok(), "fine cell {:?}: {}", (x, y, z), r.unwrap_err());
                fine += 1;
            }
        }
        let m = local.refine();
        proptest::prop_assert_eq!(fine, local.refined_cells() * m * m * m);
    }

    /// The same of the cells of random expressions of every op of the
    /// language and of random `.vm` tapes, wherever their automatic bound
    /// is finite.
    #[test]
    fn cell_facts_of_random_expressions_hold(
        e in crate::eval::suite::expr(), text in crate::eval::suite::vm_tape(), vm in proptest::bool::ANY,
        cells in 1u32..6, refine in 1u32..3, seed in 0u64..1000,
    ) {
        let source = if vm { &text } else { &e };
        let Some((s, l, local)) = expression_case(source, vm, cells, refine) else {
            return Ok(());
        };
        let mut grads = GradEval::new(&s.tape);
        let mut rng = Rng::new(seed);
        let n = local.cells();
        for i in 0..n * n * n {
            let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
            let (lo, hi) = local.cell_box(x, y, z);
            let r = check_facts(&local.cell(x, y, z), lo, hi, l, &mut grads, &mut rng);
            proptest::prop_assert!(r.is_ok(), "cell {:?} of {}: {}", (x, y, z), source, r.unwrap_err());
        }
        let nf = n * local.refine();
        for i in 0..nf * nf * nf {
            let (x, y, z) = (i % nf, (i / nf) % nf, i / (nf * nf));
            if let Some(facts) = local.fine_cell(x, y, z) {
                let (lo, hi) = local.fine_cell_box(x, y, z);
                let r = check_facts(&facts, lo, hi, l, &mut grads, &mut rng);
                proptest::prop_assert!(r.is_ok(), "fine cell {:?}: {}", (x, y, z), r.unwrap_err());
            }
        }
    }

    /// The empty radius about a point, the empty distance along a ray and
    /// a cone's empty distance hold no sign change of f, for random
    /// expressions and `.vm` tapes (points where f is undefined have no
    /// sign; the family's tests below check more of each).
    #[test]
    fn empty_distances_of_random_expressions_hold(
        e in crate::eval::suite::expr(), text in crate::eval::suite::vm_tape(), vm in proptest::bool::ANY,
        cells in 1u32..12, refine in 1u32..3, seed in 0u64..1000,
    ) {
        let source = if vm { &text } else { &e };
        let Some((s, _, local)) = expression_case(source, vm, cells, refine) else {
            return Ok(());
        };
        // Same sign, by signs (a product of two tiny values underflows to 0).
        let same = |a: f64, b: f64| a.is_nan() || (a != 0.0 && (a > 0.0) == (b > 0.0));
        let (lo, hi) = (DVec3::from(s.bounds.lo), DVec3::from(s.bounds.hi));
        let mut f = PointEval::new(&s.tape);
        let mut rng = Rng::new(seed);
        for k in 0..20 {
            let p = DVec3::from(rng.point(s.bounds.lo, s.bounds.hi));
            let fp = f.eval(p.to_array());
            if !fp.is_finite() || fp == 0.0 {
                continue;
            }
            let r = local.empty_radius(p, fp.abs());
            for _ in 0..30 {
                let v = DVec3::from(rng.point([-1.0; 3], [1.0; 3]));
                let q = (p + v.normalize_or_zero() * r * rng.unit().cbrt()).clamp(lo, hi);
                let fq = f.eval(q.to_array());
                proptest::prop_assert!(same(fq, fp), "{}: f({:?}) = {} vs f({:?}) = {}, r {}", source, q, fq, p, fp, r);
            }
            let dir = DVec3::from(rng.point([-1.0; 3], [1.0; 3])).normalize_or_zero();
            let free = local.ray_free(p, dir, fp);
            for k in 0..=200 {
                let q = p + dir * free * (k as f64 / 200.0);
                if q.cmplt(lo).any() || q.cmpgt(hi).any() {
                    break;
                }
                let fq = f.eval(q.to_array());
                proptest::prop_assert!(same(fq, fp), "{}: f({:?}) = {} vs f({:?}) = {}, dir {:?}, free {}", source, q, fq, p, fp, dir, free);
            }
            let cone = ConeSample::random(p, k, &mut rng);
            let free = local.cone_free(p, cone.axis, cone.r, cone.half.sin_cos(), fp);
            for j in (0..=90).filter(|_| free > 0.0) {
                let q = cone.point(j, free, &mut rng);
                if q.cmplt(lo).any() || q.cmpgt(hi).any() {
                    continue;
                }
                let fq = f.eval(q.to_array());
                proptest::prop_assert!(same(fq, fp), "{}: f({:?}) = {} vs f({:?}) = {}, cone {:?}, free {}", source, q, fq, p, fp, cone, free);
            }
        }
    }

    /// The empty radius `r` about any point `p` holds no sign change of f
    /// (sampled through the ball within the box), and is never below the
    /// global radius.
    #[test]
    fn empty_radii_hold_no_surface(
        a in 0.1f64..3.0, b in -2.0f64..2.0, c in 0.0f64..2.0, d in 0.5f64..6.0,
        cells in 1u32..40, refine in 1u32..5, seed in 0u64..1000,
    ) {
        let (s, l, local) = random_case(a, b, c, d, cells, refine);
        let (lo, hi) = (DVec3::from(s.bounds.lo), DVec3::from(s.bounds.hi));
        let mut f = PointEval::new(&s.tape);
        let mut rng = Rng::new(seed);
        for _ in 0..40 {
            let p = DVec3::from(rng.point(s.bounds.lo, s.bounds.hi));
            let fp = f.eval(p.to_array());
            let r = local.empty_radius(p, fp.abs());
            proptest::prop_assert!(r >= fp.abs() / l * (1.0 - 1e-12), "below the global radius");
            for _ in 0..50 {
                let v = DVec3::from(rng.point([-1.0; 3], [1.0; 3]));
                let q = (p + v.normalize_or_zero() * r * rng.unit().cbrt()).clamp(lo, hi);
                let fq = f.eval(q.to_array());
                proptest::prop_assert!(fq * fp > 0.0, "f({:?}) = {} vs f({:?}) = {}, r {}", q, fq, p, fp, r);
            }
        }
    }

    /// The empty distance `s` from any point `p` along any direction holds no
    /// sign change of f on the segment (sampled densely up to the box's
    /// wall), and is never below the global radius.
    #[test]
    fn ray_free_distances_hold_no_surface(
        a in 0.1f64..3.0, b in -2.0f64..2.0, c in 0.0f64..2.0, d in 0.5f64..6.0,
        cells in 1u32..40, refine in 1u32..5, seed in 0u64..1000,
    ) {
        let (s, l, local) = random_case(a, b, c, d, cells, refine);
        let (lo, hi) = (DVec3::from(s.bounds.lo), DVec3::from(s.bounds.hi));
        let mut f = PointEval::new(&s.tape);
        let mut rng = Rng::new(seed);
        let mut longer = 0;
        for _ in 0..40 {
            let p = DVec3::from(rng.point(s.bounds.lo, s.bounds.hi));
            let dir = DVec3::from(rng.point([-1.0; 3], [1.0; 3])).normalize_or_zero();
            let fp = f.eval(p.to_array());
            let free = local.ray_free(p, dir, fp);
            proptest::prop_assert!(free >= fp.abs() / l * (1.0 - 1e-12), "below the global radius");
            longer += usize::from(free > local.empty_radius(p, fp.abs()) * 1.01);
            for k in 0..=400 {
                let q = p + dir * free * (k as f64 / 400.0);
                if q.cmplt(lo).any() || q.cmpgt(hi).any() {
                    break;
                }
                let fq = f.eval(q.to_array());
                proptest::prop_assert!(fq * fp > 0.0, "f({:?}) = {} vs f({:?}) = {}, dir {:?}, free {}", q, fq, p, fp, dir, free);
            }
        }
        // Slopes along a ray must sometimes beat the ball, or the test shows nothing of them.
        proptest::prop_assert!(longer > 0, "no ray went further than its ball");
    }

    /// The empty distance of a cone (any apex distance `r`, any half-angle up
    /// to 0.6 rad, any axis) holds no sign change of f at points sampled all
    /// over it between `r` and `r + s` from the apex (its front's cap, its
    /// rim, its inside), where they lie in the box; with half-angle 0 it is
    /// a ray's; and sometimes it goes further than the ball about the front.
    #[test]
    fn cone_free_distances_hold_no_surface(
        a in 0.1f64..3.0, b in -2.0f64..2.0, c in 0.0f64..2.0, d in 0.5f64..6.0,
        cells in 1u32..40, refine in 1u32..5, seed in 0u64..1000,
    ) {
        let (s, _, local) = random_case(a, b, c, d, cells, refine);
        let (lo, hi) = (DVec3::from(s.bounds.lo), DVec3::from(s.bounds.hi));
        let mut f = PointEval::new(&s.tape);
        let mut rng = Rng::new(seed);
        let mut longer = 0;
        for k in 0..40 {
            let p = DVec3::from(rng.point(s.bounds.lo, s.bounds.hi));
            let cone = ConeSample::random(p, k, &mut rng);
            let fp = f.eval(p.to_array());
            let ray = local.ray_free(p, cone.axis, fp);
            let along = local.cone_free(p, cone.axis, 0.0, (0.0, 1.0), fp);
            proptest::prop_assert!((along - ray).abs() <= 1e-9 * ray.max(1.0), "a cone of angle 0 is a ray: {along} vs {ray}");
            let free = local.cone_free(p, cone.axis, cone.r, cone.half.sin_cos(), fp);
            longer += usize::from(free > local.empty_radius(p, fp.abs()) * 1.01);
            if free == 0.0 {
                // Nothing claimed, not even of the front's cap.
                continue;
            }
            for j in 0..=300 {
                let q = cone.point(j, free, &mut rng);
                if q.cmplt(lo).any() || q.cmpgt(hi).any() {
                    continue;
                }
                let fq = f.eval(q.to_array());
                proptest::prop_assert!(fq * fp > 0.0, "f({:?}) = {} vs f({:?}) = {}, cone {:?}, free {}", q, fq, p, fp, cone, free);
            }
        }
        // Slopes along the axis must sometimes beat the ball, or the test shows nothing of them.
        proptest::prop_assert!(longer > 0, "no cone went further than its ball");
    }

    /// The slope bounds along a segment hold the slope of f along it at
    /// sampled points (by the gradient), for segments within a cell, across
    /// a few cells and across many.
    #[test]
    fn slopes_along_segments_hold_the_sampled_slopes(
        a in 0.1f64..3.0, b in -2.0f64..2.0, c in 0.0f64..2.0, d in 0.5f64..6.0,
        cells in 1u32..40, refine in 1u32..5, seed in 0u64..1000,
    ) {
        let (s, _, local) = random_case(a, b, c, d, cells, refine);
        let (lo, hi) = (DVec3::from(s.bounds.lo), DVec3::from(s.bounds.hi));
        let mut grads = GradEval::new(&s.tape);
        let mut rng = Rng::new(seed);
        let mut narrower = 0;
        for k in 0..60 {
            let p = DVec3::from(rng.point(s.bounds.lo, s.bounds.hi));
            let dir = DVec3::from(rng.point([-1.0; 3], [1.0; 3])).normalize_or_zero();
            let len = [0.2, 1.5, 20.0][k % 3] * local.cell_size().min_element() * rng.unit();
            let q = (p + dir * len).clamp(lo, hi);
            let (s_lo, s_hi) = local.slope_along(p, q, dir);
            let l = local.cell_bound(p).max(1e-300);
            narrower += usize::from(s_hi - s_lo < 1.9 * l);
            for j in 0..=20 {
                let x = p + (q - p) * (j as f64 / 20.0);
                let g = grads.eval(x.to_array());
                let slope = dir.dot(DVec3::from(g.d));
                let slack = 1e-9 * (1.0 + slope.abs());
                proptest::prop_assert!(
                    slope >= s_lo - slack && slope <= s_hi + slack,
                    "slope {} at {:?} outside [{}, {}] for {:?} -> {:?}", slope, x, s_lo, s_hi, p, q
                );
            }
        }
        proptest::prop_assert!(narrower > 0, "no slope bound was narrower than the cell's |grad f|");
    }
}

#[test]
fn the_memory_estimate_counts_every_neighbourhood_of_the_grid() {
    let s = surface("bounds [-2, -2, -2] .. [2, 2, 2]; surface x^2 + y^2 + z^2 - 1;");
    for n in [1u32, 2, 3, 5, 8, 9, 17, 32] {
        let local = LocalBounds::build(&TapeField::new(&s), global(&s), n, &|_| 1, &|| false).expect("local bounds");
        let facts = std::mem::size_of::<CellFacts>() as u64;
        let count = u64::from(n).pow(3);
        assert_eq!(
            LocalBounds::build_bytes(n),
            count * ((local.levels() as u64 + 3) * facts + 1),
            "{n}"
        );
    }
    // The documented maximum takes about 7 GB (see --local-cells).
    assert!((6.5e9..7.5e9).contains(&(LocalBounds::build_bytes(256) as f64)));
}

#[test]
fn cells_away_from_the_surface_are_one_signed() {
    let s = surface("bounds [-2, -2, -2] .. [2, 2, 2]; surface x^2 + y^2 + z^2 - 1;");
    let local = LocalBounds::build(&TapeField::new(&s), global(&s), 8, &|_| 1, &|| false).expect("local bounds");
    // The corner cell [-2, -1.5]^3 is outside the unit sphere, [-0.5, 0]^3
    // inside it, and [0.5, 1] x [-0.5, 0]^2 meets it.
    assert!(!local.cell(0, 0, 0).may_vanish);
    assert!(!local.cell(3, 3, 3).may_vanish);
    assert!(local.cell(5, 3, 3).may_vanish);
    // Far from the sphere the ball is as wide as the whole one-signed region allows.
    let p = DVec3::splat(-1.9);
    let r = local.empty_radius(p, 3.0 * 1.9 * 1.9 - 1.0);
    assert!(r > 0.5, "{r}");
}

#[test]
fn grids_are_sized_by_the_cost_of_a_cell_and_the_image() {
    let cheap = surface(TORUS);
    let noisy = surface("bounds [-2, -2, -2] .. [2, 2, 2]; surface length(p) - 1 + 0.1 * noise(3 * p);");
    let (cheap, noisy) = (TapeField::new(&cheap), TapeField::new(&noisy));
    assert!(noisy.local_cost() > 10.0 * cheap.local_cost());
    let pixels = 512 * 384;
    let n = crate::render::bounds::plan::plan(&cheap, DEFAULT_CELLS, pixels, || 1e3).cells;
    assert_eq!(n, DEFAULT_CELLS);
    let m = crate::render::bounds::plan::plan(&noisy, DEFAULT_CELLS, pixels, || 1e3).cells;
    assert!((4..DEFAULT_CELLS).contains(&m), "{m}");
    // Fewer pixels, fewer cells; never below 4 nor above the maximum asked.
    assert!(crate::render::bounds::plan::plan(&cheap, DEFAULT_CELLS, 64 * 48, || 1e3).cells < n);
    assert_eq!(
        crate::render::bounds::plan::plan(&noisy, DEFAULT_CELLS, 1, || 1e3).cells,
        4
    );
    assert_eq!(
        crate::render::bounds::plan::plan(&cheap, 8, usize::MAX / 2, || 1e3).cells,
        8
    );
}

/// A cone in a cell where f is constant, heading along the cell's long
/// side past a wall just beside it, beyond which f falls steeply to 0: its
/// empty distance ends where its widening rim reaches the wall, not at the
/// cell's far end.
#[test]
fn a_widening_cone_stops_at_the_wall_beside_it() {
    let s = surface("bounds [-4, -1, -1] .. [4, 1, 1]; surface 1 - 50 * max(y - 0.5, 0);");
    let local = LocalBounds::build(&TapeField::new(&s), 50.0, 4, &|_| 1, &|| false).expect("local bounds");
    assert!(!local.cell(0, 2, 2).may_vanish, "f is 1 all over the cell");
    let (p, a, r) = (DVec3::new(-3.9, 0.45, 0.25), 0.1f64, 0.1);
    let free = local.cone_free(p, DVec3::X, r, a.sin_cos(), 1.0);
    assert!(free > 0.3, "{free}: the ball about p reaches only the wall, 0.05 away");
    // The rim's highest point at the end stays below the wall at y = 0.5.
    let apex = p - DVec3::X * r;
    let top = apex + DVec3::new(a.cos(), a.sin(), 0.0) * (r + free);
    assert!(top.y <= 0.5 + 1e-9, "{top:?} beyond the wall ({free})");
}

/// A blob set's cells cost less as they shrink (each meets fewer blobs), so
/// many small blobs get a finer grid than their cost near one box alone
/// would afford; a few wide blobs meet every cell whatever its size.
#[test]
fn blob_grids_are_costed_by_the_blobs_their_cells_meet() {
    let beads: String = (0..400)
        .map(|i| {
            let t = f64::from(i) * std::f64::consts::TAU / 400.0;
            format!("blob [{:.4}, 0, {:.4}] radius 0.08;", 1.2 * t.cos(), 1.2 * t.sin())
        })
        .collect();
    let small = surface(&format!(
        "bounds [-1.5, -0.5, -1.5] .. [1.5, 0.5, 1.5]; blobs b {{ kernel wyvill; {beads} }} surface 0.3 - b(p);"
    ));
    let wide = surface(
        "bounds [-1, -1, -1] .. [1, 1, 1];
         blobs b { kernel blinn; blob [-0.3, 0, 0] radius 1; blob [0.3, 0, 0] radius 1; } surface 0.3 - b(p);",
    );
    let (small, wide) = (TapeField::new(&small), TapeField::new(&wide));
    let per_cell = |f: &TapeField, n: u32| f.grid_cost(n) / f64::from(n).powi(3);
    // Small blobs: cheaper cells as they shrink, and cheaper than near the blobs.
    assert!(
        per_cell(&small, 32) < per_cell(&small, 16),
        "{} vs {}",
        per_cell(&small, 32),
        per_cell(&small, 16)
    );
    assert!(per_cell(&small, 16) < small.local_cost());
    // Wide ones: every cell meets both, whatever its size.
    assert!((per_cell(&wide, 32) - per_cell(&wide, 8)).abs() < 1e-9 * per_cell(&wide, 8));
    // A field without blobs costs its cells alike.
    let torus = surface(TORUS);
    let torus = TapeField::new(&torus);
    assert_eq!(torus.grid_cost(16), 4096.0 * torus.local_cost());
}

#[test]
fn fine_cells_go_where_the_grid_is_loose_and_the_budget_allows() {
    use crate::render::bounds::plan::{affordable_refine, Plan};
    let plan = |budget: f64| Plan { cells: 10, budget };
    let active = |looseness: f64| Active { count: 100, looseness };
    // The grid costs 1 000 units; each refinement 100 m^3 more.
    let rich = 1e3 + 100.0 * 64.0;
    assert_eq!(affordable_refine(&plan(rich), 1.0, &active(2.5)), 4);
    assert_eq!(affordable_refine(&plan(rich - 1.0), 1.0, &active(2.5)), 2);
    assert_eq!(affordable_refine(&plan(1e3 + 799.0), 1.0, &active(2.5)), 1);
    assert_eq!(affordable_refine(&plan(rich), 1.0, &active(f64::INFINITY)), 4);
    // Cells already about as tight as |grad f|: none.
    assert_eq!(affordable_refine(&plan(rich), 1.0, &active(1.4)), 1);
}

#[test]
fn looseness_of_the_cells_tells_flat_fields_from_tight_ones() {
    let active = |src: &str| {
        let s = surface(src);
        let seen = std::cell::Cell::new(None);
        LocalBounds::build(
            &TapeField::new(&s),
            global(&s),
            16,
            &|a| {
                seen.set(Some(*a));
                1
            },
            &|| false,
        );
        seen.get().expect("the choice is asked")
    };
    let sphere = active("bounds [-2, -2, -2] .. [2, 2, 2]; surface length(p) - 1;");
    assert!(
        sphere.count > 0 && (1.0..1.01).contains(&sphere.looseness),
        "{sphere:?}"
    );
    // f = g^3 vanishes to third order: flat where the rays end, so cells
    // bound its gradient far above its value there.
    let cubed = active("bounds [-2, -2, -2] .. [2, 2, 2]; surface (x^2 + y^2 + z^2 - 1)^3;");
    assert!(cubed.looseness > 3.0, "{cubed:?}");
    // Small blobs far apart: f is flat between them (|grad f| = 0 at most
    // cell centres there) but far from 0, where steps are long anyway: those
    // cells weigh by |f| / r, not as infinitely loose.
    let sparse = active(
        "bounds [-2, -2, -2] .. [2, 2, 2];
        blobs b { kernel wyvill; blob [-1, -1, 0] radius 0.4; blob [1, -1, 0.5] radius 0.4;
            blob [0, 1, -1] radius 0.4; blob [1, 1, 1] radius 0.4; blob [-1, 0.5, 1] radius 0.4; }
        surface 0.3 - b(p);",
    );
    assert!(sparse.count > 0 && sparse.looseness.is_finite(), "{sparse:?}");
}

#[test]
fn looseness_tells_distances_from_polynomials() {
    let loose = |src: &str| {
        let s = surface(src);
        crate::render::bounds::plan::looseness(&TapeField::new(&s), global(&s))
    };
    let distance = loose("bounds [-2, -2, -2] .. [2, 2, 2]; surface length(p) - 1;");
    assert!((1.0..1.1).contains(&distance), "{distance}");
    let quartic = loose(TORUS);
    assert!(quartic > 3.0, "{quartic}");
    let empty = loose("bounds [-2, -2, -2] .. [2, 2, 2]; surface length(p) + 1;");
    assert_eq!(empty, f64::INFINITY);
}

#[test]
fn auto_takes_local_bounds_only_where_the_global_one_is_loose() {
    let scene = Scene::new(Camera::new(DVec3::new(0.0, 1.0, 4.0), DVec3::ZERO, 40.0));
    for (src, want) in [
        (
            "bounds [-2, -2, -2] .. [2, 2, 2]; surface length(p) - 1;",
            BoundMode::Global,
        ),
        (TORUS, BoundMode::Local),
    ] {
        let s = surface(src);
        let mut opts = RenderOptions::new(32, 24, global(&s));
        opts.bound = BoundMode::Auto;
        let out = render(&TapeField::new(&s), &scene, &opts, None).unwrap();
        assert_eq!(out.stats.bound, want, "{src}");
    }
}

#[test]
fn fields_without_local_bounds_render_with_the_global_one() {
    let field = crate::render::testutil::sdf_sphere(DVec3::ZERO, 1.0);
    assert!(LocalBounds::build(&field, 1.0, 8, &|_| 4, &|| false).is_none());
    let scene = Scene::new(Camera::new(DVec3::new(0.0, 0.0, 4.0), DVec3::ZERO, 40.0));
    let out = render(&field, &scene, &RenderOptions::new(16, 12, 1.0), None).unwrap();
    assert_eq!(out.stats.bound, BoundMode::Global);
}

#[test]
fn a_cancelled_build_gives_no_grid_or_no_fine_cells() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let s = surface(TORUS);
    let (field, l) = (TapeField::new(&s), global(&s));
    assert!(LocalBounds::build(&field, l, 8, &|_| 4, &|| true).is_none());
    // 8^3 cells are 8 chunks of 64: cancelled after them, while the fine cells are built.
    let calls = AtomicUsize::new(0);
    let after_grid = || calls.fetch_add(1, Ordering::Relaxed) >= 8;
    let local = LocalBounds::build(&field, l, 8, &|_| 4, &after_grid).expect("the grid was built");
    assert_eq!((local.refine(), local.refined_cells()), (1, 0));
    let whole = LocalBounds::build(&field, l, 8, &|_| 4, &|| false).expect("local bounds");
    assert!(whole.refined_cells() > 0);
}

#[test]
fn a_render_reports_its_build_progress_up_to_built() {
    let s = surface(CLEBSCH);
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut opts = RenderOptions::new(32, 24, global(&s));
    opts.local_cells = Some(24);
    opts.local_refine = Some(1);
    let log = seen.clone();
    opts.build_progress = Some(BuildProgress(std::sync::Arc::new(move |share| {
        log.lock().unwrap().push(share)
    })));
    let out = render(&TapeField::new(&s), &scene_of(&s, 32, 24), &opts, None).expect("renders");
    assert_eq!(out.stats.local_cells, 24);
    let seen = seen.lock().unwrap();
    // 24^3 cells in chunks of at most 64: many reports, then the end.
    assert!(seen.len() > 100, "{} reports", seen.len());
    assert_eq!(seen.last(), Some(&1.0), "the last report says built");
    let cells = &seen[..seen.len() - 1];
    assert!(
        cells.iter().all(|&x| x > 0.0 && x <= 0.9),
        "the cells' share runs to 0.9"
    );
    assert!(cells.contains(&0.9), "every cell counted");
}

#[test]
fn the_build_order_visits_every_cell_once_brick_by_brick() {
    for n in [1, 3, 4, 7, 16] {
        let order = crate::render::bounds::local::brick_order(n);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..n * n * n).collect::<Vec<_>>(), "n = {n}");
        // With whole bricks, each run of 64 is a 4^3 block.
        if n % 4 == 0 {
            for run in order.chunks(64) {
                let at = |i: usize| [i % n, (i / n) % n, i / (n * n)];
                let lo = at(run[0]);
                assert!(
                    run.iter().all(|&i| (0..3).all(|a| at(i)[a] / 4 == lo[a] / 4)),
                    "n = {n}"
                );
            }
        }
    }
}

/// A tape field that offers no pruning (and so no pruned jets).
struct Unpruned<'a>(TapeField<'a>);

impl Field for Unpruned<'_> {
    fn bounds(&self) -> (DVec3, DVec3) {
        self.0.bounds()
    }
    fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        self.0.eval_batch(xs, ys, zs, out);
    }
    fn eval_grad(&self, p: DVec3) -> (f64, DVec3) {
        self.0.eval_grad(p)
    }
    fn local_jets(&self, boxes: &[[DVec3; 2]], out: &mut [crate::lipschitz::Jet]) -> bool {
        self.0.local_jets(boxes, out)
    }
}

#[test]
fn cells_built_on_pruned_tapes_hold_and_are_no_looser() {
    // Boxes, balls and holes, well over the pruning threshold of 64 ops.
    let parts: Vec<String> = (0..24)
        .map(|i| {
            let a = f64::from(i) * 0.9;
            let c = format!(
                "[{:.3}, {:.3}, {:.3}]",
                1.2 * a.cos(),
                0.8 * (0.5 * a).sin(),
                1.2 * a.sin()
            );
            match i % 3 {
                0 => format!("box(p - {c}, [0.3, 0.2, 0.25])"),
                1 => format!("length(p - {c}) - 0.35"),
                _ => format!("max(box(p - {c}, [0.3, 0.3, 0.3]), 0.15 - length(p - {c}))"),
            }
        })
        .collect();
    let src = format!("bounds [-2, -2, -2] .. [2, 2, 2]; surface min({});", parts.join(", "));
    let s = surface(&src);
    assert!(s.tape.len() >= 64, "{} ops", s.tape.len());
    let l = global(&s);
    let field = TapeField::new(&s);
    let counting = CountingField::new(&field);
    let pruned = LocalBounds::build(&counting, l, 12, &|_| 1, &|| false).expect("local bounds");
    assert!(counting.prunes() >= 27, "a prune per brick: {}", counting.prunes());
    let plain = LocalBounds::build(&Unpruned(TapeField::new(&s)), l, 12, &|_| 1, &|| false).expect("local bounds");
    let (mut grads, mut rng) = (GradEval::new(&s.tape), Rng::new(7));
    let n = pruned.cells();
    for i in 0..n * n * n {
        let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
        let (lo, hi) = pruned.cell_box(x, y, z);
        let (a, b) = (pruned.cell(x, y, z), plain.cell(x, y, z));
        let r = check_facts(&a, lo, hi, l, &mut grads, &mut rng);
        assert!(r.is_ok(), "cell {:?}: {}", (x, y, z), r.unwrap_err());
        assert!(
            a.k <= b.k && (!a.may_vanish || b.may_vanish),
            "cell {:?}: {a:?} looser than {b:?}",
            (x, y, z)
        );
        for axis in 0..3 {
            assert!(
                a.g_lo[axis] >= b.g_lo[axis] && a.g_hi[axis] <= b.g_hi[axis],
                "cell {:?}: {a:?} against {b:?}",
                (x, y, z)
            );
        }
    }
}
