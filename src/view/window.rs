//! The window loop: shows the latest frame, follows the file, handles input.

/// `eprintln!` that drops a failed write: the viewer's messages go to a
/// terminal that may be gone (`eprintln!` would panic on a closed pipe).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

use super::load::{load_file, BoundCache, Loaded, Overrides};
use super::orbit::{Orbit, DRAG_DEG_PER_PIXEL, KEY_STEP_DEG};
use super::regions::Regions;
use super::reload::{Loader, Watcher};
use super::worker::{Setup, Shown, Worker};
use super::{ViewError, ViewOptions, KEYS};
use crate::render::{scene_of, write_png, RenderOptions, Scene};
use image::RgbImage;
use minifb::{Key, KeyRepeat, MouseButton, MouseMode, Window, WindowOptions};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

/// Window updates per second asked of minifb.
const TARGET_FPS: usize = 60;
/// Anti-aliasing factor A switches on.
const AA_ON: u32 = 3;
/// Colour of the window before the first frame (0RGB).
const EMPTY: u32 = 0x0010_1012;

/// What started the render whose first frame is awaited, for `--timings`.
#[derive(Clone, Copy)]
enum Cause {
    Reload { saved: SystemTime, load_s: f64 },
    Camera { at: Instant },
}

/// Frame-rate counters while refining, for `--timings`.
#[derive(Default)]
struct Rate {
    updates: u64,
    images: u64,
    seconds: f64,
}

/// The viewer's state besides the window.
struct Viewer {
    opts: ViewOptions,
    name: String,
    loaded: Arc<Loaded>,
    /// The scene as the file gives it (R goes back to its camera).
    file_scene: Scene,
    orbit: Orbit,
    aa: u32,
    regions: Regions,
    worker: Worker,
    next_id: u64,
    /// The render of the latest request and what caused it.
    awaited: Option<(u64, Cause)>,
    shown: Option<Shown>,
    error: Option<String>,
    /// Orbit drag in progress: the last mouse position.
    orbit_from: Option<(f32, f32)>,
    left_was_down: bool,
    right_was_down: bool,
    quit: bool,
    rate: Rate,
    /// The time and parameters the file is loaded with (`[`, `]`, `,`, `.` change them).
    inputs: crate::compile::Inputs,
    /// Whether `inputs` changed since the last load was asked for.
    inputs_changed: bool,
    /// The parameter `,` and `.` step (`P` selects the next).
    selected_param: usize,
}

/// The value of `p` moved by `sign` steps of [`PARAM_STEPS`] to its range
/// (or to its size, at least 1, without one), kept in its range.
fn stepped(p: &crate::compile::Param, sign: f64) -> f64 {
    let step = match p.range {
        Some((lo, hi)) if hi > lo => (hi - lo) / PARAM_STEPS,
        _ => p.value.abs().max(1.0) / PARAM_STEPS,
    };
    let (lo, hi) = p.range.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
    (p.value + sign * step).clamp(lo, hi)
}

/// How far `[` and `]` move the time `t`.
const TIME_STEP: f64 = 0.05;

/// `,` and `.` move a parameter by its range over this many steps.
const PARAM_STEPS: f64 = 20.0;

