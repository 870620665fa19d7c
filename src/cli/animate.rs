//! `imp animate`: a numbered PNG sequence over the time `t` and a
//! turntable, and an animated PNG of it; resumable, and one frame at a
//! time (`--frame K`) for render farms.

use super::input::{compile_with_inputs, finite_numbers, read_text};
use super::render::{choose_bound, warn_of, ImageArgs};
use super::{CliError, SurfaceArgs};
use crate::cache::Cache;
use crate::compile::Inputs;
use crate::json::Json;
use crate::render::{render, scene_of, stage_bytes, stage_png, stage_text, RenderError, TapeField};
use rayon::prelude::*;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Most frames of one animation.
const MAX_FRAMES: u32 = 1_000_000;

/// Arguments of `imp animate`.
#[derive(clap::Args, Debug)]
pub struct AnimateArgs {
    #[command(flatten)]
    surface: SurfaceArgs,
    /// The directory of the frames (`frame_00001.png` ...) and of `animation.png`.
    #[arg(short, long)]
    output: PathBuf,
    /// How many frames.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=i64::from(MAX_FRAMES)))]
    frames: u32,
    /// The time `t` of the first and the last frame, A,B (default 0,1; or
    /// `--time` for every frame).
    #[arg(long, value_name = "A,B", value_parser = parse_time_range, allow_hyphen_values = true)]
    time_range: Option<(f64, f64)>,
    /// Turn the scene this many degrees about the vertical axis over the
    /// animation, as on a turntable (360: a loop whose last frame leads
    /// back to the first).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_degrees)]
    turntable: Option<f64>,
    /// Frames per second of the animated PNG.
    #[arg(long, default_value_t = 24, value_parser = clap::value_parser!(u16).range(1..=1000))]
    fps: u16,
    /// Render only frame K (from 1), for a farm; the animated PNG is made
    /// by a run without it once every frame is there.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..=i64::from(MAX_FRAMES)))]
    frame: Option<u32>,
    #[command(flatten)]
    image: ImageArgs,
}

fn parse_time_range(s: &str) -> Result<(f64, f64), String> {
    let [a, b] = finite_numbers(s, "a time range is two", "A,B")?;
    Ok((a, b))
}

fn parse_degrees(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(d) if d.is_finite() => Ok(d),
        _ => Err(format!("a turn is a finite number of degrees, found `{s}`")),
    }
}

impl AnimateArgs {
    /// The time of frame `k` (from 1): the range's ends at the first and
    /// the last frame, evenly between.
    fn time_of(&self, k: u32) -> f64 {
        let (a, b) = match (self.time_range, self.surface.time) {
            (Some(range), _) => range,
            (None, Some(t)) => (t, t),
            (None, None) => (0.0, 1.0),
        };
        match self.frames {
            1 => a,
            n => a + (b - a) * f64::from(k - 1) / f64::from(n - 1),
        }
    }

    /// The turn of frame `k` in degrees: a loop, so frame `N + 1` would be
    /// the whole turn.
    fn turn_of(&self, k: u32) -> f64 {
        self.turntable.unwrap_or(0.0) * f64::from(k - 1) / f64::from(self.frames)
    }

    /// What makes the frames: a directory holding another animation's
    /// frames is not resumed with these.
    fn manifest(&self) -> Json {
        let params: Vec<String> = self.surface.params.iter().map(|(n, v)| format!("{n}={v}")).collect();
        let (a, b) = (self.time_of(1), self.time_of(self.frames));
        Json::obj([
            ("format", Json::Str("imp-animation-1".into())),
            ("file", Json::Str(self.surface.file.clone())),
            ("frames", Json::Num(f64::from(self.frames))),
            ("time_from", Json::Num(a)),
            ("time_to", Json::Num(b)),
            ("turntable", Json::Num(self.turntable.unwrap_or(0.0))),
            ("params", Json::Str(params.join(" "))),
            ("bounds", Json::Str(format!("{:?}", self.surface.bounds))),
            ("image", Json::Str(format!("{:?}", self.image.without_cache()))),
        ])
    }
}

/// The path of frame `k`.
fn frame_path(dir: &Path, k: u32) -> PathBuf {
    dir.join(format!("frame_{k:05}.png"))
}

