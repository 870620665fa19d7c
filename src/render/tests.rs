//! Cross-module tests of both tracers against exact references.

use super::*;
use crate::render::setup::camera::View;
use crate::render::testutil::*;
use glam::DVec3;

fn options(width: u32, height: u32, lipschitz: f64, method: Method) -> RenderOptions {
    let mut o = RenderOptions::new(width, height, lipschitz);
    o.method = method;
    o
}

fn run(field: &FnField, scene: &Scene, opts: &RenderOptions) -> RenderOutput {
    render(field, scene, opts, None).expect("render")
}

/// Makes a fresh test field (each render counts its own evaluations).
type Make = fn() -> FnField;

const METHODS: [Method; 2] = [Method::Progressive, Method::Raycast];

/// Compares a render's hit mask with an analytic reference `(hit, margin)` per
/// pixel-centre ray. Returns (mismatches, mismatches farther than `band`
/// footprints from tangency); the footprint is taken at distance `scale` from the eye.
pub(super) fn against_reference(
    out: &RenderOutput,
    camera: &Camera,
    scale: f64,
    band: f64,
    reference: impl Fn(DVec3, DVec3) -> (bool, f64),
) -> (usize, usize) {
    let (w, h) = out.image.dimensions();
    let view = View::new(camera, w, h);
    let footprint = view.pixel_angle() * scale;
    let (mut all, mut outside) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let (hit, margin) = reference(camera.eye, view.pixel_dir(x, y));
            if hit != out.hit[(y * w + x) as usize] {
                all += 1;
                if margin > band * footprint {
                    outside += 1;
                    eprintln!(
                        "pixel ({x},{y}) reference {hit} margin {:.3e} footprints",
                        margin / footprint
                    );
                }
            }
        }
    }
    (all, outside)
}

#[test]
fn sphere_is_exact_to_the_pixel_for_both_methods_and_loose_bounds() {
    let (c, r) = (DVec3::new(0.1, -0.05, 0.0), 0.9);
    let camera = Camera::new(DVec3::new(0.3, 0.4, 4.0), DVec3::ZERO, 40.0);
    let mut scene = Scene::new(camera);
    scene.lights.clear();
    for l in [1.0, 3.0] {
        for method in METHODS {
            let field = sdf_sphere(c, r);
            let out = run(&field, &scene, &options(96, 72, l, method));
            let dist = camera.eye.distance(c);
            let (all, outside) = against_reference(&out, &camera, dist, 0.01, |e, d| sphere_reference(e, d, c, r));
            let covered = out.hit.iter().filter(|&&h| h).count();
            eprintln!(
                "sphere L={l} {method}: {covered} hit pixels, {all} mismatches, evals/px {:.2}",
                out.stats.evaluations_per_pixel()
            );
            assert_eq!(outside, 0, "L={l} {method}");
            assert!(out.stats.complete);
        }
    }
}

#[test]
fn a_scene_scaled_down_renders_the_same_sphere() {
    // The same scene at sizes 1 to 1e-30: footprints scale with it (with
    // a floor of 1e-9 units a 1e-11 scene was drawn blocky and swollen,
    // 3 712 hit pixels of 160x120 instead of 3 420).
    for s in [1.0, 1e-11, 1e-30] {
        let (c, r) = (DVec3::new(0.1, -0.05, 0.0) * s, 0.9 * s);
        let camera = Camera::new(DVec3::new(0.3, 0.4, 4.0) * s, DVec3::ZERO, 40.0);
        let scene = Scene::new(camera);
        for method in METHODS {
            let field = FnField::new(
                move |p| p.distance(c) - r,
                DVec3::splat(-2.0 * s),
                DVec3::splat(2.0 * s),
            );
            let out = run(&field, &scene, &options(96, 72, 1.0, method));
            let (all, outside) = against_reference(&out, &camera, camera.eye.distance(c), 0.01, |e, d| {
                sphere_reference(e, d, c, r)
            });
            assert_eq!(outside, 0, "scale {s} {method}: {all} mismatches");
        }
    }
}

