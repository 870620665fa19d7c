//! `imp view` in a real window: under Xvfb, screenshots taken with ImageMagick's
//! `import` show the surface, then the edit once the file is saved. Skipped,
//! with a note, where `Xvfb` or `import` is not installed (CI installs them:
//! `apt-get install xvfb imagemagick libx11-6 libxcursor1`).

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SPHERE: &str = "\
bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5];
surface x^2 + y^2 + z^2 - 1;
camera eye [0, 1.2, 4] target [0, 0, 0] fov 40;
color [0.85, 0.55, 0.35];
background [0.1, 0.1, 0.11];
";

fn installed(tool: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(tool).is_file()))
}

/// A child process killed and reaped on drop.
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts Xvfb on a free display (it picks one and tells us through -displayfd).
fn xvfb() -> (Reaped, String) {
    let mut child = Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "640x480x24",
            "-br",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("Xvfb starts");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("Xvfb reports its display");
    let display = format!(":{}", line.trim());
    (Reaped(child), display)
}

/// An RGB screenshot of the whole screen.
struct Shot {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Shot {
    fn take(display: &str) -> Shot {
        let out = Command::new("import")
            .args(["-window", "root", "-depth", "8", "ppm:-"])
            .env("DISPLAY", display)
            .output()
            .expect("import runs");
        assert!(
            out.status.success(),
            "import failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        parse_ppm(&out.stdout).expect("a binary PPM")
    }

    fn px(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.width + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The bounding box of the window: the root is black (-br), the window is not.
    fn window(&self) -> Option<(usize, usize, usize, usize)> {
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for y in 0..self.height {
            for x in 0..self.width {
                if self.px(x, y) != [0, 0, 0] {
                    (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
                }
            }
        }
        (x0 <= x1).then_some((x0, y0, x1 + 1, y1 + 1))
    }

    /// The mean colour of the 9 x 9 pixels at the centre of the window.
    fn centre(&self) -> Option<[f64; 3]> {
        let (x0, y0, x1, y1) = self.window()?;
        let (cx, cy) = ((x0 + x1) / 2, (y0 + y1) / 2);
        let mut sum = [0.0; 3];
        for y in cy - 4..=cy + 4 {
            for x in cx - 4..=cx + 4 {
                let p = self.px(x, y);
                (0..3).for_each(|i| sum[i] += f64::from(p[i]) / 81.0);
            }
        }
        Some(sum)
    }

    /// Pixels of the window that are not the background colour (the surface).
    fn surface_pixels(&self) -> usize {
        let Some((x0, y0, x1, y1)) = self.window() else {
            return 0;
        };
        let bg = self.px(x0 + 1, y0 + 1);
        (y0..y1)
            .flat_map(|y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let p = self.px(x, y);
                (0..3).any(|i| p[i].abs_diff(bg[i]) > 6)
            })
            .count()
    }
}

fn ppm(s: &Shot) -> Vec<u8> {
    let mut v = format!("P6\n{} {}\n255\n", s.width, s.height).into_bytes();
    v.extend_from_slice(&s.rgb);
    v
}

fn parse_ppm(data: &[u8]) -> Option<Shot> {
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while data.get(i)?.is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        while !data.get(i)?.is_ascii_whitespace() {
            i += 1;
        }
        fields.push(std::str::from_utf8(&data[start..i]).ok()?.to_string());
    }
    let (width, height): (usize, usize) = (fields[1].parse().ok()?, fields[2].parse().ok()?);
    let rgb = data.get(i + 1..i + 1 + 3 * width * height)?.to_vec();
    (fields[0] == "P6" && fields[3] == "255").then_some(Shot { width, height, rgb })
}

/// Screenshots until `ok` holds and the screen stops changing (the render is done).
fn settle(display: &str, what: &str, ok: impl Fn(&Shot) -> bool) -> Shot {
    let start = Instant::now();
    let mut last: Option<Shot> = None;
    loop {
        let shot = Shot::take(display);
        if ok(&shot) && last.as_ref().is_some_and(|l| l.rgb == shot.rgb) {
            return shot;
        }
        if start.elapsed() > Duration::from_secs(6) {
            std::fs::write(temp_dir().join("timeout.ppm"), ppm(&shot)).unwrap();
            panic!(
                "timed out waiting for {what}: centre {:?}, window {:?}",
                shot.centre(),
                shot.window()
            );
        }
        last = Some(shot);
        std::thread::sleep(Duration::from_millis(250));
    }
}

fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("imp-view-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn view(file: &Path, display: Option<&str>, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_imp"));
    c.arg("view").arg(file).args(extra);
    match display {
        Some(d) => c.env("DISPLAY", d),
        None => c.env_remove("DISPLAY"),
    };
    c
}

#[test]
fn the_window_shows_the_surface_and_follows_edits() {
    if !installed("Xvfb") || !installed("import") {
        println!("note: skipped: needs Xvfb and ImageMagick's import (apt-get install xvfb imagemagick)");
        return;
    }
    let (_x, display) = xvfb();
    let dir = temp_dir();
    let file = dir.join("sphere.imp");
    std::fs::write(&file, SPHERE).unwrap();
    let viewer = view(&file, Some(&display), &["--size", "320x240", "--quit-after", "8"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("imp view starts");
    let mut viewer = Reaped(viewer);
    let orange = |c: [f64; 3]| c[0] > c[2] + 60.0 && c[0] > 120.0;
    let blue = |c: [f64; 3]| c[2] > c[0] + 60.0 && c[2] > 120.0;
    let before = settle(&display, "the orange sphere", |s| s.centre().is_some_and(orange));
    let (x0, y0, x1, y1) = before.window().unwrap();
    assert_eq!((x1 - x0, y1 - y0), (320, 240), "the window has the asked size");
    let area_before = before.surface_pixels();
    assert!(area_before > 5_000, "the sphere covers {area_before} pixels");

    // A bad edit keeps the last good image; a good one shows at once.
    std::fs::write(&file, SPHERE.replace("- 1;", "- ;")).unwrap();
    std::thread::sleep(Duration::from_millis(600));
    assert!(
        Shot::take(&display).centre().is_some_and(orange),
        "the last good image stays"
    );
    let edited = SPHERE
        .replace("- 1;", "- 1.69;")
        .replace("[0.85, 0.55, 0.35]", "[0.3, 0.5, 0.9]");
    std::fs::write(&file, edited).unwrap();
    let after = settle(&display, "the blue sphere", |s| s.centre().is_some_and(blue));
    let area_after = after.surface_pixels();
    assert!(
        area_after as f64 > 1.4 * area_before as f64,
        "a radius 1.3 sphere covers more: {area_before} -> {area_after}"
    );

    let status = viewer.0.wait().expect("imp view exits");
    let mut err = String::new();
    viewer.0.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(status.success(), "exit {status}: {err}");
    assert!(err.contains("sphere.imp:2:"), "the error names the line: {err}");
    assert!(err.contains('^') && !err.contains("panicked"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_a_display_it_exits_with_a_clear_message() {
    let dir = temp_dir();
    let file = dir.join("no-display.imp");
    std::fs::write(&file, SPHERE).unwrap();
    let out = view(&file, None, &["--quit-after", "1"])
        .output()
        .expect("imp view runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("DISPLAY") && !err.contains("panicked"), "{err}");
    let out = view(&file, Some(":9999"), &["--quit-after", "1"])
        .output()
        .expect("imp view runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("cannot open a window") && !err.contains("panicked"),
        "{err}"
    );
    let _ = std::fs::remove_file(&file);
}
