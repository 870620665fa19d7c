//! `imp render`: a surface file to a PNG, progressively or by ray casting.

use super::input::{load, parse_size};
use super::{CliError, SurfaceArgs};
use crate::json::Json;
use crate::lipschitz::global_bound;
use crate::render::{
    bound_search_options, is_stdout, render, scene_of, stage_depth_png, stage_png, stage_text, write_frame, BoundMode,
    BuildProgress, Frame, Method, Rect, RenderError, RenderOptions, TapeField, MAX_AA, MAX_LOCAL_CELLS,
    MAX_LOCAL_REFINE,
};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Arguments of `imp render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    surface: SurfaceArgs,
    /// Output PNG (`-`: standard output).
    #[arg(short, long)]
    output: PathBuf,
    /// Image size, WxH.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    size: (u32, u32),
    /// progressive (the default) or raycast (the per-pixel baseline).
    #[arg(long, default_value = "progressive", value_parser = parse_method)]
    method: Method,
    /// local (the default: per-cell bounds on a grid over the box, each capped
    /// by the global one) or global (one bound everywhere).
    #[arg(long, default_value = "local", value_parser = parse_bound)]
    bound: BoundMode,
    /// Local bounds: this many grid cells per axis (default: chosen from the
    /// field's cost, the image's size and how loose the bound is near the
    /// surface, at most 32).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=i64::from(MAX_LOCAL_CELLS)))]
    local_cells: Option<u32>,
    /// Local bounds: this many fine cells per grid cell along each axis in
    /// the cells the surface may cross (1: none; default: chosen from the
    /// same budget as the grid).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=i64::from(MAX_LOCAL_REFINE)))]
    local_refine: Option<u32>,
    /// Use this Lipschitz bound instead of the file's or the automatic one.
    #[arg(long, allow_hyphen_values = true)]
    lipschitz: Option<f64>,
    /// Stop refining after this many seconds and write the image so far.
    #[arg(long, allow_hyphen_values = true)]
    time_limit: Option<f64>,
    /// Cap on evaluations per ray (its cone's included): a ray that reaches
    /// it is drawn as a miss, with a warning.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u32).range(1..))]
    max_steps: u32,
    /// An active region x0,y0,x1,y1 in pixels (repeatable): refined first.
    #[arg(long, value_parser = parse_region)]
    region: Vec<Rect>,
    /// Anti-aliasing: up to N x N sub-samples on silhouette pixels (0 or 1: off).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(0..=i64::from(MAX_AA)))]
    aa: u32,
    /// Hard shadows.
    #[arg(long)]
    shadows: bool,
    /// Do not prune the tape per sample (progressive; for comparisons).
    #[arg(long)]
    no_prune: bool,
    /// Local bounds: no segment tests for crawling rays (for comparisons).
    #[arg(long)]
    no_segments: bool,
    /// Write one PNG per pass into this directory (a flip-book of the refinement).
    #[arg(long)]
    frames: Option<PathBuf>,
    /// Write a 16-bit depth PNG (near is bright, misses are black; `-`: standard output).
    #[arg(long)]
    depth: Option<PathBuf>,
    /// Write the render statistics as JSON (`-`: standard output).
    #[arg(long)]
    stats: Option<PathBuf>,
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse::<Method>().map_err(|e| e.to_string())
}

fn parse_bound(s: &str) -> Result<BoundMode, String> {
    s.parse::<BoundMode>().map_err(|e| e.to_string())
}

fn parse_region(s: &str) -> Result<Rect, String> {
    let v: Vec<u32> = s
        .split(',')
        .map(|t| t.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("a region is x0,y0,x1,y1 in whole pixels, found `{s}`"))?;
    match v[..] {
        [x0, y0, x1, y1] if x1 > x0 && y1 > y0 => Ok(Rect::new(x0, y0, x1 - x0, y1 - y0)),
        [_, _, _, _] => Err(format!("a region is x0,y0,x1,y1 with x1 > x0 and y1 > y0, found `{s}`")),
        _ => Err(format!(
            "a region is four numbers x0,y0,x1,y1, found {} in `{s}`",
            v.len()
        )),
    }
}

/// Chooses the bound: `--lipschitz`, else the file's, else the automatic one.
/// Returns the bound, where it came from, and the seconds spent computing it.
fn choose_bound(
    a: &RenderArgs,
    loaded: &super::input::Loaded,
    time_limit: Option<Duration>,
) -> Result<(f64, &'static str, f64), CliError> {
    let s = &loaded.surface;
    let t = Instant::now();
    let auto = || {
        let opts = bound_search_options(a.bound, u64::from(a.size.0) * u64::from(a.size.1), time_limit);
        global_bound(&s.tape, s.bounds.lo, s.bounds.hi, opts)
    };
    super::check_lipschitz_flag(a.lipschitz)?;
    // A bound given by hand is used as given, with a warning where the
    // automatic one is higher (the hand's may then be too low: holes).
    // Where the automatic one is unbounded (which a render asks to fix by
    // hand), only where sampled gradients exceed it (the L4 norm is
    // 1-Lipschitz though no rule shows it; sqrt(abs(x)) is not).
    let given = a
        .lipschitz
        .map(|l| (l, "flag", "--lipschitz"))
        .or(s.lipschitz.map(|l| (l, "declared", "the file's lipschitz")));
    if let Some((l, source, what)) = given {
        let b = auto();
        let (against, v) = match b.value {
            Some(v) => ("the automatic bound", v),
            None => (
                "the largest sampled |grad f|",
                crate::compile::sampled_gradient_floor(&s.tape, &s.bounds, b.sampled),
            ),
        };
        if crate::lipschitz::below(l, v) {
            // The file's statement is shown where it is, as errors are.
            let place = match (source, s.lipschitz_span) {
                ("declared", Some(span)) => {
                    let e = crate::lang::Diagnostic::new(span, "").locate(&loaded.name, &loaded.text);
                    format!("{}:{}:{}: ", e.file, e.line, e.column)
                }
                _ => String::new(),
            };
            errln!("{place}{}", crate::compile::low_bound_warning(what, l, against, v));
        }
        return Ok((l, source, t.elapsed().as_secs_f64()));
    }
    let b = auto();
    match b.for_tracing() {
        Some(v) => Ok((v, "automatic", t.elapsed().as_secs_f64())),
        None => {
            let at = b.culprit.map_or(String::new(), |(_, span)| {
                format!(
                    "\n{}",
                    crate::lang::Diagnostic::new(span, "the automatic Lipschitz bound is unbounded here")
                        .locate(&loaded.name, &loaded.text)
                )
            });
            let advice = crate::compile::bound_advice(&loaded.name, &loaded.text);
            let floor = crate::compile::bound_floor_note(&s.tape, &s.bounds, b.sampled);
            Err(CliError::Usage(format!(
                "the automatic Lipschitz bound of {} is unbounded: {advice} ({floor}){at}",
                loaded.name
            )))
        }
    }
}

/// Image formats imp does not write, by file extension: such a name would
/// get PNG bytes.
const NOT_PNG: [&str; 10] = ["jpg", "jpeg", "gif", "bmp", "tif", "tiff", "webp", "exr", "hdr", "ppm"];

/// Refuses an image path whose extension names another format than PNG.
fn png_path(flag: &str, path: &Path) -> Result<(), CliError> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext {
        Some(e) if NOT_PNG.contains(&e.as_str()) => Err(CliError::Usage(format!(
            "{flag} {}: imp writes PNG images only; name the file .png",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// Refuses, before the render: two outputs naming one file (the second
/// would replace the first) or both standard output, image outputs named
/// as another format than PNG, a PNG for standard output when that is a
/// terminal, an output that cannot be written ([`writable`]), is named as
/// one of the frames, or names the input file.
fn check_outputs(a: &RenderArgs) -> Result<(), CliError> {
    png_path("--output", &a.output)?;
    if let Some(d) = &a.depth {
        png_path("--depth", d)?;
    }
    let named = [
        ("--output", Some(&a.output)),
        ("--depth", a.depth.as_ref()),
        ("--stats", a.stats.as_ref()),
    ];
    let named: Vec<(&str, &PathBuf)> = named.into_iter().filter_map(|(f, p)| Some((f, p?))).collect();
    for (i, (fa, pa)) in named.iter().enumerate() {
        if is_stdout(pa) && *fa != "--stats" && std::io::stdout().is_terminal() {
            return Err(CliError::Usage(format!(
                "{fa} -: standard output is a terminal; redirect it to a file or a program, or name a .png file"
            )));
        }
        for (fb, pb) in &named[i + 1..] {
            if is_stdout(pa) && is_stdout(pb) {
                return Err(CliError::Usage(format!(
                    "{fa} and {fb} both name standard output (-): only one output can go there"
                )));
            }
            if same_file(pa, pb) {
                return Err(CliError::Usage(format!(
                    "{fa} and {fb} name the same file ({}): give each output its own path",
                    pb.display()
                )));
            }
        }
        if is_stdout(pa) {
            continue;
        }
        writable(fa, pa)?;
        if a.frames
            .as_ref()
            .is_some_and(|dir| is_frame_name(pa) && same_file(dir_of(pa), dir))
        {
            return Err(CliError::Usage(format!(
                "{fa} {} is a frame that --frames writes: give the output its own path",
                pa.display()
            )));
        }
        if a.surface.file != "-" && same_file(pa, Path::new(&a.surface.file)) {
            return Err(CliError::Usage(format!(
                "{fa} names the input file ({}): the render would overwrite it; give the output its own path",
                pa.display()
            )));
        }
    }
    Ok(())
}

/// Checks, before a render, that the output `path` of `flag` can be
/// written: not a directory, in a directory that exists.
pub(super) fn writable(flag: &str, path: &Path) -> Result<(), CliError> {
    if path.is_dir() {
        return Err(CliError::Usage(format!("{flag} {} is a directory", path.display())));
    }
    let dir = dir_of(path);
    if !dir.is_dir() {
        return Err(CliError::Usage(format!(
            "{flag} {}: the directory {} does not exist",
            path.display(),
            dir.display()
        )));
    }
    Ok(())
}

/// The directory `path` is in (`.` for a bare name).
fn dir_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// Whether `path` is named as `--frames` names its frames (`frame_00001.png`).
fn is_frame_name(path: &Path) -> bool {
    path.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
        n.strip_prefix("frame_")
            .and_then(|rest| rest.strip_suffix(".png"))
            .is_some_and(|digits| digits.len() >= 5 && digits.bytes().all(|b| b.is_ascii_digit()))
    })
}

/// Removes the frames an earlier render left in `dir`, so that it holds
/// this render's frames only.
fn clear_frames(dir: &Path) -> Result<(), CliError> {
    let io = |e: std::io::Error| CliError::Io(format!("--frames: {}: {e}", dir.display()));
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if is_frame_name(&path) && path.is_file() {
            std::fs::remove_file(&path).map_err(io)?;
        }
    }
    Ok(())
}

/// Whether `a` and `b` name one file: the same inode where both exist, else
/// the same name in the same (canonical) directory.
pub(super) fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) {
        return (ma.dev(), ma.ino()) == (mb.dev(), mb.ino());
    }
    let place = |p: &Path| {
        let dir = dir_of(p);
        (
            std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf()),
            p.file_name().map(ToOwned::to_owned),
        )
    };
    place(a) == place(b)
}

/// Renders and writes the outputs; exit 0, or 2 on errors.
pub fn run(a: RenderArgs) -> Result<u8, CliError> {
    let time_limit = super::seconds_flag("--time-limit", a.time_limit)?;
    check_outputs(&a)?;
    let loaded = load(&a.surface.file, a.surface.bounds)?;
    let (lipschitz, source, bound_s) = choose_bound(&a, &loaded, time_limit)?;
    let (w, h) = a.size;
    let surface = &loaded.surface;
    let field = TapeField::new(surface);
    let scene = scene_of(surface, w, h);
    let cancel = Arc::new(AtomicBool::new(false));
    {
        let c = cancel.clone();
        // Ctrl-C (and SIGTERM, SIGHUP) stops refining; the image so far is
        // still written, and no temporary file is left.
        let _ = ctrlc::set_handler(move || c.store(true, Ordering::SeqCst));
    }
    let mut opts = RenderOptions::new(w, h, lipschitz);
    opts.method = a.method;
    opts.bound = a.bound;
    opts.local_cells = a.local_cells;
    opts.local_refine = a.local_refine;
    // The bound's search took its part of the time limit already.
    opts.time_limit = time_limit.map(|l| l.saturating_sub(Duration::from_secs_f64(bound_s)));
    opts.regions = a.region.clone();
    opts.aa = a.aa.max(1);
    opts.shadows = a.shadows;
    opts.prune = !a.no_prune;
    opts.segments = !a.no_segments;
    opts.max_steps = a.max_steps;
    opts.cancel = Some(cancel);
    if a.frames.is_some() {
        opts.frame_interval = Duration::ZERO;
    }
    opts.validate().map_err(|e| CliError::Usage(e.to_string()))?;
    if let Some(dir) = &a.frames {
        if dir.exists() && !dir.is_dir() {
            return Err(CliError::Usage(format!(
                "--frames: {} is not a directory",
                dir.display()
            )));
        }
        std::fs::create_dir_all(dir).map_err(|e| CliError::Io(format!("--frames: {}: {e}", dir.display())))?;
        clear_frames(dir)?;
    }
    let progress = std::io::stderr().is_terminal();
    let mut frame_error: Option<CliError> = None;
    let mut on_frame = |f: &Frame| {
        if let Some(dir) = &a.frames {
            if let Err(e) = write_frame(dir, f) {
                frame_error.get_or_insert(CliError::Io(e.to_string()));
            }
        }
        if progress {
            errout!(
                "\r  pass {:>5}  {:>7.2} s{}",
                f.pass,
                f.elapsed_s,
                if f.complete { "  done\n" } else { "" }
            );
        }
    };
    let want_frames = a.frames.is_some() || progress;
    if progress {
        opts.build_progress = Some(build_progress_line());
    }
    let out = render(
        &field,
        &scene,
        &opts,
        if want_frames { Some(&mut on_frame) } else { None },
    )
    .map_err(|e| CliError::Usage(e.to_string()))?;
    if let Some(e) = frame_error {
        return Err(e);
    }
    // Every output is staged before any replaces its path: a failure (a
    // depth or stats path that cannot be written) leaves all as they were.
    let io = |e: RenderError| CliError::Io(e.to_string());
    let mut staged = vec![stage_png(&a.output, &out.image).map_err(io)?];
    if out.stats.capped_rays > 0 {
        let hint = match out.stats.bound {
            BoundMode::Global => "try --bound local, a larger --max-steps, or a smaller --lipschitz if you know one",
            BoundMode::Local => "a larger --max-steps, or a smaller --lipschitz if you know one, may help",
        };
        let rays = match out.stats.capped_rays {
            1 => "1 ray".to_string(),
            n => format!("{n} rays"),
        };
        errln!(
            "warning: {rays} reached the step cap and were drawn as misses: the bound is far above \
             |grad f| where they went ({hint})"
        );
    }
    if !out.hit.contains(&true) && crate::compile::undefined_everywhere(&surface.tape, &surface.bounds, 4096) {
        errln!("{}", crate::compile::UNDEFINED_WARNING);
    }
    if let Some(m) = a.local_refine {
        let got = out.stats.local_refine;
        if out.stats.refined_cells > 0 && got < m {
            errln!("warning: --local-refine {m} was reduced to {got}: the fine cells would have been too many");
        }
    }
    if let Some(d) = &a.depth {
        staged.push(stage_depth_png(d, &out.depth, w, h).map_err(io)?);
    }
    if let Some(p) = &a.stats {
        let s = &out.stats;
        let hits = out.hit.iter().filter(|&&h| h).count();
        // The library's keys, after the file, and the CLI's own.
        let mut j = Json::obj([("file", Json::Str(loaded.name.clone()))]);
        if let Json::Obj(pairs) = s.to_json_value() {
            for (k, v) in pairs {
                j.set(&k, v);
            }
        }
        j.set("lipschitz_source", Json::Str(source.to_string()));
        j.set("bound_s", Json::Num(bound_s));
        j.set("evaluations_per_pixel", Json::Num(s.evaluations_per_pixel()));
        j.set("hit_pixels", Json::Num(hits as f64));
        j.set("tape_ops", Json::Num(surface.tape.len() as f64));
        // A tape always has a mean length: the whole tape's when nothing ran.
        j.set(
            "mean_tape_len",
            Json::Num(s.mean_tape_len.unwrap_or(surface.tape.len() as f64)),
        );
        staged.push(stage_text(p, &format!("{j}\n")).map_err(io)?);
    }
    for file in staged {
        file.commit().map_err(io)?;
    }
    if !out.stats.complete {
        let to = match is_stdout(&a.output) {
            true => "standard output".to_string(),
            false => a.output.display().to_string(),
        };
        errln!("stopped early: wrote the image so far to {to}");
    }
    Ok(0)
}

/// A progress line on stderr for the local bounds' build, once it has taken
/// more than [`BUILD_QUIET`] (large `--local-cells` grids take minutes),
/// at most every [`BUILD_EVERY`], and its time once built.
fn build_progress_line() -> BuildProgress {
    let start = std::time::Instant::now();
    // Milliseconds since `start` of the last line shown (0: none yet).
    let shown = AtomicU64::new(0);
    BuildProgress(Arc::new(move |share: f64| {
        let now = start.elapsed();
        let ms = now.as_millis() as u64;
        let last = shown.load(Ordering::Relaxed);
        if share >= 1.0 {
            if last > 0 {
                errout!("\r  local bounds built in {:.1} s\n", now.as_secs_f64());
            }
        } else if now >= BUILD_QUIET
            && ms >= last + BUILD_EVERY.as_millis() as u64
            && shown
                .compare_exchange(last, ms, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
        {
            errout!("\r  local bounds {:>5.1} %", 100.0 * share);
        }
    }))
}

/// How long a build runs before its progress is shown.
const BUILD_QUIET: std::time::Duration = std::time::Duration::from_secs(1);
/// How often the progress line is redrawn at most.
const BUILD_EVERY: std::time::Duration = std::time::Duration::from_millis(100);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_are_four_whole_pixel_numbers_in_order() {
        assert_eq!(parse_region("1,2,5,9"), Ok(Rect::new(1, 2, 4, 7)));
        assert!(parse_region("1,2,3")
            .unwrap_err()
            .contains("four numbers x0,y0,x1,y1, found 3"));
        assert!(parse_region("1,2,3,4,5").unwrap_err().contains("found 5"));
        assert!(parse_region("5,2,1,9").unwrap_err().contains("x1 > x0 and y1 > y0"));
        assert!(parse_region("a,b,c,d").unwrap_err().contains("in whole pixels"));
    }
}