/// Renders the frames not yet in the directory, then the animated PNG;
/// exit 0, or 2 on errors.
pub fn run(mut a: AnimateArgs) -> Result<u8, CliError> {
    if a.time_range.is_some() && a.surface.time.is_some() {
        return Err(CliError::Usage(
            "--time and --time-range: give one (a still time, or a range)".into(),
        ));
    }
    if let Some(k) = a.frame.filter(|&k| k > a.frames) {
        return Err(CliError::Usage(format!(
            "--frame {k} is past the last of --frames {}",
            a.frames
        )));
    }
    let text = read_text(&a.surface.file)?;
    if a.image.cache().is_none() && !moves(&a, &text)? {
        // Every frame has the same surface, so the same bound and grid of
        // local bounds: the first frames compute them, the others load them.
        a.image.shared_cache = Some(Cache::in_memory());
    }
    let a = a;
    let dir = &a.output;
    prepare_dir(dir, &a.manifest())?;
    let cancel = Arc::new(AtomicBool::new(false));
    {
        let c = cancel.clone();
        // Ctrl-C stops the frame being rendered; finished frames stay.
        let _ = ctrlc::set_handler(move || c.store(true, Ordering::SeqCst));
    }
    let start = Instant::now();
    let todo: Vec<u32> = match a.frame {
        Some(k) => vec![k],
        None => (1..=a.frames).collect(),
    };
    let progress = std::io::stderr().is_terminal();
    let finished = AtomicUsize::new(0);
    // Frames render side by side, as a frame's own serial parts (compiling,
    // the bound's search, the PNG) would leave threads idle; each frame is
    // the same whatever else runs.
    let outcomes: Vec<Result<Outcome, CliError>> = todo
        .par_iter()
        .map(|&k| {
            let outcome = match frame_path(dir, k).is_file() {
                true => Ok(Outcome::There),
                false => render_frame(&a, &text, k, &cancel),
            };
            let n = finished.fetch_add(1, Ordering::Relaxed) + 1;
            if progress {
                errout!(
                    "\r  {n:>5} of {} frames  {:>7.1} s",
                    todo.len(),
                    start.elapsed().as_secs_f64()
                );
            }
            outcome
        })
        .collect();
    let outcomes = outcomes.into_iter().collect::<Result<Vec<_>, _>>()?;
    let count = |o: Outcome| outcomes.iter().filter(|&&x| x == o).count();
    let rendered = count(Outcome::Rendered);
    if outcomes.contains(&Outcome::Stopped) {
        errln!(
            "\nstopped: {} of {} frames are in {}; run the same command again to go on",
            rendered + count(Outcome::There),
            todo.len(),
            dir.display()
        );
        return Ok(1);
    }
    if progress {
        errout!("\n");
    }
    let there = todo.len() - rendered;
    if a.frame.is_none() {
        write_animation(dir, a.frames, a.fps)?;
    }
    errln!(
        "{} in {} ({rendered} rendered, {there} already there){} in {:.1} s",
        match todo.len() {
            1 => "1 frame".to_string(),
            n => format!("{n} frames"),
        },
        dir.display(),
        if a.frame.is_none() { " and animation.png" } else { "" },
        start.elapsed().as_secs_f64()
    );
    Ok(0)
}

/// Creates `dir` or checks that it holds frames of this same animation,
/// and writes its manifest.
fn prepare_dir(dir: &Path, manifest: &Json) -> Result<(), CliError> {
    let io = |e: std::io::Error| CliError::Io(format!("{}: {e}", dir.display()));
    if dir.exists() && !dir.is_dir() {
        return Err(CliError::Usage(format!("-o {}: not a directory", dir.display())));
    }
    std::fs::create_dir_all(dir).map_err(io)?;
    let path = dir.join("animation.json");
    let text = format!("{manifest}\n");
    match std::fs::read_to_string(&path) {
        Ok(old) if old == text => Ok(()),
        Ok(_) => Err(CliError::Usage(format!(
            "{} holds the frames of another animation (its animation.json differs): give another directory, \
             or empty this one",
            dir.display()
        ))),
        Err(_) => {
            let render_io = |e: RenderError| CliError::Io(e.to_string());
            stage_text(&path, &text).map_err(render_io)?.commit().map_err(render_io)
        }
    }
}

/// What became of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Outcome {
    /// It was in the directory already.
    There,
    /// It was rendered and written.
    Rendered,
    /// Ctrl-C stopped it: nothing was written.
    Stopped,
}

/// Whether the animation's surface changes from frame to frame (it uses
/// the time, over a range of times).
fn moves(a: &AnimateArgs, text: &str) -> Result<bool, CliError> {
    let inputs = Inputs {
        time: a.time_of(1),
        params: a.surface.params.clone(),
    };
    let loaded = compile_with_inputs(&a.surface.file, text, a.surface.bounds, &inputs)?;
    Ok(loaded.surface.uses_time && a.time_of(1) != a.time_of(a.frames))
}