#[test]
fn torus_along_its_axis_is_exact_to_the_pixel() {
    let (big, small) = (1.0, 0.35);
    // Looking straight down the y axis: also exercises the degenerate up vector.
    let camera = Camera::new(DVec3::new(0.0, 3.2, 0.0), DVec3::ZERO, 55.0);
    let scene = Scene::new(camera);
    for l in [1.0, 3.0] {
        for method in METHODS {
            let field = sdf_torus_y(big, small);
            let out = run(&field, &scene, &options(80, 80, l, method));
            let (all, outside) =
                against_reference(&out, &camera, 3.2, 0.01, |e, d| torus_axis_reference(e, d, big, small));
            let covered = out.hit.iter().filter(|&&h| h).count();
            eprintln!(
                "torus L={l} {method}: {covered} hit pixels, {all} mismatches, evals/px {:.2}",
                out.stats.evaluations_per_pixel()
            );
            assert_eq!(outside, 0, "L={l} {method}");
        }
    }
}

/// Fraction of pixels off silhouettes (3x3 neighbourhood uniform in `b`) where
/// the two hit masks agree, and the largest depth difference in footprints.
pub(super) fn agreement(a: &RenderOutput, b: &RenderOutput, per_unit: f64) -> (f64, f64) {
    let (w, h) = a.image.dimensions();
    let (w, h) = (w as i64, h as i64);
    let at = |x: i64, y: i64| (y * w + x) as usize;
    let (mut n, mut agree, mut worst) = (0usize, 0usize, 0.0f64);
    for y in 0..h {
        for x in 0..w {
            let i = at(x, y);
            let uniform = (-1..=1).all(|dy| {
                (-1..=1).all(|dx| {
                    let (nx, ny) = (x + dx, y + dy);
                    nx < 0 || ny < 0 || nx >= w || ny >= h || b.hit[at(nx, ny)] == b.hit[i]
                })
            });
            if !uniform {
                continue;
            }
            n += 1;
            if a.hit[i] == b.hit[i] {
                agree += 1;
                if a.hit[i] {
                    let fp = per_unit * b.depth[i];
                    worst = worst.max((a.depth[i] - b.depth[i]).abs() / fp);
                }
            }
        }
    }
    (agree as f64 / n.max(1) as f64, worst)
}

#[test]
fn progressive_agrees_with_raycast_on_non_distance_fields() {
    let fields: [(&str, Make); 4] = [
        ("quartic torus", || quartic_torus(1.0, 0.4)),
        ("tanglecube", tanglecube),
        ("gaussian blobs", gaussian_blobs),
        ("csg", csg),
    ];
    for (name, make) in fields {
        let field = make();
        let (lo, hi) = field.bounds();
        let scene = Scene::framing(lo, hi, 96, 72);
        let l = field.lipschitz;
        let prog = run(&field, &scene, &options(96, 72, l, Method::Progressive));
        let ray = run(&make(), &scene, &options(96, 72, l, Method::Raycast));
        let view = View::new(&scene.camera, 96, 72);
        let (frac, worst) = agreement(&prog, &ray, view.pixel_angle());
        let cov = |o: &RenderOutput| o.hit.iter().filter(|&&h| h).count() as f64 / o.hit.len() as f64;
        eprintln!(
            "{name}: L={l:.2} agreement {:.4}, worst depth diff {worst:.3} footprints, coverage {:.3}/{:.3}, evals/px progressive {:.1} raycast {:.1}, first/total {:.3}",
            frac, cov(&prog), cov(&ray),
            prog.stats.evaluations_per_pixel(),
            ray.stats.evaluations_per_pixel(),
            prog.stats.first_frame_s / prog.stats.total_s
        );
        assert!(frac >= 0.995, "{name}: agreement {frac}");
        assert!(worst < 0.5, "{name}: depth differs by {worst} footprints");
    }
}

/// A camera close to the CSG test field (the framing view leaves it small).
fn csg_camera() -> Camera {
    Camera::new(DVec3::new(1.2, 1.0, 3.2), DVec3::new(0.05, -0.05, 0.0), 40.0)
}

