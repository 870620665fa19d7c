//! Whole renders of compiled surfaces: the progressive tracer against the
//! ray caster on every example, and both against exact references.

use glam::DVec3;
use imp::compile::{compile_source, Surface};
use imp::lipschitz::{global_bound, SearchOptions};
use imp::render::{render, scene_of, BoundMode, Camera, Method, RenderOptions, RenderOutput, Scene, TapeField};
use std::process::Command;

fn bound(s: &Surface) -> f64 {
    let opts = SearchOptions {
        max_cells: 4000,
        ..SearchOptions::default()
    };
    global_bound(&s.tape, s.bounds.lo, s.bounds.hi, opts)
        .value
        .or(s.lipschitz)
        .expect("a finite bound")
}

fn draw(s: &Surface, scene: &Scene, w: u32, h: u32, l: f64, method: Method) -> RenderOutput {
    draw_with(s, scene, (w, h), l, method, BoundMode::Local)
}

fn draw_with(s: &Surface, scene: &Scene, (w, h): (u32, u32), l: f64, method: Method, bound: BoundMode) -> RenderOutput {
    draw_tuned(s, scene, (w, h), l, |o| (o.method, o.bound) = (method, bound))
}

fn draw_tuned(
    s: &Surface,
    scene: &Scene,
    (w, h): (u32, u32),
    l: f64,
    tune: impl Fn(&mut RenderOptions),
) -> RenderOutput {
    let mut opts = RenderOptions::new(w, h, l);
    tune(&mut opts);
    render(&TapeField::new(s), scene, &opts, None).expect("render")
}

/// The share of pixels off the silhouettes of either render that both
/// call hit or both call miss, and how many pixels that is.
fn agreement(a: &RenderOutput, b: &RenderOutput, w: u32, h: u32) -> (f64, usize) {
    let (mut off, mut same) = (0, 0);
    for i in 0..(w * h) as usize {
        if !on_silhouette(&a.hit, &b.hit, w as usize, h as usize, i) {
            off += 1;
            same += usize::from(a.hit[i] == b.hit[i]);
        }
    }
    (same as f64 / off.max(1) as f64, off)
}

/// Pixels whose 3x3 neighbourhood mixes hits and misses in either mask.
fn on_silhouette(a: &[bool], b: &[bool], w: usize, h: usize, i: usize) -> bool {
    let (x, y) = (i % w, i / w);
    let mut seen = [false; 2];
    for dy in -1i64..=1 {
        for dx in -1i64..=1 {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                continue;
            }
            let j = ny as usize * w + nx as usize;
            seen[a[j] as usize] = true;
            seen[b[j] as usize] = true;
        }
    }
    seen[0] && seen[1]
}

/// The example files, sorted.
fn example_files() -> Vec<std::path::PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "imp"))
        .collect();
    files.sort();
    files
}

/// Progressive and ray casting (local bounds), local and global bounds
/// (progressive), and local bounds with and without fine cells where the
/// surface may be, agree on every pixel off the silhouettes but a few.
#[test]
fn methods_and_bounds_agree_on_every_example() {
    let files = example_files();
    assert!(!files.is_empty());
    let (w, h) = (64u32, 48u32);
    for path in files {
        let src = std::fs::read_to_string(&path).unwrap();
        let s = compile_source(&src).unwrap_or_else(|e| panic!("{}", e.locate(&path.display().to_string(), &src)));
        let l = bound(&s);
        let scene = scene_of(&s, w, h);
        let p = draw(&s, &scene, w, h, l, Method::Progressive);
        let r = draw(&s, &scene, w, h, l, Method::Raycast);
        let g = draw_with(&s, &scene, (w, h), l, Method::Progressive, BoundMode::Global);
        let f = draw_tuned(&s, &scene, (w, h), l, |o| {
            (o.bound, o.local_cells, o.local_refine) = (BoundMode::Local, Some(8), Some(3))
        });
        assert!(
            p.stats.complete && r.stats.complete && g.stats.complete && f.stats.complete,
            "{}",
            path.display()
        );
        assert_eq!(g.stats.bound, BoundMode::Global);
        assert!(
            f.stats.refined_cells > 0 && f.stats.local_refine == 3,
            "{}",
            path.display()
        );
        for (what, other) in [("raycast", &r), ("global bound", &g), ("fine cells", &f)] {
            let (agreement, off) = agreement(&p, other, w, h);
            assert!(
                agreement >= 0.995,
                "{} against {what}: {agreement} of {off} pixels agree",
                path.display()
            );
        }
    }
}