/// Renders frame `k` and writes it (atomically).
fn render_frame(a: &AnimateArgs, text: &str, k: u32, cancel: &Arc<AtomicBool>) -> Result<Outcome, CliError> {
    if cancel.load(Ordering::SeqCst) {
        return Ok(Outcome::Stopped);
    }
    let inputs = Inputs {
        time: a.time_of(k),
        params: a.surface.params.clone(),
    };
    let mut loaded = compile_with_inputs(&a.surface.file, text, a.surface.bounds, &inputs)?;
    a.image.camera.apply(&mut loaded.surface)?;
    if k == 1 && !loaded.surface.uses_time && a.turntable.is_none() && a.frames > 1 {
        errln!(
            "warning: {} does not use the time t, and there is no --turntable: every frame is the same",
            loaded.name
        );
    }
    let chosen = choose_bound(&a.image, &loaded, None)?;
    let field = TapeField::new(&loaded.surface);
    let (w, h) = a.image.size;
    let scene = scene_of(&loaded.surface, w, h).turned(a.turn_of(k));
    let mut opts = a.image.options(&loaded.surface, chosen.value);
    opts.cancel = Some(cancel.clone());
    let out = render(&field, &scene, &opts, None).map_err(|e| CliError::Usage(e.to_string()))?;
    if !out.stats.complete {
        return Ok(Outcome::Stopped);
    }
    warn_of(&out, &loaded.surface, &a.image);
    let io = |e: RenderError| CliError::Io(e.to_string());
    stage_png(&frame_path(&a.output, k), &out.image)
        .map_err(io)?
        .commit()
        .map_err(io)?;
    Ok(Outcome::Rendered)
}

/// Writes `animation.png`, an animated PNG of the `frames` frames in `dir`
/// at `fps`, looping.
fn write_animation(dir: &Path, frames: u32, fps: u16) -> Result<(), CliError> {
    let png_error = |e: png::EncodingError| CliError::Io(format!("animation.png: {e}"));
    let read = |k: u32| {
        let path = frame_path(dir, k);
        image::open(&path)
            .map(|i| i.to_rgb8())
            .map_err(|e| CliError::Io(format!("{}: {e}", path.display())))
    };
    let first = read(1)?;
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, first.width(), first.height());
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_animated(frames, 0).map_err(png_error)?;
    enc.set_frame_delay(1, fps).map_err(png_error)?;
    let mut writer = enc.write_header().map_err(png_error)?;
    writer.write_image_data(first.as_raw()).map_err(png_error)?;
    for k in 2..=frames {
        let image = read(k)?;
        if image.dimensions() != first.dimensions() {
            return Err(CliError::Usage(format!(
                "{}: {}x{}, but the first frame is {}x{}",
                frame_path(dir, k).display(),
                image.width(),
                image.height(),
                first.width(),
                first.height()
            )));
        }
        writer.write_image_data(image.as_raw()).map_err(png_error)?;
    }
    writer.finish().map_err(png_error)?;
    let io = |e: RenderError| CliError::Io(e.to_string());
    stage_bytes(&dir.join("animation.png"), &bytes)
        .map_err(io)?
        .commit()
        .map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        a: AnimateArgs,
    }

    fn args(flags: &[&str]) -> AnimateArgs {
        let mut all = vec!["imp", "f.imp", "-o", "dir"];
        all.extend_from_slice(flags);
        Wrap::parse_from(all).a
    }

    #[test]
    fn frames_span_the_time_range_and_turn_as_a_loop() {
        let a = args(&["--frames", "5", "--time-range", "1,3", "--turntable", "360"]);
        let times: Vec<f64> = (1..=5).map(|k| a.time_of(k)).collect();
        assert_eq!(times, [1.0, 1.5, 2.0, 2.5, 3.0]);
        let turns: Vec<f64> = (1..=5).map(|k| a.turn_of(k)).collect();
        assert_eq!(turns, [0.0, 72.0, 144.0, 216.0, 288.0]);
        let still = args(&["--frames", "3", "--time", "0.25"]);
        assert_eq!(
            (still.time_of(1), still.time_of(3), still.turn_of(3)),
            (0.25, 0.25, 0.0)
        );
        assert_eq!(args(&["--frames", "1"]).time_of(1), 0.0);
        assert_eq!(args(&["--frames", "3"]).time_of(3), 1.0);
        assert_eq!(a.image.size, (640, 480));
        assert_ne!(a.manifest(), args(&["--frames", "5"]).manifest());
    }
}