/// Opens the window and runs until it is closed (or `quit_after` passes).
pub fn run(opts: ViewOptions) -> Result<(), ViewError> {
    let mut cache = BoundCache::default();
    let over = Overrides {
        bounds: opts.bounds,
        lipschitz: opts.lipschitz,
        inputs: opts.inputs.clone(),
        camera: opts.camera,
    };
    let loaded = load_file(&opts.path, &over, &mut cache).map_err(|e| ViewError::Load(e.message))?;
    if let Some(w) = &loaded.warning {
        say!("{w}");
    }
    RenderOptions::new(opts.width, opts.height, loaded.lipschitz)
        .validate()
        .map_err(|e| ViewError::Usage(e.to_string()))?;
    check_display()?;
    let name = opts
        .path
        .file_name()
        .map_or_else(|| opts.path.display().to_string(), |n| n.to_string_lossy().into_owned());
    let (w, h) = (opts.width as usize, opts.height as usize);
    let mut window = Window::new(&format!("imp view: {name}"), w, h, WindowOptions::default())
        .map_err(|e| ViewError::NoDisplay(format!("cannot open a window: {e}")))?;
    window.set_target_fps(TARGET_FPS);
    let spawn_error = |e: std::io::Error| ViewError::Window(format!("cannot start a thread: {e}"));
    let worker = Worker::spawn().map_err(spawn_error)?;
    let loader = Loader::spawn(&opts.path, over, cache).map_err(spawn_error)?;
    let mut watcher = Watcher::new(&opts.path);
    let file_scene = scene_of(&loaded.surface, opts.width, opts.height);
    let mut v = Viewer {
        orbit: Orbit::new(&file_scene.camera),
        file_scene,
        loaded: Arc::new(loaded),
        name,
        aa: 1,
        regions: Regions::default(),
        worker,
        next_id: 0,
        awaited: None,
        shown: None,
        error: None,
        orbit_from: None,
        left_was_down: false,
        right_was_down: false,
        quit: false,
        rate: Rate::default(),
        inputs: opts.inputs.clone(),
        inputs_changed: false,
        selected_param: 0,
        opts,
    };
    v.restart(None);
    let start = Instant::now();
    let mut buffer = vec![EMPTY; w * h];
    let mut title = String::new();
    let mut last_update = Instant::now();
    while window.is_open() && !v.quit && v.opts.quit_after.is_none_or(|q| start.elapsed() < q) {
        if let Some(saved) = watcher.poll() {
            loader.request(saved, &v.inputs);
        }
        if std::mem::take(&mut v.inputs_changed) {
            loader.request(SystemTime::now(), &v.inputs);
        }
        if let Some(r) = loader.try_result() {
            match r.result {
                Ok(l) => v.reloaded(l, r.saved),
                Err(e) => {
                    say!("{}", e.message.trim_end());
                    v.error = Some(e.line);
                }
            }
        }
        if let Some(e) = v.worker.take_error() {
            say!("error: {e}");
            v.error = Some(e);
        }
        if !v.worker.alive() {
            return Err(ViewError::Window("the render thread stopped".into()));
        }
        v.input(&window);
        let refining = v.shown.as_ref().is_none_or(|s| !s.complete);
        if let Some(f) = v.worker.take_frame() {
            v.new_frame(f, refining);
        }
        if let Some(s) = &v.shown {
            buffer.copy_from_slice(&s.pixels);
        }
        v.regions.draw(&mut buffer, v.opts.width, v.opts.height);
        let t = v.title();
        if t != title {
            window.set_title(&t);
            title = t;
        }
        window
            .update_with_buffer(&buffer, w, h)
            .map_err(|e| ViewError::Window(e.to_string()))?;
        let dt = last_update.elapsed().as_secs_f64();
        last_update = Instant::now();
        if refining {
            v.rate.updates += 1;
            v.rate.seconds += dt;
        }
    }
    if v.opts.timings && v.rate.seconds > 0.0 {
        let r = &v.rate;
        say!(
            "timings: while refining, {} window updates in {:.2} s ({:.1} fps), {} new images ({:.1} per s)",
            r.updates,
            r.seconds,
            r.updates as f64 / r.seconds,
            r.images,
            r.images as f64 / r.seconds
        );
    }
    Ok(())
}

/// Fails early, with a clear message, where X11 has no display to talk to.
fn check_display() -> Result<(), ViewError> {
    if cfg!(all(unix, not(target_os = "macos"))) && std::env::var_os("DISPLAY").is_none_or(|d| d.is_empty()) {
        return Err(ViewError::NoDisplay(
            "no display: DISPLAY is not set; `imp view` needs an X11 display (for example, run it under xvfb-run)"
                .into(),
        ));
    }
    Ok(())
}

impl Viewer {
    /// Starts a new render of the current surface, camera, regions and AA.
    fn restart(&mut self, cause: Option<Cause>) {
        self.next_id += 1;
        let mut scene = self.file_scene.clone();
        scene.camera = self.orbit.camera();
        self.worker.render(Setup {
            loaded: self.loaded.clone(),
            scene,
            width: self.opts.width,
            height: self.opts.height,
            aa: self.aa,
            regions: self.regions.rects().to_vec(),
            id: self.next_id,
        });
        self.awaited = cause.map(|c| (self.next_id, c));
    }

    /// Takes a new version of the file. The user's camera stays unless the
    /// file's camera changed.
    fn reloaded(&mut self, loaded: Loaded, saved: SystemTime) {
        if let Some(w) = &loaded.warning {
            say!("{w}");
        }
        let load_s = loaded.compile_s + loaded.bound_s;
        let scene = scene_of(&loaded.surface, self.opts.width, self.opts.height);
        if scene.camera != self.file_scene.camera {
            self.orbit = Orbit::new(&scene.camera);
        }
        self.file_scene = scene;
        self.loaded = Arc::new(loaded);
        self.error = None;
        self.restart(Some(Cause::Reload { saved, load_s }));
    }

    fn new_frame(&mut self, f: Shown, refining: bool) {
        if refining {
            self.rate.images += 1;
        }
        if let Some((id, cause)) = self.awaited {
            if f.id == id {
                self.awaited = None;
                if self.opts.timings {
                    report(cause);
                }
            }
        }
        self.shown = Some(f);
    }

    /// Moves the time `t` by `sign` steps and reloads.
    fn step_time(&mut self, sign: f64) {
        self.inputs.time += sign * TIME_STEP;
        self.inputs_changed = true;
        say!("t = {}", crate::json::Number(self.inputs.time));
    }