#[test]
fn progressive_needs_fewer_evaluations_than_raycast_on_distance_fields() {
    let cases: [(&str, Make, Camera); 3] = [
        ("csg", csg, csg_camera()),
        (
            "sphere",
            || sdf_sphere(DVec3::ZERO, 1.0),
            Camera::new(DVec3::new(0.0, 0.5, 3.5), DVec3::ZERO, 40.0),
        ),
        (
            "csg framed",
            csg,
            Scene::framing(DVec3::splat(-2.0), DVec3::splat(2.0), 160, 120).camera,
        ),
    ];
    for (name, make, camera) in cases {
        let scene = Scene::new(camera);
        let prog = run(&make(), &scene, &options(160, 120, 1.0, Method::Progressive));
        let ray = run(&make(), &scene, &options(160, 120, 1.0, Method::Raycast));
        let (p, r) = (prog.stats.evaluations_per_pixel(), ray.stats.evaluations_per_pixel());
        eprintln!(
            "{name}: evaluations/pixel progressive {p:.2} raycast {r:.2} (ratio {:.2}); time {:.4}s vs {:.4}s; first_frame/total {:.3}",
            r / p, prog.stats.total_s, ray.stats.total_s, prog.stats.first_frame_s / prog.stats.total_s
        );
        assert!(p < r, "{name}: {p} >= {r}");
        assert_eq!(prog.hit, ray.hit, "{name}: both exact on a distance field here");
    }
}

#[test]
fn evaluation_counts_are_exact() {
    for method in METHODS {
        let soft = Shadows::Soft { spread_deg: 4.0 };
        for (shadows, occlusion, aa) in [(Shadows::Off, None, 1), (Shadows::Hard, None, 3), (soft, Some(0.3), 3)] {
            let field = csg();
            let mut opts = options(64, 48, 1.0, method);
            opts.shadows = shadows;
            opts.occlusion = occlusion;
            opts.aa = aa;
            opts.frame_interval = std::time::Duration::ZERO;
            let mut frames = 0;
            let mut cb = |_: &Frame| frames += 1;
            let out = render(&field, &Scene::new(csg_camera()), &opts, Some(&mut cb)).unwrap();
            assert_eq!(
                out.stats.evaluations,
                field.calls(),
                "{method} shadows={shadows:?} aa={aa}"
            );
            assert!(frames >= 1);
        }
    }
}

#[test]
fn time_limit_and_cancel_return_a_valid_partial_image() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let scene = Scene::new(csg_camera());
    for method in METHODS {
        let mut opts = options(64, 48, 1.0, method);
        opts.time_limit = Some(std::time::Duration::ZERO);
        let out = run(&csg(), &scene, &opts);
        assert!(!out.stats.complete, "{method}");
        assert_eq!(out.image.dimensions(), (64, 48));
        assert_eq!((out.depth.len(), out.hit.len()), (64 * 48, 64 * 48));

        let cancel = Arc::new(AtomicBool::new(method == Method::Raycast));
        let mut opts = options(64, 48, 1.0, method);
        opts.cancel = Some(cancel.clone());
        opts.frame_interval = std::time::Duration::ZERO;
        let mut cb = |_: &Frame| cancel.store(true, Ordering::Relaxed);
        let out = render(&csg(), &scene, &opts, Some(&mut cb)).unwrap();
        assert!(!out.stats.complete, "{method}");
        assert_eq!(out.image.dimensions(), (64, 48));
        let full = run(&csg(), &scene, &options(64, 48, 1.0, method));
        assert!(full.stats.complete);
        assert!(out.stats.evaluations < full.stats.evaluations, "{method} stopped early");
        assert!(out.hit.iter().filter(|&&h| h).count() <= full.hit.iter().filter(|&&h| h).count());
    }
}

#[test]
fn hostile_fields_and_bounds_never_hang_or_crash() {
    let (lo, hi) = (DVec3::splat(-2.0), DVec3::splat(2.0));
    let scene = Scene::framing(lo, hi, 48, 36);
    let fields: Vec<(&str, FnField, f64)> = vec![
        ("all NaN", FnField::new(|_| f64::NAN, lo, hi), 1.0),
        (
            "half NaN",
            FnField::new(|p| (p.x + 0.5).sqrt() - 1.0 + p.y.abs(), lo, hi),
            5.0,
        ),
        (
            "infinite",
            FnField::new(
                |p| {
                    if p.length() < 1.0 {
                        f64::NEG_INFINITY
                    } else {
                        f64::INFINITY
                    }
                },
                lo,
                hi,
            ),
            1.0,
        ),
        ("L too small", sdf_sphere(DVec3::ZERO, 1.0), 0.05),
        ("L huge", sdf_sphere(DVec3::ZERO, 1.0), 1e9),
        ("L large, capped", sdf_sphere(DVec3::ZERO, 1.0), 1e4),
    ];
    for (name, field, l) in fields {
        for method in METHODS {
            let mut opts = options(48, 36, l, method);
            opts.max_steps = 300;
            opts.shadows = Shadows::Soft { spread_deg: 10.0 };
            opts.occlusion = Some(0.2);
            opts.aa = 2;
            let out = run(&field, &scene, &opts);
            assert!(out.stats.complete, "{name} {method}");
            assert!(out.depth.iter().all(|t| t.is_infinite() || (t.is_finite() && *t > 0.0)));
            eprintln!(
                "{name} {method}: {} hits, {:.1} evals/px",
                out.hit.iter().filter(|&&h| h).count(),
                out.stats.evaluations_per_pixel()
            );
        }
    }
    let all_nan = run(
        &FnField::new(|_| f64::NAN, lo, hi),
        &scene,
        &options(48, 36, 1.0, Method::Progressive),
    );
    assert!(all_nan.hit.iter().all(|&h| !h));
}

