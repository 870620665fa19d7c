//! imp's side: its library in process, as `imp render` calls it, and the
//! `imp render` binary as a whole process.

use glam::DVec3;
use imp::lipschitz::global_bound;
use imp::render::{bound_search_options, render, scene_of, BoundMode, Camera, RenderOptions, Scene, TapeField};
use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// Which camera imp renders with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// What `imp render` uses for a `.vm` file: [`scene_of`], its default
    /// 3/4 perspective view framing the box.
    Default,
    /// The closest match to fidget's view that imp's pinhole camera allows:
    /// far away on +z looking down -z with a narrow field of view, so that
    /// [-1, 1]^2 fills the image at z = 0 (within 0.1 % at z = +-1).
    Fidget,
}

/// The eye's distance of [`View::Fidget`]: the perspective scales the
/// image by D / (D -+ 1) at z = +-1. At 100 the walls of prospero's
/// extruded strokes showed near the image's edges (35 % more hit pixels
/// than fidget's); at 1 000, 3 % more, and within 0.3 % of fidget's on the
/// other models, in the same time as at 10 000.
const FIDGET_VIEW_DISTANCE: f64 = 1000.0;

/// One in-process render by imp.
pub struct ImpRun {
    /// Seconds from the `.vm` text in memory to the image in memory:
    /// compiling, the automatic bound's search and the render.
    pub seconds: f64,
    /// The tape's length.
    pub tape_ops: usize,
    /// The bound the render used.
    pub lipschitz: f64,
    /// Evaluations of f.
    pub evaluations: u64,
    /// Mean tape length per evaluation.
    pub mean_tape_len: f64,
    /// Pixels whose centre ray hit the surface.
    pub hit_pixels: usize,
    /// The image, for `--keep`.
    pub image: imp::render::RenderOutput,
}

/// Renders `text` (a `.vm` tape named `name`) at `size` x `size` with
/// imp's library, as `imp render` does with default options, on the
/// calling rayon pool.
pub fn render_in_process(name: &str, text: &str, size: u32, view: View) -> Result<ImpRun, String> {
    let start = Instant::now();
    let surface = imp::compile::compile_named(name, text).map_err(|d| format!("{name}: {:?}", d))?;
    let (lo, hi) = (surface.bounds.lo, surface.bounds.hi);
    let bound = global_bound(
        &surface.tape,
        lo,
        hi,
        bound_search_options(BoundMode::Local, u64::from(size) * u64::from(size), None),
    );
    let lipschitz = bound
        .for_tracing()
        .ok_or_else(|| format!("{name}: the automatic Lipschitz bound is unbounded"))?;
    let field = TapeField::new(&surface);
    let scene = match view {
        View::Default => scene_of(&surface, size, size),
        View::Fidget => {
            let d = FIDGET_VIEW_DISTANCE;
            let fov = 2.0 * (1.0 / d).atan().to_degrees();
            Scene::new(Camera::new(DVec3::new(0.0, 0.0, d), DVec3::ZERO, fov))
        }
    };
    // The default bound mode, as `imp render` takes it.
    let opts = RenderOptions::new(size, size, lipschitz);
    let out = render(&field, &scene, &opts, None).map_err(|e| format!("{name}: {e}"))?;
    let seconds = start.elapsed().as_secs_f64();
    Ok(ImpRun {
        seconds,
        tape_ops: surface.tape.len(),
        lipschitz,
        evaluations: out.stats.evaluations,
        mean_tape_len: out.stats.mean_tape_len.unwrap_or(surface.tape.len() as f64),
        hit_pixels: out.hit.iter().filter(|&&h| h).count(),
        image: out,
    })
}

/// One `imp render` process.
pub struct ImpProcess {
    /// Wall-clock seconds of the whole process, start to exit.
    pub seconds: f64,
    /// Its `--stats` JSON, as numbers by key.
    pub evaluations: f64,
    /// `mean_tape_len` of its stats.
    pub mean_tape_len: f64,
    /// `hit_pixels` of its stats.
    pub hit_pixels: f64,
    /// `total_s` of its stats: the render alone.
    pub total_s: f64,
    /// `lipschitz` of its stats.
    pub lipschitz: f64,
}

/// The number at `key` in a flat JSON object (imp's stats), if any.
pub fn json_number(json: &str, key: &str) -> Option<f64> {
    let at = json.find(&format!("\"{key}\":"))? + key.len() + 3;
    let rest = json[at..].trim_start();
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    rest[..end].trim().parse().ok()
}

/// Runs `imp render FILE --size NxN -o PNG --stats JSON` on 2 threads and
/// times it whole.
pub fn render_process(imp: &Path, file: &Path, size: u32, png: &Path, stats: &Path) -> Result<ImpProcess, String> {
    let start = Instant::now();
    let out = Command::new(imp)
        .arg("render")
        .arg(file)
        .arg("--size")
        .arg(format!("{size}x{size}"))
        .arg("-o")
        .arg(png)
        .arg("--stats")
        .arg(stats)
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .map_err(|e| format!("{}: {e}", imp.display()))?;
    let seconds = start.elapsed().as_secs_f64();
    if !out.status.success() {
        return Err(format!(
            "imp render {} failed: {}",
            file.display(),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let json = std::fs::read_to_string(stats).map_err(|e| format!("{}: {e}", stats.display()))?;
    let num = |k: &str| json_number(&json, k).ok_or_else(|| format!("no `{k}` in {}", stats.display()));
    Ok(ImpProcess {
        seconds,
        evaluations: num("evaluations")?,
        mean_tape_len: num("mean_tape_len")?,
        hit_pixels: num("hit_pixels")?,
        total_s: num("total_s")?,
        lipschitz: num("lipschitz")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_numbers_are_read_by_key() {
        let j = r#"{"file":"a.vm","evaluations":1234,"mean_tape_len":56.5,"hit_pixels":7,"total_s":0.25}"#;
        assert_eq!(json_number(j, "evaluations"), Some(1234.0));
        assert_eq!(json_number(j, "mean_tape_len"), Some(56.5));
        assert_eq!(json_number(j, "total_s"), Some(0.25));
        assert_eq!(json_number(j, "missing"), None);
    }
}