    /// Selects the file's next parameter for `,` and `.`.
    fn select_next_param(&mut self) {
        let params = &self.loaded.surface.params;
        match params.is_empty() {
            true => say!("the file has no `param`"),
            false => {
                self.selected_param = (self.selected_param + 1) % params.len();
                let p = &params[self.selected_param];
                say!("param {} = {}", p.name, crate::json::Number(p.value));
            }
        }
    }

    /// Moves the selected parameter by `sign` steps (a twentieth of its
    /// range, or of its size without one), within its range, and reloads.
    fn step_param(&mut self, sign: f64) {
        let Some(p) = self.loaded.surface.params.get(self.selected_param) else {
            say!("the file has no `param`");
            return;
        };
        let value = stepped(p, sign);
        self.inputs.params.retain(|(n, _)| *n != p.name);
        self.inputs.params.push((p.name.clone(), value));
        self.inputs_changed = true;
        say!("param {} = {}", p.name, crate::json::Number(value));
    }

    fn move_camera(&mut self) {
        self.restart(Some(Cause::Camera { at: Instant::now() }));
    }

    fn input(&mut self, window: &Window) {
        let (w, h) = (self.opts.width, self.opts.height);
        let mut moved = false;
        for key in window.get_keys_pressed(KeyRepeat::Yes) {
            match key {
                Key::Left => self.orbit.turn(-KEY_STEP_DEG, 0.0),
                Key::Right => self.orbit.turn(KEY_STEP_DEG, 0.0),
                Key::Up => self.orbit.turn(0.0, KEY_STEP_DEG),
                Key::Down => self.orbit.turn(0.0, -KEY_STEP_DEG),
                Key::Equal | Key::NumPadPlus => self.orbit.zoom(1.0),
                Key::Minus | Key::NumPadMinus => self.orbit.zoom(-1.0),
                Key::LeftBracket => self.step_time(-1.0),
                Key::RightBracket => self.step_time(1.0),
                Key::Comma => self.step_param(-1.0),
                Key::Period => self.step_param(1.0),
                _ => continue,
            }
            if matches!(key, Key::LeftBracket | Key::RightBracket | Key::Comma | Key::Period) {
                continue;
            }
            moved = true;
        }
        for key in window.get_keys_pressed(KeyRepeat::No) {
            match key {
                Key::Escape => self.clear_regions(),
                Key::R => {
                    self.orbit = Orbit::new(&self.file_scene.camera);
                    moved = true;
                }
                Key::A => {
                    self.aa = if self.aa > 1 { 1 } else { AA_ON };
                    self.restart(None);
                }
                Key::S => self.save(),
                Key::P => self.select_next_param(),
                Key::H => say!("{KEYS}"),
                Key::Q => self.quit = true,
                _ => {}
            }
        }
        if let Some((_, dy)) = window.get_scroll_wheel() {
            if dy != 0.0 {
                self.orbit.zoom(f64::from(dy.signum()));
                moved = true;
            }
        }
        let pos = window.get_mouse_pos(MouseMode::Clamp);
        let left = window.get_mouse_down(MouseButton::Left);
        let modifier = [Key::LeftShift, Key::RightShift, Key::LeftCtrl, Key::RightCtrl]
            .iter()
            .any(|&k| window.is_key_down(k));
        match (self.left_was_down, left, pos) {
            (false, true, Some(p)) if modifier => self.orbit_from = Some(p),
            (false, true, Some(p)) => self.regions.press(p),
            (true, true, Some(p)) => {
                if let Some(from) = self.orbit_from {
                    let (dx, dy) = (f64::from(p.0 - from.0), f64::from(p.1 - from.1));
                    if dx != 0.0 || dy != 0.0 {
                        self.orbit.turn(-dx * DRAG_DEG_PER_PIXEL, dy * DRAG_DEG_PER_PIXEL);
                        self.orbit_from = Some(p);
                        moved = true;
                    }
                } else {
                    self.regions.drag(p);
                }
            }
            (true, false, _) => {
                let orbiting = self.orbit_from.take().is_some();
                if !orbiting {
                    if let Some(p) = pos {
                        self.regions.drag(p);
                    }
                    if self.regions.release(w, h) {
                        self.worker.set_regions(self.regions.rects().to_vec());
                    }
                }
            }
            _ => {}
        }
        self.left_was_down = left;
        let right = window.get_mouse_down(MouseButton::Right);
        if right && !self.right_was_down {
            self.clear_regions();
        }
        self.right_was_down = right;
        if moved {
            self.move_camera();
        }
    }

    fn clear_regions(&mut self) {
        if self.regions.clear() {
            self.worker.set_regions(Vec::new());
        }
    }