#[test]
fn camera_inside_the_surface_sees_the_inner_wall() {
    let camera = Camera::new(DVec3::ZERO, DVec3::Z, 60.0);
    for method in METHODS {
        let out = run(
            &sdf_sphere(DVec3::ZERO, 1.5),
            &Scene::new(camera),
            &options(32, 24, 1.0, method),
        );
        assert!(out.hit.iter().all(|&h| h), "{method}");
        assert!(out.depth.iter().all(|t| (t - 1.5).abs() < 1e-3), "{method}");
    }
}

#[test]
fn a_camera_that_looks_nowhere_is_an_error() {
    let eye = DVec3::new(0.0, 0.0, 1.9);
    let sphere = sdf_sphere(DVec3::ZERO, 1.0);
    let looks = |camera: Camera| {
        crate::render::render(
            &sphere,
            &Scene::new(camera),
            &options(32, 24, 1.0, Method::Progressive),
            None,
        )
    };
    assert!(
        matches!(looks(Camera::new(eye, eye, 40.0)), Err(RenderError::BadScene(_))),
        "eye at the target"
    );
    let down = Camera::new(eye, DVec3::ZERO, 40.0);
    assert!(
        matches!(looks(down.with_up(Some(DVec3::Z))), Err(RenderError::BadScene(_))),
        "up along the view"
    );
    assert!(matches!(
        looks(down.with_up(Some(DVec3::ZERO))),
        Err(RenderError::BadScene(_))
    ));
    // Looking along the default up (+y) is fine: the image's up is then -z or +z.
    let out = looks(Camera::new(DVec3::new(0.0, 3.0, 0.0), DVec3::ZERO, 40.0)).expect("renders");
    assert!(out.hit[12 * 32 + 16]);
    // A given up turns the image: the sphere moved off the axis to +x shows
    // on the right with up +y, at the bottom with up -x (away from +x).
    let ball = sdf_sphere(DVec3::new(0.6, 0.0, 0.0), 0.3);
    let side = |up| {
        let out = crate::render::render(
            &ball,
            &Scene::new(down.with_up(up)),
            &options(32, 24, 1.0, Method::Progressive),
            None,
        )
        .unwrap();
        let hits: Vec<(usize, usize)> = (0..out.hit.len())
            .filter(|&i| out.hit[i])
            .map(|i| (i % 32, i / 32))
            .collect();
        let n = hits.len().max(1) as f64;
        (
            hits.iter().map(|h| h.0 as f64).sum::<f64>() / n,
            hits.iter().map(|h| h.1 as f64).sum::<f64>() / n,
        )
    };
    let (x, y) = side(Some(DVec3::Y));
    assert!(x > 20.0 && (y - 12.0).abs() < 2.0, "({x}, {y})");
    let (x, y) = side(Some(DVec3::NEG_X));
    assert!((x - 16.0).abs() < 2.0 && y > 16.0, "({x}, {y})");
}

