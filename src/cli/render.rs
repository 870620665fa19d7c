//! `imp render`: a surface file to a PNG, progressively or by ray casting.

use super::input::{load, parse_size, Loaded};
use super::{CliError, SurfaceArgs};
use crate::cache::{Cache, CacheUse};
use crate::compile::Surface;
use crate::json::Json;
use crate::render::{
    bound_search_options, is_stdout, render, scene_of, shading_of, stage_depth_png, stage_png, stage_text, tiles,
    write_frame, BlankCause, BoundMode, BuildProgress, Frame, Method, Rect, RenderError, RenderOptions, RenderOutput,
    Scene, TapeField, MAX_AA, MAX_LOCAL_CELLS, MAX_LOCAL_REFINE,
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
    pub(crate) surface: SurfaceArgs,
    /// Output PNG (`-`: standard output).
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    pub(crate) image: ImageArgs,
    /// Stop refining after this many seconds and write the image so far.
    #[arg(long, allow_hyphen_values = true)]
    time_limit: Option<f64>,
    /// An active region x0,y0,x1,y1 in pixels (repeatable): refined first.
    #[arg(long, value_parser = parse_region)]
    region: Vec<Rect>,
    /// Render only tile I of N of the image (I from 1): its own PNG, and
    /// beside it a sidecar `.tile.json` with its place, for `imp merge`.
    #[arg(long, value_name = "I/N", value_parser = parse_tile)]
    tile: Option<(u32, u32)>,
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

/// How an image is rendered: the flags `imp render` and `imp animate` share.
#[derive(clap::Args, Debug, Clone)]
pub struct ImageArgs {
    /// Image size, WxH.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub(crate) size: (u32, u32),
    /// progressive (the default) or raycast (the per-pixel baseline).
    #[arg(long, default_value = "progressive", value_parser = parse_method)]
    method: Method,
    /// local (the default: per-cell bounds on a grid over the box, each
    /// capped by the global one), global (one bound everywhere) or auto
    /// (local where the global bound is loose near the surface, else global).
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
    /// Cap on evaluations per ray (its cone's included): a ray that reaches
    /// it is drawn as a miss, with a warning.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u32).range(1..))]
    max_steps: u32,
    /// Anti-aliasing: up to N x N sub-samples on silhouette pixels (0 or 1: off).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(0..=i64::from(MAX_AA)))]
    aa: u32,
    /// Hard shadows (also the file's `shadows` statement).
    #[arg(long)]
    shadows: bool,
    /// Soft shadows, as if each light were a small ball (also `shadows soft;`).
    #[arg(long, conflicts_with = "shadows")]
    soft_shadows: bool,
    /// Ambient occlusion: creases and hollows get less ambient light (also
    /// the file's `occlusion` statement).
    #[arg(long)]
    ao: bool,
    /// Do not prune the tape per sample (progressive; for comparisons).
    #[arg(long)]
    no_prune: bool,
    /// Local bounds: no segment tests for crawling rays (for comparisons).
    #[arg(long)]
    no_segments: bool,
    /// Keep the automatic bound and the grid of local bounds in this
    /// directory and load them from it: tiles, frames and re-renders of one
    /// surface at one size then compute them once (the image is the same).
    #[arg(long, value_name = "DIR")]
    cache: Option<PathBuf>,
    /// A cache that the command sets up itself (the frames of an animation
    /// share one in memory where the surface does not move).
    #[arg(skip)]
    pub(crate) shared_cache: Option<Cache>,
    #[command(flatten)]
    pub(crate) camera: super::CameraArgs,
}

impl ImageArgs {
    /// The same flags without the cache, which changes no image (what an
    /// animation's frames must agree on).
    pub(crate) fn without_cache(&self) -> ImageArgs {
        ImageArgs {
            cache: None,
            shared_cache: None,
            ..self.clone()
        }
    }

    /// The cache `--cache` names, else the command's own, if any.
    pub(crate) fn cache(&self) -> Option<Cache> {
        self.cache
            .as_ref()
            .map(Cache::new)
            .or_else(|| self.shared_cache.clone())
    }

    /// Render options for the whole image of `surface` with the bound `lipschitz`.
    pub(crate) fn options(&self, surface: &Surface, lipschitz: f64) -> RenderOptions {
        let mut opts = RenderOptions::new(self.size.0, self.size.1, lipschitz);
        opts.method = self.method;
        opts.bound = self.bound;
        opts.local_cells = self.local_cells;
        opts.local_refine = self.local_refine;
        opts.aa = self.aa.max(1);
        (opts.shadows, opts.occlusion) = shading_of(surface, self.shadows, self.soft_shadows, self.ao);
        opts.prune = !self.no_prune;
        opts.segments = !self.no_segments;
        opts.max_steps = self.max_steps;
        opts.cache = self.cache();
        opts
    }
}

fn parse_tile(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("a tile is I/N, e.g. 3/16 (I from 1 to N), found `{s}`");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n) = (
        i.trim().parse::<u32>().map_err(|_| bad())?,
        n.trim().parse::<u32>().map_err(|_| bad())?,
    );
    match (1..=n).contains(&i) {
        true => Ok((i, n)),
        false => Err(bad()),
    }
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

/// The pixels of the image a render is a part of: its bound search is that
/// image's, so that every tile steps by the same bound.
fn render_pixels(a: &ImageArgs) -> u64 {
    u64::from(a.size.0) * u64::from(a.size.1)
}

/// The bound a render steps by, and how it was found.
pub(crate) struct ChosenBound {
    /// The bound.
    pub(crate) value: f64,
    /// `flag`, `declared` or `automatic` (the stats' `lipschitz_source`).
    pub(crate) source: &'static str,
    /// Seconds spent on the automatic bound's search.
    pub(crate) seconds: f64,
    /// Whether the search's time backstop ended it (the bound may then
    /// differ from run to run).
    pub(crate) timed_out: bool,
    /// What `--cache` did for the automatic bound.
    pub(crate) cache: CacheUse,
}

/// Chooses the bound: `--lipschitz`, else the file's, else the automatic one.
/// A search that its time backstop ended (not one ended by `--time-limit`,
/// which the user asked for) is reported on stderr.
pub(crate) fn choose_bound(
    a: &ImageArgs,
    loaded: &super::input::Loaded,
    time_limit: Option<Duration>,
) -> Result<ChosenBound, CliError> {
    let s = &loaded.surface;
    let t = Instant::now();
    let cache = a.cache();
    let auto = || {
        let opts = bound_search_options(a.bound, render_pixels(a), time_limit);
        let (b, used) = s.automatic_bound_cached(opts, cache.as_ref());
        if b.timed_out && time_limit.is_none() {
            errln!("{}", backstop_warning(opts.time_limit, b.cells));
        }
        if let (CacheUse::Failed(e), Some(c)) = (&used, &cache) {
            errln!(
                "warning: the automatic bound was not stored in {}: {e}",
                c.dir().display()
            );
        }
        (b, used)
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
        let (b, cache) = auto();
        let (against, v) = match b.value {
            Some(v) => ("the automatic bound", v),
            None => (
                "the largest sampled |grad f|",
                crate::compile::sampled_gradient_floor(s, b.sampled),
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
        return Ok(ChosenBound {
            value: l,
            source,
            seconds: t.elapsed().as_secs_f64(),
            timed_out: b.timed_out,
            cache,
        });
    }
    let (b, cache) = auto();
    if let Some(note) = s.range_note(&loaded.name, &loaded.text) {
        errln!("{note}");
    }
    match b.for_tracing() {
        Some(v) => Ok(ChosenBound {
            value: v,
            source: "automatic",
            seconds: t.elapsed().as_secs_f64(),
            timed_out: b.timed_out,
            cache,
        }),
        None => {
            let at = b.culprit.map_or(String::new(), |(_, span)| {
                format!(
                    "\n{}",
                    crate::lang::Diagnostic::new(span, "the automatic Lipschitz bound is unbounded here")
                        .locate(&loaded.name, &loaded.text)
                )
            });
            let advice = crate::compile::bound_advice(&loaded.name, &loaded.text);
            let floor = crate::compile::bound_floor_note(s, b.sampled);
            Err(CliError::Usage(format!(
                "the automatic Lipschitz bound of {} is unbounded: {advice} ({floor}){at}",
                loaded.name
            )))
        }
    }
}

/// The warning of a bound search that its time backstop ended: a safety
/// net for tapes whose jets cost far more than their budget assumes.
pub(crate) fn backstop_warning(limit: Duration, cells: usize) -> String {
    format!(
        "warning: the automatic bound's search stopped at its time backstop ({:.0} s, {cells} cells): \
         the bound is sound but looser, and may differ from run to run; pass the bound of `imp check` \
         as --lipschitz for a render that is the same everywhere",
        limit.as_secs_f64()
    )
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
    if a.tile.is_some() {
        let clash = match () {
            _ if is_stdout(&a.output) => Some("-o -: a tile needs a file name, for the sidecar beside it"),
            _ if a.depth.is_some() => {
                Some("--depth: a depth image is scaled to its own depths, so tiles would not join")
            }
            _ if !a.region.is_empty() => Some("--region: a tile is rendered whole; regions only order the work"),
            _ => None,
        };
        if let Some(why) = clash {
            return Err(CliError::Usage(format!("--tile cannot be combined with {why}")));
        }
    }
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
    let (w, h) = a.image.size;
    let tile = a
        .tile
        .map(|(i, n)| tiles::tile_rect(w, h, i, n).map_err(|e| CliError::Usage(format!("--tile: {e}"))))
        .transpose()?;
    let mut loaded = load(&a.surface)?;
    a.image.camera.apply(&mut loaded.surface)?;
    let chosen = choose_bound(&a.image, &loaded, time_limit)?;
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
    let mut opts = a.image.options(surface, chosen.value);
    // The bound's search took its part of the time limit already.
    opts.time_limit = time_limit.map(|l| l.saturating_sub(Duration::from_secs_f64(chosen.seconds)));
    opts.regions = a.region.clone();
    opts.cancel = Some(cancel);
    let padded = tile.map(|t| tiles::padded(t, w, h));
    if let (Some(rect), Some(t)) = (padded, tile) {
        let (part, pw, ph) = tiles::part_options(rect, w, h);
        (opts.part, opts.width, opts.height) = (Some(part), pw, ph);
        opts.needed = Some(tiles::needed(t, rect, w, h));
    }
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
    let out = render_with_progress(&field, &scene, opts, a.frames.as_deref())?;
    let out = match (tile, padded) {
        (Some(t), Some(p)) => crop(out, p, t),
        _ => out,
    };
    warn_of(&out, surface, &a.image);
    if tile.is_none() && out.stats.complete && !out.hit.contains(&true) {
        warn_blank(surface, &field, &scene, (w, h));
    }
    // Every output is staged before any replaces its path: a failure (a
    // depth or stats path that cannot be written) leaves all as they were.
    let io = |e: RenderError| CliError::Io(e.to_string());
    let mut staged = vec![stage_png(&a.output, &out.image).map_err(io)?];
    if let (Some(t), Some((i, n))) = (tile, a.tile) {
        let place = tile_json(&loaded.name, t, i, n, (w, h));
        staged.push(stage_text(&sidecar_path(&a.output), &format!("{place}\n")).map_err(io)?);
    }
    if let Some(d) = &a.depth {
        let (dw, dh) = out.image.dimensions();
        staged.push(stage_depth_png(d, &out.depth, dw, dh).map_err(io)?);
    }
    if let Some(p) = &a.stats {
        let mut j = stats_json(&out, &loaded, &chosen, &a.surface);
        if let (Some(t), Some((i, n))) = (tile, a.tile) {
            j.set("tile", tile_json(&loaded.name, t, i, n, (w, h)));
        }
        staged.push(stage_text(p, &format!("{j}\n")).map_err(io)?);
    }
    for file in staged {
        file.commit().map_err(io)?;
    }
    let to = match is_stdout(&a.output) {
        true => "standard output".to_string(),
        false => a.output.display().to_string(),
    };
    if !out.stats.complete {
        errln!("stopped early: wrote the image so far to {to}");
    } else if std::io::stderr().is_terminal() {
        errln!("{}", summary(&to, &out));
    }
    Ok(0)
}

/// The line a finished render prints where stderr is a terminal: where
/// the image went, its size, the time and the pixels that hit.
fn summary(to: &str, out: &RenderOutput) -> String {
    let (w, h) = out.image.dimensions();
    let hits = out.hit.iter().filter(|&&h| h).count();
    format!(
        "wrote {to}: {w}x{h}, {:.2} s, {} hit pixels ({:.1} %)",
        out.stats.total_s,
        grouped(hits),
        100.0 * hits as f64 / (f64::from(w) * f64::from(h)).max(1.0)
    )
}

/// `n` with thin groups of three digits, as the docs write numbers.
fn grouped(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// The warning for a finished render that hit no pixel, with its likely
/// cause (a field undefined everywhere has its own warning already).
fn warn_blank(surface: &Surface, field: &TapeField, scene: &Scene, (w, h): (u32, u32)) {
    if !crate::compile::undefined_everywhere(&surface.tape, &surface.bounds, 4096) {
        errln!("{}", BlankCause::of(field, &scene.camera, w, h).warning());
    }
}

/// Renders, with a progress line where stderr is a terminal and the
/// passes written to `frames` if given.
pub(crate) fn render_with_progress(
    field: &TapeField,
    scene: &Scene,
    mut opts: RenderOptions,
    frames: Option<&Path>,
) -> Result<RenderOutput, CliError> {
    let progress = std::io::stderr().is_terminal();
    let mut frame_error: Option<CliError> = None;
    let mut on_frame = |f: &Frame| {
        if let Some(dir) = frames {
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
    let want_frames = frames.is_some() || progress;
    if progress {
        opts.build_progress = Some(build_progress_line());
    }
    let out = render(
        field,
        scene,
        &opts,
        if want_frames { Some(&mut on_frame) } else { None },
    )
    .map_err(|e| CliError::Usage(e.to_string()))?;
    match frame_error {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

/// The part `tile` of an output rendered for the larger part `padded` (both
/// in the whole image's pixels).
fn crop(out: RenderOutput, padded: Rect, tile: Rect) -> RenderOutput {
    let (dx, dy) = (tile.x - padded.x, tile.y - padded.y);
    let image = image::imageops::crop_imm(&out.image, dx, dy, tile.w, tile.h).to_image();
    let depth = (0..tile.h)
        .flat_map(|y| {
            let row = (y + dy) as usize * padded.w as usize + dx as usize;
            out.depth[row..row + tile.w as usize].iter().copied()
        })
        .collect::<Vec<f64>>();
    let hit = depth.iter().map(|t| t.is_finite()).collect();
    RenderOutput {
        image,
        depth,
        hit,
        stats: out.stats,
    }
}

/// The sidecar of a tile's PNG: `NAME.tile.json` beside `NAME.png`.
pub(crate) fn sidecar_path(png: &Path) -> PathBuf {
    png.with_extension("tile.json")
}

/// A tile's place in the whole image, as its sidecar and stats hold it.
fn tile_json(file: &str, t: Rect, index: u32, count: u32, (w, h): (u32, u32)) -> Json {
    Json::obj([
        ("format", Json::Str("imp-tile-1".into())),
        ("file", Json::Str(file.to_string())),
        ("index", Json::Num(f64::from(index))),
        ("count", Json::Num(f64::from(count))),
        ("x", Json::Num(f64::from(t.x))),
        ("y", Json::Num(f64::from(t.y))),
        ("width", Json::Num(f64::from(t.w))),
        ("height", Json::Num(f64::from(t.h))),
        ("image_width", Json::Num(f64::from(w))),
        ("image_height", Json::Num(f64::from(h))),
    ])
}

/// Warnings about a finished render: rays at the step cap, a surface
/// undefined everywhere, fine cells fewer than asked, a grid not stored.
pub(crate) fn warn_of(out: &RenderOutput, surface: &Surface, a: &ImageArgs) {
    if out.stats.capped_rays > 0 {
        let hint = match out.stats.bound {
            BoundMode::Global => "try --bound local, a larger --max-steps, or a smaller --lipschitz if you know one",
            BoundMode::Local | BoundMode::Auto => {
                "a larger --max-steps, or a smaller --lipschitz if you know one, may help"
            }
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
    if let (CacheUse::Failed(e), Some(dir)) = (&out.stats.grid_cache, &a.cache) {
        errln!(
            "warning: the grid of local bounds was not stored in {}: {e}",
            dir.display()
        );
    }
    if let Some(m) = a.local_refine {
        let got = out.stats.local_refine;
        if out.stats.refined_cells > 0 && got < m {
            errln!("warning: --local-refine {m} was reduced to {got}: the fine cells would have been too many");
        }
    }
}

/// The stats JSON of a render: the library's keys after the file, then the CLI's own.
pub(crate) fn stats_json(out: &RenderOutput, loaded: &Loaded, chosen: &ChosenBound, inputs: &SurfaceArgs) -> Json {
    let (s, surface) = (&out.stats, &loaded.surface);
    let hits = out.hit.iter().filter(|&&h| h).count();
    let mut j = Json::obj([("file", Json::Str(loaded.name.clone()))]);
    if let Json::Obj(pairs) = s.to_json_value() {
        for (k, v) in pairs {
            j.set(&k, v);
        }
    }
    j.set("lipschitz_source", Json::Str(chosen.source.to_string()));
    j.set("bound_s", Json::Num(chosen.seconds));
    j.set("bound_cache", Json::Str(chosen.cache.name().to_string()));
    j.set("bound_search_timed_out", Json::Bool(chosen.timed_out));
    j.set("evaluations_per_pixel", Json::Num(s.evaluations_per_pixel()));
    j.set("hit_pixels", Json::Num(hits as f64));
    j.set("tape_ops", Json::Num(surface.tape.len() as f64));
    j.set("time", Json::Num(inputs.time.unwrap_or(0.0)));
    j.set("params", surface.params_json());
    j.set("bound_params", surface.bound_params_json());
    // A tape always has a mean length: the whole tape's when nothing ran.
    j.set(
        "mean_tape_len",
        Json::Num(s.mean_tape_len.unwrap_or(surface.tape.len() as f64)),
    );
    j
}

/// A progress line on stderr for the local bounds' build, once it has taken
/// more than [`BUILD_QUIET`] (large `--local-cells` grids take minutes),
/// at most every [`BUILD_EVERY`], and its time once built.
fn build_progress_line() -> BuildProgress {
    // The build's first report: it may start after the first preview.
    let start = std::sync::OnceLock::new();
    // Milliseconds since `start` of the last line shown (0: none yet).
    let shown = AtomicU64::new(0);
    BuildProgress(Arc::new(move |share: f64| {
        let now = start.get_or_init(std::time::Instant::now).elapsed();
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