    /// Saves the latest frame (without region outlines) beside the file.
    fn save(&self) {
        let Some(s) = &self.shown else {
            say!("nothing to save yet");
            return;
        };
        let raw: Vec<u8> = s
            .pixels
            .iter()
            .flat_map(|&p| [(p >> 16) as u8, (p >> 8) as u8, p as u8])
            .collect();
        let Some(image) = RgbImage::from_raw(self.opts.width, self.opts.height, raw) else {
            return;
        };
        let path = save_path(&self.opts.path);
        match write_png(&path, &image) {
            Ok(()) => say!("saved {}", path.display()),
            Err(e) => say!("error: {e}"),
        }
    }

    fn title(&self) -> String {
        title(
            &self.name,
            self.shown.as_ref(),
            self.error.as_deref(),
            self.aa,
            self.regions.rects().len(),
        )
    }
}

/// Prints how long the render took to show its first preview.
fn report(cause: Cause) {
    match cause {
        Cause::Reload { saved, load_s } => {
            let ms = SystemTime::now()
                .duration_since(saved)
                .unwrap_or(Duration::ZERO)
                .as_secs_f64()
                * 1e3;
            say!(
                "timings: reload: first preview {ms:.1} ms after the save (load {:.1} ms)",
                load_s * 1e3
            );
        }
        Cause::Camera { at } => {
            say!(
                "timings: camera: first preview {:.1} ms after the move",
                at.elapsed().as_secs_f64() * 1e3
            );
        }
    }
}

/// `DIR/STEM-N.png` beside `file`, with the first N not taken.
fn save_path(file: &Path) -> PathBuf {
    let stem = file
        .file_stem()
        .map_or("imp".into(), |s| s.to_string_lossy().into_owned());
    let dir = file.parent().unwrap_or(Path::new(""));
    (1u32..)
        .map(|n| dir.join(format!("{stem}-{n}.png")))
        .find(|p| !p.exists())
        .unwrap_or_else(|| dir.join(format!("{stem}.png")))
}

/// The window title: file, pass, % converged, time; or the latest error.
fn title(name: &str, shown: Option<&Shown>, error: Option<&str>, aa: u32, regions: usize) -> String {
    if let Some(e) = error {
        return format!("imp view: {name} | error: {}", e.lines().next().unwrap_or(""));
    }
    let Some(s) = shown else {
        return format!("imp view: {name} | starting");
    };
    let mut t = format!(
        "imp view: {name} | pass {} | {:.0}% converged | {:.1} s",
        s.pass,
        100.0 * s.converged,
        s.elapsed_s
    );
    if s.complete {
        t.push_str(" | done");
    }
    if aa > 1 {
        t.push_str(&format!(" | AA {aa}x{aa}"));
    }
    if regions > 0 {
        t.push_str(&format!(" | {regions} region{}", if regions == 1 { "" } else { "s" }));
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn param_steps_are_a_twentieth_of_the_range_and_stay_in_it() {
        let p = |value, range| crate::compile::Param {
            name: "r".into(),
            value,
            default: value,
            range,
        };
        assert!((stepped(&p(0.5, Some((0.0, 2.0))), 1.0) - 0.6).abs() < 1e-12);
        assert_eq!(stepped(&p(1.95, Some((0.0, 2.0))), 1.0), 2.0);
        assert_eq!(stepped(&p(0.0, Some((0.0, 2.0))), -1.0), 0.0);
        assert!((stepped(&p(40.0, None), -1.0) - 38.0).abs() < 1e-12);
        assert!((stepped(&p(0.0, None), 1.0) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn titles_show_progress_or_the_error() {
        let s = Shown {
            pixels: Vec::new(),
            id: 1,
            pass: 7,
            converged: 0.426,
            elapsed_s: 1.25,
            complete: false,
        };
        assert_eq!(
            title("a.imp", Some(&s), None, 1, 0),
            "imp view: a.imp | pass 7 | 43% converged | 1.2 s"
        );
        let done = Shown { complete: true, ..s };
        let t = title("a.imp", Some(&done), None, 3, 2);
        assert!(t.ends_with("| done | AA 3x3 | 2 regions"), "{t}");
        let t = title("a.imp", Some(&done), Some("a.imp:2:5: expected `;`\nmore"), 1, 0);
        assert_eq!(t, "imp view: a.imp | error: a.imp:2:5: expected `;`");
        assert!(title("a.imp", None, None, 1, 0).ends_with("starting"));
    }

    #[test]
    fn saves_go_beside_the_file_without_overwriting() {
        let dir = std::env::temp_dir().join(format!("imp-view-save-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("shape.imp");
        assert_eq!(save_path(&file), dir.join("shape-1.png"));
        std::fs::write(dir.join("shape-1.png"), b"x").unwrap();
        assert_eq!(save_path(&file), dir.join("shape-2.png"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