#[test]
fn invalid_requests_are_errors() {
    let field = sdf_sphere(DVec3::ZERO, 1.0);
    let scene = Scene::new(csg_camera());
    let err = |o: RenderOptions| {
        let a = render(&field, &scene, &o, None).err();
        let b = ProgressiveRender::new(&field, &scene, &o).err();
        (a, b.is_some())
    };
    for method in METHODS {
        for (w, h) in [(0, 10), (10, 0), (0, 0)] {
            let (e, p) = err(options(w, h, 1.0, method));
            assert!(matches!(e, Some(RenderError::EmptySize { .. })) && p);
        }
        for (w, h) in [(u32::MAX, u32::MAX), (100_000, 2), (50_000, 50_000)] {
            let (e, p) = err(options(w, h, 1.0, method));
            assert!(matches!(e, Some(RenderError::TooLarge { .. })) && p, "{w}x{h}");
        }
        for l in [0.0, -2.0, f64::NAN, f64::INFINITY] {
            let (e, _) = err(options(8, 8, l, method));
            assert!(matches!(e, Some(RenderError::BadLipschitz(_))));
        }
    }
    let inverted = FnField::new(|p| p.length() - 1.0, DVec3::splat(1.0), DVec3::splat(-1.0));
    let e = render(&inverted, &scene, &options(8, 8, 1.0, Method::Raycast), None).err();
    assert!(matches!(e, Some(RenderError::BadBounds { .. })));
    let mut bad = scene.clone();
    bad.camera.target.y = f64::INFINITY;
    let e = render(&field, &bad, &options(8, 8, 1.0, Method::Progressive), None).err();
    assert!(matches!(e, Some(RenderError::BadScene(_))));
}

#[test]
fn anti_aliasing_only_touches_edges() {
    let camera = Camera::new(DVec3::new(0.0, 0.0, 4.0), DVec3::ZERO, 40.0);
    let scene = Scene::new(camera);
    for method in METHODS {
        let plain = run(&sdf_sphere(DVec3::ZERO, 1.0), &scene, &options(64, 48, 1.0, method));
        let mut opts = options(64, 48, 1.0, method);
        opts.aa = 4;
        let smooth = run(&sdf_sphere(DVec3::ZERO, 1.0), &scene, &opts);
        assert_eq!(plain.hit, smooth.hit);
        let bg = plain.image.get_pixel(0, 0).0;
        let (mut changed, mut blended) = (0, 0);
        for (i, (a, b)) in plain.image.pixels().zip(smooth.image.pixels()).enumerate() {
            if a != b {
                changed += 1;
                let (x, y) = (i % 64, i / 64);
                let edge = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)].iter().any(|&(dx, dy)| {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    (0..64).contains(&nx) && (0..48).contains(&ny) && plain.hit[(ny * 64 + nx) as usize] != plain.hit[i]
                });
                assert!(edge, "{method}: non-edge pixel ({x},{y}) changed");
                if !plain.hit[i] && b.0 != bg {
                    blended += 1;
                }
            }
        }
        assert!(
            changed > 20 && blended > 10,
            "{method}: {changed} changed, {blended} blended"
        );
        assert!(smooth.stats.evaluations > plain.stats.evaluations);
    }
}

/// A ball of radius 0.5 at height 0.3 over the floor `y = -0.6`, seen from
/// above-front and lit from straight above: a fresh field each call, the
/// camera and the scene.
fn ball_over_floor() -> (impl Fn() -> FnField, Camera, Scene) {
    let (lo, hi) = (DVec3::splat(-2.0), DVec3::splat(2.0));
    let make = move || FnField::new(|p| (p.distance(DVec3::new(0.0, 0.3, 0.0)) - 0.5).min(p.y + 0.6), lo, hi);
    let camera = Camera::new(DVec3::new(0.0, 1.5, 3.5), DVec3::new(0.0, -0.4, 0.0), 45.0);
    let mut scene = Scene::new(camera);
    scene.lights = vec![Light {
        position: DVec3::new(0.0, 8.0, 0.0),
        intensity: 1.0,
    }];
    (make, camera, scene)
}

#[test]
fn shadows_darken_the_floor_under_a_sphere() {
    let (make, camera, scene) = ball_over_floor();
    for method in METHODS {
        let mut opts = options(80, 60, 1.0, method);
        let lit = run(&make(), &scene, &opts);
        opts.shadows = Shadows::Hard;
        let shadowed = run(&make(), &scene, &opts);
        let view = View::new(&camera, 80, 60);
        let (mut under, mut open) = (0, 0);
        for i in 0..80 * 60 {
            if !lit.hit[i] {
                continue;
            }
            let p = camera.eye + view.pixel_dir((i % 80) as u32, (i / 80) as u32) * lit.depth[i];
            let (a, b) = (lit.image.as_raw()[3 * i], shadowed.image.as_raw()[3 * i]);
            if (p.y + 0.6).abs() < 1e-3 && p.x.hypot(p.z) < 0.3 {
                under += 1;
                assert!(b + 40 < a, "{method}: floor under the sphere not shadowed ({a} -> {b})");
            } else if (p.y + 0.6).abs() < 1e-3 && p.x.hypot(p.z) > 1.0 {
                open += 1;
                assert_eq!(a, b, "{method}: open floor must stay lit");
            }
        }
        assert!(under > 5 && open > 50, "{method}: {under} under, {open} open");
    }
}