/// Does the ray `eye + t d` hit the sphere |p| = r? (Exact reference.)
fn ray_hits_sphere(eye: DVec3, d: DVec3, r: f64) -> Option<f64> {
    let b = eye.dot(d);
    let c = eye.length_squared() - r * r;
    let disc = b * b - c;
    (disc >= 0.0).then(|| -b - disc.sqrt())
}

#[test]
fn a_polynomial_sphere_is_right_to_the_pixel_with_a_loose_bound() {
    // f = |p|^2 - 1 has |grad f| = 2 at the surface but up to 2*sqrt(3)*1.5
    // over the box: an |f|/L tolerance test would swell it by whole pixels.
    let s = compile_source("bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5]; surface x^2 + y^2 + z^2 - 1;").unwrap();
    let (w, h) = (96u32, 72u32);
    let eye = DVec3::new(0.3, 0.8, 3.2);
    let scene = Scene::new(Camera::new(eye, DVec3::ZERO, 45.0));
    let l = bound(&s) * 3.0;
    for method in [Method::Progressive, Method::Raycast] {
        let out = draw(&s, &scene, w, h, l, method);
        let rays = imp::render::View::new(&scene.camera, w, h);
        let mut wrong = 0;
        for py in 0..h {
            for px in 0..w {
                let d = rays.pixel_dir(px, py);
                let exact = ray_hits_sphere(eye, d, 1.0);
                // Pixels whose centre ray grazes the sphere within 1e-4 are ambiguous.
                let b = eye.dot(d);
                let grazing = (b * b - (eye.length_squared() - 1.0)).abs() < 1e-4;
                let i = (py * w + px) as usize;
                if !grazing && exact.is_some() != out.hit[i] {
                    wrong += 1;
                }
                if let (Some(t), true) = (exact, out.hit[i]) {
                    assert!(
                        (out.depth[i] - t).abs() < 1e-3,
                        "{method:?} depth {} vs {t}",
                        out.depth[i]
                    );
                }
            }
        }
        assert_eq!(wrong, 0, "{method:?}: {wrong} pixels differ from the exact silhouette");
    }
}

#[test]
fn an_orthographic_sphere_is_a_disc_of_its_radius_at_any_depth() {
    // Two balls of radius 0.5, one near and one far: parallel rays draw
    // both as discs of exactly 0.5 / (2 h / height) = 12.5 pixels.
    let s = compile_source(
        "bounds [-3, -2, -3] .. [3, 2, 3]; \
         surface min(length(p - [-1, 0, -1.5]), length(p - [1, 0, 1.5])) - 0.5;",
    )
    .unwrap();
    let (w, h, half) = (200u32, 100u32, 2.0);
    let camera = Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, 35.0).with_ortho(Some(half));
    let scene = Scene::new(camera);
    for method in [Method::Progressive, Method::Raycast] {
        let out = draw(&s, &scene, w, h, 1.0, method);
        let mut wrong = 0;
        for py in 0..h {
            for px in 0..w {
                let x = (f64::from(px) + 0.5) / f64::from(h) * 2.0 * half - half * f64::from(w) / f64::from(h);
                let y = half - (f64::from(py) + 0.5) / f64::from(h) * 2.0 * half;
                let gap = ((x + 1.0).hypot(y) - 0.5).min((x - 1.0).hypot(y) - 0.5);
                // Centres within a tenth of a pixel of a rim are ambiguous.
                if gap.abs() > 0.1 * 2.0 * half / f64::from(h) && (gap < 0.0) != out.hit[(py * w + px) as usize] {
                    wrong += 1;
                }
            }
        }
        let hits = out.hit.iter().filter(|&&b| b).count();
        assert_eq!(wrong, 0, "{method:?}: {wrong} pixels off the exact discs ({hits} hits)");
        assert!(
            (hits as f64 - 2.0 * std::f64::consts::PI * 12.5 * 12.5).abs() < 40.0,
            "{hits}"
        );
    }
}

fn imp(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_imp"))
        .args(args)
        .output()
        .expect("imp runs")
}