#[test]
fn soft_shadows_and_occlusion_only_darken_and_need_no_thread_count() {
    let (make, camera, scene) = ball_over_floor();
    let (w, h) = (80u32, 60u32);
    for method in METHODS {
        let with = |shadows: Shadows, occlusion: Option<f64>| {
            let mut opts = options(w, h, 1.0, method);
            (opts.shadows, opts.occlusion) = (shadows, occlusion);
            run(&make(), &scene, &opts)
        };
        let soft_shadows = Shadows::Soft { spread_deg: 6.0 };
        let plain = with(Shadows::Off, None);
        let hard = with(Shadows::Hard, None);
        let soft = with(soft_shadows, None);
        let ao = with(Shadows::Off, Some(0.3));
        let view = View::new(&camera, w, h);
        let (mut umbra, mut penumbra, mut open, mut occluded) = (0, 0, 0, 0);
        for i in 0..(w * h) as usize {
            let px = |out: &RenderOutput| out.image.as_raw()[3 * i];
            for c in 0..3 {
                let at = |out: &RenderOutput| out.image.as_raw()[3 * i + c];
                assert!(
                    at(&soft) <= at(&plain) && at(&ao) <= at(&plain),
                    "{method}: pixel {i} lighter"
                );
            }
            if !plain.hit[i] {
                continue;
            }
            let p = camera.eye + view.pixel_dir(i as u32 % w, i as u32 / w) * plain.depth[i];
            let (floor, r) = ((p.y + 0.6).abs() < 1e-3, p.x.hypot(p.z));
            if floor && r < 0.25 {
                umbra += 1;
                assert_eq!(px(&soft), px(&hard), "{method}: the umbra is as dark as a hard shadow");
                assert!(px(&ao) < px(&plain), "{method}: the floor under the ball is occluded");
                occluded += 1;
            } else if floor && r > 1.5 {
                open += 1;
                assert_eq!(px(&soft), px(&plain), "{method}: open floor keeps its light");
                assert_eq!(px(&ao), px(&plain), "{method}: nothing near open floor occludes it");
            } else if floor && px(&soft) < px(&plain) && px(&soft) != px(&hard) {
                // Dimmed, but not as a hard shadow is: half lit, either side of its edge.
                penumbra += 1;
            }
        }
        assert!(
            umbra > 5 && open > 50 && penumbra > 10 && occluded > 5,
            "{method}: {umbra} umbra, {penumbra} penumbra, {open} open, {occluded} occluded"
        );
        // One thread or two: the same image.
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| with(soft_shadows, Some(0.3)))
        };
        let (one, two) = (on(1), on(2));
        assert_eq!(one.image.as_raw(), two.image.as_raw(), "{method}");
        assert_eq!(one.stats.evaluations, two.stats.evaluations, "{method}");
    }
}

#[test]
fn previews_shrink_onto_the_final_surface() {
    let camera = Camera::new(DVec3::new(0.0, 0.5, 3.5), DVec3::ZERO, 40.0);
    let scene = Scene::new(camera);
    let mut opts = options(96, 72, 3.0, Method::Progressive);
    opts.frame_interval = std::time::Duration::ZERO;
    opts.steps_per_pass = 1;
    let mut frames: Vec<Frame> = Vec::new();
    let mut cb = |f: &Frame| frames.push(f.clone());
    let out = render(&sdf_sphere(DVec3::ZERO, 1.0), &scene, &opts, Some(&mut cb)).unwrap();
    let bg = out.image.get_pixel(0, 0).0;
    let covered = |f: &Frame| f.image.pixels().filter(|p| p.0 != bg).count();
    let hits = out.hit.iter().filter(|&&h| h).count();
    let last = frames.last().unwrap();
    assert!(last.complete && last.image == out.image);
    assert!(frames[..frames.len() - 1].iter().all(|f| !f.complete));
    // Some early preview already covers (an inflated version of) the whole sphere.
    let early = frames.iter().take(frames.len() / 2).map(covered).max().unwrap();
    assert!(early >= hits, "early preview covers {early} < {hits}");
    assert!(out.stats.first_frame_s < out.stats.total_s);
}

#[test]
fn a_rippled_surfaces_first_previews_look_like_its_smooth_shape() {
    // A sphere with a fine ripple (period 0.1, 1/8 of a first sample's
    // width): the first previews shade it as the plain sphere, not as
    // the ripple's random gradients at the samples' fronts (static).
    let (lo, hi) = (DVec3::splat(-1.5), DVec3::splat(1.5));
    let ripple = |p: DVec3| 0.03 * (60.0 * p.x).sin() * (60.0 * p.y).sin() * (60.0 * p.z).sin();
    let rippled = FnField::new(move |p| p.length() - 1.0 + ripple(p), lo, hi);
    let smooth = FnField::new(|p| p.length() - 1.0, lo, hi);
    let scene = Scene::new(Camera::new(DVec3::new(0.0, 0.5, 3.5), DVec3::ZERO, 40.0));
    let first_frames = |field: &FnField, l: f64| {
        let mut opts = options(128, 96, l, Method::Progressive);
        opts.frame_interval = std::time::Duration::ZERO;
        opts.steps_per_pass = 1;
        // Neither has local bounds: no grid to wait for in either.
        opts.bound = BoundMode::Global;
        let mut frames: Vec<image::RgbImage> = Vec::new();
        let mut cb = |f: &Frame| frames.push(f.image.clone());
        render(field, &scene, &opts, Some(&mut cb)).unwrap();
        frames.truncate(3);
        frames
    };
    // One bound for both, so that their samples march alike.
    let l = 1.0 + 0.03 * 60.0 * 3f64.sqrt();
    let (a, b) = (first_frames(&rippled, l), first_frames(&smooth, l));
    let bg = crate::render::shading::lighting::srgb8(
        crate::render::shading::lighting::Lighting::new(&scene, lo, hi).background(),
    );
    for (k, (a, b)) in a.iter().zip(&b).enumerate() {
        let off: Vec<u32> = a
            .pixels()
            .zip(b.pixels())
            .filter(|(x, y)| x.0 != bg && y.0 != bg)
            .map(|(x, y)| u32::from(x.0[1].abs_diff(y.0[1])))
            .collect();
        let mean = f64::from(off.iter().sum::<u32>()) / off.len() as f64;
        assert!(off.len() > 1000, "preview {k}: {} pixels drawn", off.len());
        // Shaded by the gradients at the fronts they were 38, 35 and 28
        // levels off; by the shell of the fronts and smoothed f, 22 to 19.
        assert!(
            mean < 25.0,
            "preview {k}: {mean:.1} levels from the smooth sphere's on average"
        );
    }
}

#[test]
fn the_command_line_turns_on_or_chooses_the_files_shadows_and_occlusion() {
    let file =
        |src: &str| crate::compile::compile_source(&format!("bounds [0,0,0] .. [3,4,12]; {src} surface x;")).unwrap();
    let soft = |spread_deg| Shadows::Soft { spread_deg };
    let default_soft = soft(Shadows::DEFAULT_SPREAD_DEG);
    let reach = DEFAULT_OCCLUSION_REACH * 13.0;
    let none = file("");
    assert_eq!(shading_of(&none, false, false, false), (Shadows::Off, None));
    assert_eq!(shading_of(&none, true, false, true), (Shadows::Hard, Some(reach)));
    assert_eq!(shading_of(&none, false, true, false), (default_soft, None));
    let given = file("shadows soft 2; occlusion 0.5;");
    assert_eq!(shading_of(&given, false, false, false), (soft(2.0), Some(0.5)));
    assert_eq!(shading_of(&given, true, false, true), (Shadows::Hard, Some(0.5)));
    let bare = file("shadows hard; occlusion;");
    assert_eq!(shading_of(&bare, false, false, false), (Shadows::Hard, Some(reach)));
    assert_eq!(shading_of(&bare, false, true, false), (default_soft, Some(reach)));
}