fn temp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("imp-render-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn render_writes_png_depth_stats_and_frames() {
    let src = temp("torus.imp");
    std::fs::write(&src, "surface torus(p, 1, 0.3);\n").unwrap();
    let (png, depth, stats, frames) = (temp("t.png"), temp("t_depth.png"), temp("t.json"), temp("frames"));
    let o = imp(&[
        "render",
        src.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--size",
        "80x60",
        "--depth",
        depth.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (80, 60));
    let d = image::open(&depth).unwrap();
    assert!(matches!(d, image::DynamicImage::ImageLuma16(_)));
    let j = std::fs::read_to_string(&stats).unwrap();
    for key in [
        "method",
        "width",
        "height",
        "lipschitz",
        "evaluations",
        "passes",
        "first_frame_s",
        "total_s",
        "complete",
    ] {
        assert!(j.contains(&format!("\"{key}\": ")), "{key} missing in {j}");
    }
    assert!(
        j.contains("\"complete\": true") && j.contains("\"method\": \"progressive\""),
        "{j}"
    );
    // Every key written is one docs/cli.md documents.
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/cli.md")).unwrap();
    let keys: Vec<&str> = j
        .split('"')
        .skip(1)
        .step_by(2)
        .filter(|k| j.contains(&format!("\"{k}\": ")))
        .collect();
    assert!(keys.len() > 20, "{keys:?}");
    for key in keys {
        assert!(
            readme.contains(&format!("`{key}`")),
            "--stats key {key} is not in docs/cli.md"
        );
    }
    let n = std::fs::read_dir(&frames).unwrap().count();
    assert!(n >= 2, "{n} frames");
    // A second render into the same directory leaves its own frames only
    // (an earlier render's later frames are removed; other files stay),
    // the last of them the final image.
    let stale = frames.join(format!("frame_{:05}.png", n + 50));
    let mine = frames.join("notes.txt");
    std::fs::write(&stale, "old").unwrap();
    std::fs::write(&mine, "mine").unwrap();
    let (s, p, fr) = (src.to_str().unwrap(), png.to_str().unwrap(), frames.to_str().unwrap());
    let o = imp(&["render", s, "-o", p, "--size", "40x30", "--frames", fr]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let mut names: Vec<String> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n != "notes.txt")
        .collect();
    names.sort();
    assert!(!stale.exists() && mine.exists(), "{names:?}");
    let last = image::open(frames.join(names.last().unwrap())).unwrap();
    assert_eq!(last.to_rgb8(), image::open(&png).unwrap().to_rgb8(), "{names:?}");
    // An output named as one of the frames is an error.
    let frame = frames.join("frame_00001.png");
    let o = imp(&[
        "render",
        s,
        "-o",
        frame.to_str().unwrap(),
        "--size",
        "40x30",
        "--frames",
        fr,
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("is a frame that --frames writes"));
}

#[test]
fn outputs_that_cannot_be_written_are_errors_before_the_render() {
    let src = temp("unwritable.imp");
    std::fs::write(&src, "surface sphere(p, 1);\n").unwrap();
    let (s, png, dir) = (src.to_str().unwrap(), temp("unwritable.png"), temp("a_directory.png"));
    std::fs::create_dir_all(&dir).unwrap();
    let _ = std::fs::remove_file(&png);
    let missing = temp("no/such/dir/out.png");
    for (flag, bad, says) in [
        ("--depth", dir.to_str().unwrap(), "is a directory"),
        ("--stats", dir.to_str().unwrap(), "is a directory"),
        ("--depth", missing.to_str().unwrap(), "does not exist"),
    ] {
        let o = imp(&["render", s, "-o", png.to_str().unwrap(), "--size", "16x12", flag, bad]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag} {bad}: {e}");
        assert!(e.contains(says), "{flag} {bad}: {e}");
        assert!(!png.exists(), "{flag} {bad}: the output was written");
    }
    let o = imp(&["render", s, "-o", missing.to_str().unwrap(), "--size", "16x12"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("does not exist"));
}

/// A file `name` with a sextic that is slow to render under a loose bound.
fn sextic(name: &str) -> std::path::PathBuf {
    let src = temp(name);
    std::fs::write(
        &src,
        "surface 4 * (x^2 - y^2) * (y^2 - z^2) * (z^2 - x^2) - (x^2 + y^2 + z^2 - 1)^2;\n",
    )
    .unwrap();
    src
}

/// Fails if `dir` holds a staged output's temporary file (`.NAME.tmp-...`).
fn assert_no_temporary_files(dir: &std::path::Path) {
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}

#[test]
fn a_time_limited_render_writes_a_valid_partial_image() {
    let src = sextic("barthish.imp");
    let (png, stats) = (temp("partial.png"), temp("partial.json"));
    let o = imp(&[
        "render",
        src.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--size",
        "320x240",
        "--time-limit",
        "0",
        "--stats",
        stats.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(image::open(&png).unwrap().width(), 320);
    assert!(std::fs::read_to_string(&stats).unwrap().contains("\"complete\": false"));
}

#[test]
fn a_signal_stops_a_render_which_writes_the_image_so_far() {
    // A slow render: a loose bound (given, so no search) on a sextic.
    let src = sextic("slow.imp");
    for signal in ["INT", "TERM", "HUP"] {
        let (png, stats) = (temp(&format!("sig{signal}.png")), temp(&format!("sig{signal}.json")));
        let mut child = Command::new(env!("CARGO_BIN_EXE_imp"))
            .args(["render", src.to_str().unwrap(), "-o", png.to_str().unwrap()])
            .args([
                "--size",
                "640x480",
                "--bound",
                "global",
                "--lipschitz",
                "1e5",
                "--time-limit",
                "60",
            ])
            .args(["--stats", stats.to_str().unwrap()])
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("imp runs");
        std::thread::sleep(std::time::Duration::from_millis(700));
        let killed = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status();
        assert!(killed.is_ok_and(|s| s.success()), "kill -{signal}");
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(0), "SIG{signal}: {status:?}");
        assert_eq!(image::open(&png).unwrap().width(), 640, "SIG{signal}");
        assert!(
            std::fs::read_to_string(&stats).unwrap().contains("\"complete\": false"),
            "SIG{signal}"
        );
    }
    assert_no_temporary_files(src.parent().unwrap());
}

#[test]
fn a_bound_below_the_automatic_one_is_used_with_a_warning() {
    let (declared, plain, unbounded) = (temp("declared_low.imp"), temp("plain.imp"), temp("l4.imp"));
    std::fs::write(&declared, "lipschitz 0.5;\nsurface length(p) - 1;\n").unwrap();
    std::fs::write(&plain, "surface length(p) - 1;\n").unwrap();
    // The L4 norm: 1-Lipschitz, which the automatic bound cannot show.
    std::fs::write(&unbounded, "lipschitz 1;\nsurface sqrt(sqrt(x^4 + y^4 + z^4)) - 1;\n").unwrap();
    let rooted = temp("rooted.imp");
    std::fs::write(
        &rooted,
        "lipschitz 1;\nsurface max(length(p) - 1, min(-sqrt(y) - 2, x));\n",
    )
    .unwrap();
    let out = temp("low.png");
    let o = out.to_str().unwrap();
    for (file, extra, warned) in [
        (
            &declared,
            None,
            Some("declared_low.imp:1:11: warning: the file's lipschitz 0.5 is below the automatic bound (1.0"),
        ),
        (
            &plain,
            Some("0.25"),
            Some("--lipschitz 0.25 is below the automatic bound (1.0"),
        ),
        (&plain, Some("2"), None),
        // The true maximum, 1: the automatic bound (1.00000000000002,
        // rounded up) and a sampled |grad| (1.0000000000000002 here, where
        // the square root makes the automatic bound unbounded) are above it
        // by float rounding only.
        (&plain, Some("1"), None),
        (&rooted, None, None),
        (&unbounded, None, None),
        (
            &unbounded,
            Some("0.5"),
            Some("--lipschitz 0.5 is below the largest sampled |grad f| (1"),
        ),
        (&plain, None, None),
    ] {
        let mut a = vec!["render", file.to_str().unwrap(), "-o", o, "--size", "16x12"];
        a.extend(extra.iter().flat_map(|l| ["--lipschitz", *l]));
        let r = imp(&a);
        let e = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(0), "{a:?}: {e}");
        match warned {
            Some(w) => assert!(e.contains(w), "{a:?}: {e}"),
            None => assert!(!e.contains("warning"), "{a:?}: {e}"),
        }
    }
}

#[test]
fn max_steps_sets_the_cap_on_evaluations_per_ray() {
    // Under a bound 200 times |grad f|, rays crawl a thousand steps or so.
    let src = temp("crawl.imp");
    std::fs::write(&src, "lipschitz 200;\nsurface length(p) - 1;\n").unwrap();
    let (out, stats) = (temp("crawl.png"), temp("crawl.json"));
    let capped = |cap: &str| {
        let mut a = vec!["render", src.to_str().unwrap(), "-o", out.to_str().unwrap()];
        a.extend([
            "--size",
            "24x18",
            "--bound",
            "global",
            "--stats",
            stats.to_str().unwrap(),
        ]);
        a.extend(["--max-steps", cap]);
        let o = imp(&a);
        let e = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(0), "{e}");
        let json = std::fs::read_to_string(&stats).unwrap();
        let n: u64 = json
            .split("\"capped_rays\": ")
            .nth(1)
            .unwrap()
            .split([',', '}'])
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        (n, e)
    };
    let (few, warned) = capped("200");
    assert!(few > 20, "{few}");
    assert!(
        warned.contains("reached the step cap") && warned.contains("--max-steps"),
        "{warned}"
    );
    let (none, quiet) = capped("10000");
    assert_eq!(none, 0, "{quiet}");
    assert!(!quiet.contains("warning"), "{quiet}");
}

#[test]
fn bad_render_requests_are_clear_errors() {
    let src = temp("s.imp");
    std::fs::write(&src, "surface length(p) - 1;\n").unwrap();
    let s = src.to_str().unwrap();
    let out = temp("never.png");
    for (args, want) in [
        (vec!["--size", "0x10"], "size"),
        (vec!["--size", "100000x100000"], "at most"),
        (vec!["--size", "ten"], "WxH"),
        (vec!["--lipschitz", "-1"], "positive"),
        (vec!["--region", "5,5,1,1"], "x1 > x0"),
        (vec!["--method", "fast"], "progressive or raycast"),
        (vec!["--depth", "d.JPG"], "PNG images only"),
        (vec!["--max-steps", "0"], "--max-steps"),
        (vec!["--aa", "17"], "--aa"),
        (vec!["--local-cells", "0"], "--local-cells"),
        (vec!["--local-refine", "9"], "--local-refine"),
    ] {
        let mut a = vec!["render", s, "-o", out.to_str().unwrap()];
        a.extend(args.iter());
        let o = imp(&a);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(want), "{args:?}: {e}");
        assert!(!out.exists(), "no image is written on an error");
    }
    let jpeg = temp("x.jpeg");
    let o = imp(&["render", s, "-o", jpeg.to_str().unwrap(), "--size", "16x16"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("PNG images only"));
    assert!(!jpeg.exists());
    let file = temp("a_file");
    std::fs::write(&file, "").unwrap();
    let o = imp(&[
        "render",
        s,
        "-o",
        out.to_str().unwrap(),
        "--size",
        "16x16",
        "--frames",
        file.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("is not a directory"));
    let missing_dir = temp("no/such/dir/x.png");
    let o = imp(&["render", s, "-o", missing_dir.to_str().unwrap(), "--size", "16x16"]);
    assert_eq!(o.status.code(), Some(2));
    // A depth or stats file that cannot be written fails the command before
    // any output replaces what was there, and leaves no temporary file.
    let (kept, kept_depth) = (temp("kept.png"), temp("kept_depth.png"));
    for (flag, bad) in [("--depth", "d.png"), ("--stats", "s.json")] {
        std::fs::write(&kept, "old").unwrap();
        std::fs::write(&kept_depth, "old").unwrap();
        let bad = temp(&format!("no/such/dir/{bad}"));
        let mut a = vec!["render", s, "-o", kept.to_str().unwrap(), "--size", "16x16"];
        if flag == "--stats" {
            a.extend(["--depth", kept_depth.to_str().unwrap()]);
        }
        a.extend([flag, bad.to_str().unwrap()]);
        let o = imp(&a);
        assert_eq!(o.status.code(), Some(2), "{flag}");
        assert_eq!(std::fs::read_to_string(&kept).unwrap(), "old", "{flag}");
        assert_eq!(std::fs::read_to_string(&kept_depth).unwrap(), "old", "{flag}");
    }
    // Two outputs naming one file: an error before anything is written.
    std::fs::write(&kept, "old").unwrap();
    let k = kept.to_str().unwrap();
    let dotted = format!("{}/./{}", kept.parent().unwrap().display(), "kept.png");
    for (flag, same) in [("--depth", k), ("--stats", dotted.as_str())] {
        let o = imp(&["render", s, "-o", k, "--size", "16x16", flag, same]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag}: {e}");
        assert!(e.contains("name the same file"), "{flag}: {e}");
        assert_eq!(std::fs::read_to_string(&kept).unwrap(), "old", "{flag}");
    }
    // An output naming the input: the source is kept.
    let source = std::fs::read_to_string(s).unwrap();
    let dotted = format!(
        "{}/./{}",
        src.parent().unwrap().display(),
        src.file_name().unwrap().to_str().unwrap()
    );
    for flag in ["-o", "--depth", "--stats"] {
        let mut a = vec!["render", s, "--size", "16x16"];
        if flag != "-o" {
            a.extend(["-o", k]);
        }
        a.extend([flag, dotted.as_str()]);
        let o = imp(&a);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag}: {e}");
        assert!(e.contains("names the input file"), "{flag}: {e}");
        assert_eq!(std::fs::read_to_string(s).unwrap(), source, "{flag}");
    }
    assert_no_temporary_files(kept.parent().unwrap());
}

#[test]
fn outputs_can_go_to_standard_output() {
    let src = temp("stdout.imp");
    std::fs::write(&src, "surface sphere(p, 1);\n").unwrap();
    let (s, png) = (src.to_str().unwrap(), temp("stdout.png"));
    let dir = src.parent().unwrap();
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_imp"))
            .args(args)
            .current_dir(dir)
            .output()
            .expect("imp runs")
    };
    // The same PNG bytes as a file gets, and no file named `-`.
    let o = run(&["render", s, "-o", "-", "--size", "16x12"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(run(&["render", s, "-o", png.to_str().unwrap(), "--size", "16x12"])
        .status
        .success());
    assert_eq!(o.stdout, std::fs::read(&png).unwrap());
    assert!(!dir.join("-").exists());
    // Stats to standard output, the image to a file.
    let o = run(&[
        "render",
        s,
        "-o",
        png.to_str().unwrap(),
        "--size",
        "16x12",
        "--stats",
        "-",
    ]);
    let json = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && json.starts_with('{') && json.contains("\"width\": 16"),
        "{json}"
    );
    // Two outputs there would interleave: refused before anything is written.
    for flag in ["--depth", "--stats"] {
        let o = run(&["render", s, "-o", "-", "--size", "16x12", flag, "-"]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag}: {e}");
        assert!(e.contains("both name standard output"), "{flag}: {e}");
        assert!(o.stdout.is_empty(), "{flag}");
    }
    let _ = std::fs::remove_file(&png);
}

#[test]
fn an_unbounded_surface_needs_a_bound_and_then_renders() {
    let src = temp("root.imp");
    std::fs::write(&src, "surface sqrt(abs(x)) + y * y + z * z - 0.8;\n").unwrap();
    let png = temp("root.png");
    let o = imp(&[
        "render",
        src.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--size",
        "32x24",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("unbounded") && e.contains("root.imp:1:9"), "{e}");
    // It says where to start: the largest |grad f| it sampled, which for
    // the paraboloid alone (2 |(y, z)| in the box) is already above 5.
    let sampled: f64 = e
        .split("|grad f| reaches ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no sampled gradient in {e}"));
    assert!(sampled > 5.0, "{e}");
    let o = imp(&[
        "render",
        src.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--size",
        "32x24",
        "--lipschitz",
        "50",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("may leave holes"));
}

/// A smooth union of `n * n` small spheres and boxes on a grid facing the
/// camera, one `let` a part (a page of glyphs, as in Prospero): a long tape
/// of choices, most of which a small region can drop.
fn many_parts(n: usize) -> String {
    let mut src = String::from("bounds [-2, -2, -1] .. [2, 2, 1];\n");
    let w = 1.2 / n as f64;
    for i in 0..n * n {
        let (x, y) = (
            -1.8 + 3.6 * (i % n) as f64 / (n - 1) as f64,
            -1.8 + 3.6 * (i / n) as f64 / (n - 1) as f64,
        );
        let z = 0.3 * (3.0 * x + 2.0 * y).sin();
        let part = if i % 2 == 0 {
            format!("sphere(p - [{x:.5}, {y:.5}, {z:.5}], {w:.5})")
        } else {
            format!(
                "box(rotate_z(p - [{x:.5}, {y:.5}, {z:.5}], {:.1}), [{w:.5}, {w:.5}, {w:.5}])",
                17.0 * i as f64
            )
        };
        src += &format!("let u0_{i} = {part};\n");
    }
    // A balanced tree of unions, neighbours first: a region near one part
    // finds the far half at every level (a linear chain it could not prune:
    // two far operands are not ordered).
    let (mut level, mut count) = (0, n * n);
    while count > 1 {
        for j in 0..count.div_ceil(2) {
            let (a, b) = (2 * j, (2 * j + 1).min(count - 1));
            src += &format!(
                "let u{}_{j} = smin(u{level}_{a}, u{level}_{b}, {:.5});\n",
                level + 1,
                w / 4.0
            );
        }
        (level, count) = (level + 1, count.div_ceil(2));
    }
    src + &format!("surface u{level}_0;\ncamera eye [0.3, 0.4, 4.5] target [0, 0, 0] fov 50;\n")
}

#[test]
fn pruned_renders_march_exactly_as_unpruned_ones() {
    let src = many_parts(28);
    // Most of the page is empty space between the parts.
    let s = compile_source(&src).unwrap();
    assert!(
        s.tape.len() >= 4096,
        "{} ops: too short to keep pruned tapes",
        s.tape.len()
    );
    let l = bound(&s);
    let (w, h) = (240u32, 180u32);
    let scene = scene_of(&s, w, h);
    let mut opts = RenderOptions::new(w, h, l);
    let pruned = render(&TapeField::new(&s), &scene, &opts, None).unwrap();
    opts.prune = false;
    let plain = render(&TapeField::new(&s), &scene, &opts, None).unwrap();
    // Pruned tapes are f inside their regions, and only cones without a zero
    // are finished early: every ray ends at the very same distance.
    assert_eq!(pruned.hit, plain.hit);
    let same = pruned
        .depth
        .iter()
        .zip(&plain.depth)
        .all(|(a, b)| a.to_bits() == b.to_bits());
    assert!(same, "depths differ");
    assert!(pruned.hit.iter().filter(|&&x| x).count() > 500);
    let (ps, us) = (&pruned.stats, &plain.stats);
    assert!(ps.prunes > 0 && us.prunes == 0);
    let mean = ps.mean_tape_len.unwrap();
    // Pruned tapes are kept only at a quarter of their parent's length
    // (PRUNE_KEEP), which this page does not reach everywhere: the length of
    // pruned tapes is checked in `prune`'s tests, and here only bounded.
    assert!(mean <= s.tape.len() as f64, "mean tape {mean} of {}", s.tape.len());
    assert_eq!(us.mean_tape_len, Some(s.tape.len() as f64));
    assert!(
        ps.evaluations < us.evaluations,
        "{} vs {}",
        ps.evaluations,
        us.evaluations
    );
}

/// The mean colour of the hit pixels of `src` rendered at 64x48 from `eye`,
/// and of those left and right of the middle column.
fn hit_colours(src: &str, eye: DVec3) -> [[f64; 3]; 3] {
    let s = compile_source(src).expect("compiles");
    let mut scene = scene_of(&s, 64, 48);
    scene.camera = Camera::new(eye, DVec3::ZERO, 40.0);
    scene.lights.clear();
    let out = draw(&s, &scene, 64, 48, bound(&s), Method::Progressive);
    let mut sums = [[0.0; 3]; 3];
    let mut counts = [0.0; 3];
    for (i, px) in out.image.pixels().enumerate() {
        if !out.hit[i] {
            continue;
        }
        let side = if i % 64 < 32 { 1 } else { 2 };
        for k in [0, side] {
            counts[k] += 1.0;
            for (sum, &v) in sums[k].iter_mut().zip(&px.0) {
                *sum += f64::from(v);
            }
        }
    }
    assert!(counts[1] > 0.0 && counts[2] > 0.0, "hits on both halves");
    std::array::from_fn(|k| sums[k].map(|v| v / counts[k]))
}

#[test]
fn the_two_sides_take_their_own_colours() {
    // A plane through the box: seen from above its front (f = y grows
    // toward the eye), from below its back.
    let src = "bounds [-1, -1, -1] .. [1, 1, 1]; color [0.1, 0.9, 0.1] back [0.9, 0.1, 0.1]; surface y;";
    let [above, ..] = hit_colours(src, DVec3::new(0.3, 3.0, 2.0));
    assert!(above[1] > 2.0 * above[0], "green from above: {above:?}");
    let [below, ..] = hit_colours(src, DVec3::new(0.3, -3.0, 2.0));
    assert!(below[0] > 2.0 * below[1], "red from below: {below:?}");
    // Without `back`, both sides take the front's colour.
    let one = "bounds [-1, -1, -1] .. [1, 1, 1]; color [0.1, 0.9, 0.1]; surface y;";
    let [below, ..] = hit_colours(one, DVec3::new(0.3, -3.0, 2.0));
    assert!(below[1] > 2.0 * below[0], "green from below: {below:?}");
}

#[test]
fn a_colour_field_colours_each_hit_by_its_point() {
    // Red where x > 0, blue where x < 0, seen from +z: red on the right.
    let src = "bounds [-1.2, -1.2, -1.2] .. [1.2, 1.2, 1.2]; \
               color [step(0, x), 0.1, 1 - step(0, x)]; surface length(p) - 1;";
    let [_, left, right] = hit_colours(src, DVec3::new(0.0, 0.0, 4.0));
    assert!(right[0] > 3.0 * right[2], "red on the right: {right:?}");
    assert!(left[2] > 3.0 * left[0], "blue on the left: {left:?}");
    // A field on the back only: the front stays constant.
    let back =
        "bounds [-1, -1, -1] .. [1, 1, 1]; color [0.1, 0.9, 0.1] back [step(0, x), 0.1, 1 - step(0, x)]; surface y;";
    let [_, left, right] = hit_colours(back, DVec3::new(0.0, -3.0, 0.5));
    assert!(
        right[0] > 3.0 * right[2] && left[2] > 3.0 * left[0],
        "{left:?} {right:?}"
    );
}

#[test]
fn a_hit_takes_the_colour_of_the_part_least_there() {
    // Two overlapping balls, red on the right and blue on the left (the
    // file's green never shows): each hit belongs to the nearer centre.
    let parts = "bounds [-2, -1.2, -1.2] .. [2, 1.2, 1.2]; color [0.1, 0.9, 0.1]; \
                 part right = length(p - [0.6, 0, 0]) - 0.9 color [0.9, 0.1, 0.1]; \
                 part left = length(p + [0.6, 0, 0]) - 0.9 color [0.1, 0.1, 0.9];";
    let [_, left, right] = hit_colours(parts, DVec3::new(0.0, 0.0, 6.0));
    assert!(
        right[0] > 3.0 * right[2] && right[0] > 3.0 * right[1],
        "red on the right: {right:?}"
    );
    assert!(
        left[2] > 3.0 * left[0] && left[2] > 3.0 * left[1],
        "blue on the left: {left:?}"
    );
    // The union is the surface: the same hits as its `min` written out.
    let union = compile_source(parts).unwrap();
    let written = compile_source(
        "bounds [-2, -1.2, -1.2] .. [2, 1.2, 1.2]; \
         surface min(length(p - [0.6, 0, 0]) - 0.9, length(p + [0.6, 0, 0]) - 0.9);",
    )
    .unwrap();
    let scene = Scene::new(Camera::new(DVec3::new(0.0, 0.0, 6.0), DVec3::ZERO, 40.0));
    let (a, b) = (
        draw(&union, &scene, 64, 48, 1.0, Method::Progressive),
        draw(&written, &scene, 64, 48, 1.0, Method::Progressive),
    );
    assert_eq!(a.hit, b.hit);
    // A part without colour takes the file's; one without a highlight is matte.
    let matte = "bounds [-2, -1.2, -1.2] .. [2, 1.2, 1.2]; color [0.1, 0.9, 0.1]; \
                 part right = length(p - [0.6, 0, 0]) - 0.9 specular 0; \
                 part left = length(p + [0.6, 0, 0]) - 0.9 specular 1;";
    let [_, glossy, plain] = hit_colours(matte, DVec3::new(0.0, 0.0, 6.0));
    assert!(
        plain[1] > 3.0 * plain[0] && glossy[1] > 3.0 * glossy[0],
        "{plain:?} {glossy:?}"
    );
    assert!(
        glossy[0] > plain[0] + 2.0,
        "a highlight adds white: {plain:?} {glossy:?}"
    );
}

/// Without a camera statement, the default view frames the surface: its
/// hit pixels span at least 70 % of the image's smaller side, on every
/// example (each with its camera removed). Noise hypertextures are held to
/// 60 % for now: the intervals of noise are loose, so the cells where f may
/// vanish reach well beyond the surface (the noisy sphere spans 67 %).
#[test]
fn the_default_view_frames_the_surface() {
    let files = example_files();
    let (w, h) = (64u32, 48u32);
    let (mut spans, mut narrow) = (Vec::new(), 0);
    for path in files {
        let mut s = compile_source(&std::fs::read_to_string(&path).unwrap()).unwrap();
        s.camera = None;
        let out = draw(&s, &scene_of(&s, w, h), w, h, bound(&s), Method::Progressive);
        let hits: Vec<(u32, u32)> = (0..out.hit.len())
            .filter(|&i| out.hit[i])
            .map(|i| (i as u32 % w, i as u32 / w))
            .collect();
        let extent = |c: fn(&(u32, u32)) -> u32| {
            let v: Vec<u32> = hits.iter().map(c).collect();
            v.iter().max().map_or(0, |m| m + 1 - v.iter().min().unwrap())
        };
        let span = f64::from(extent(|p| p.0).max(extent(|p| p.1))) / f64::from(w.min(h));
        spans.push(format!("{}: {span:.2}", path.file_name().unwrap().to_string_lossy()));
        let noise = s.tape.ops().iter().any(|op| matches!(op, imp::tape::Op::Noise { .. }));
        narrow += usize::from(span < if noise { 0.6 } else { 0.7 });
    }
    assert_eq!(narrow, 0, "{}", spans.join(", "));
}
