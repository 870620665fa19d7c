//! `imp mesh`: a surface file to a watertight triangle mesh (STL, OBJ, PLY).

use super::input::{load, Loaded};
use super::render::{same_file, writable};
use super::{CliError, SurfaceArgs};
use crate::json::Json;
use crate::mesh::{mesh, write_mesh, Format, Mesh, MeshStats};
use crate::render::{bound_search_options, is_stdout, stage, stage_text, BoundMode, RenderError};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Most cells along the box's longest side by `--resolution`.
const MAX_RESOLUTION: u32 = 16384;

/// The default cells along the box's longest side.
const DEFAULT_RESOLUTION: u32 = 128;

/// Arguments of `imp mesh`.
#[derive(clap::Args, Debug)]
pub struct MeshArgs {
    #[command(flatten)]
    surface: SurfaceArgs,
    /// Output mesh: .stl (binary), .obj or .ply (binary, with normals).
    #[arg(short, long)]
    output: PathBuf,
    /// Cells along the longest side of the bounds box (default 128).
    #[arg(long, conflicts_with = "cell", value_parser = clap::value_parser!(u32).range(1..=i64::from(MAX_RESOLUTION)))]
    resolution: Option<u32>,
    /// The cell size, in the file's units (instead of --resolution).
    #[arg(long, allow_hyphen_values = true)]
    cell: Option<f64>,
    /// Use this Lipschitz bound instead of the file's or the automatic one.
    #[arg(long, allow_hyphen_values = true)]
    lipschitz: Option<f64>,
    /// Write the mesh statistics as JSON (`-`: standard output).
    #[arg(long)]
    stats: Option<PathBuf>,
}

/// The cell size: `--cell`, else the longest side over `--resolution`.
fn cell_size(a: &MeshArgs, l: &Loaded) -> Result<f64, CliError> {
    let b = &l.surface.bounds;
    let longest = (0..3).map(|k| b.hi[k] - b.lo[k]).fold(0.0, f64::max);
    match a.cell {
        Some(h) if !(h.is_finite() && h > 0.0) => Err(CliError::Usage(format!(
            "--cell must be a finite positive size, found {}",
            crate::json::Number(h)
        ))),
        Some(h) => Ok(h),
        None => Ok(longest / f64::from(a.resolution.unwrap_or(DEFAULT_RESOLUTION))),
    }
}

/// The bound that skips boxes: `--lipschitz`, else the file's, else the
/// automatic one (none where that is unbounded: intervals alone then).
/// Returns it, where it came from, and the seconds spent.
fn choose_bound(a: &MeshArgs, l: &Loaded) -> Result<(Option<f64>, &'static str, f64), CliError> {
    super::check_lipschitz_flag(a.lipschitz)?;
    let t = Instant::now();
    if let Some(v) = a.lipschitz {
        return Ok((Some(v), "flag", 0.0));
    }
    if let Some(v) = l.surface.lipschitz {
        return Ok((Some(v), "declared", 0.0));
    }
    let s = &l.surface;
    let opts = bound_search_options(BoundMode::Local, 0, None);
    let b = s.automatic_bound(opts);
    let source = if b.value.is_some() { "automatic" } else { "none" };
    Ok((b.for_tracing(), source, t.elapsed().as_secs_f64()))
}

/// Refuses an output that is not a mesh file name, is standard output,
/// shares a path with the statistics or the input, or cannot be written.
fn check_outputs(a: &MeshArgs) -> Result<Format, CliError> {
    let out = &a.output;
    let format = Format::of_path(out).filter(|_| !is_stdout(out)).ok_or_else(|| {
        CliError::Usage(format!(
            "--output {}: name the mesh file .stl, .obj or .ply (the name says the format)",
            out.display()
        ))
    })?;
    writable("--output", out)?;
    if let Some(s) = &a.stats {
        if !is_stdout(s) {
            writable("--stats", s)?;
            if same_file(out, s) {
                return Err(CliError::Usage(format!(
                    "--output and --stats name the same file ({}): give each output its own path",
                    s.display()
                )));
            }
        }
    }
    if a.surface.file != "-" && same_file(out, Path::new(&a.surface.file)) {
        return Err(CliError::Usage(format!(
            "--output names the input file ({}): the mesh would overwrite it; give the output its own path",
            out.display()
        )));
    }
    Ok(format)
}

/// Meshes the file and writes the outputs; exit 0, or 2 on errors.
pub fn run(a: MeshArgs) -> Result<u8, CliError> {
    let format = check_outputs(&a)?;
    let start = Instant::now();
    let loaded = load(&a.surface)?;
    let cell = cell_size(&a, &loaded)?;
    let (lipschitz, source, bound_s) = choose_bound(&a, &loaded)?;
    let s = &loaded.surface;
    let t = Instant::now();
    let progress = progress_line(std::io::stderr().is_terminal());
    let (m, stats) = mesh(&s.tape, &s.bounds, cell, lipschitz, &progress).map_err(CliError::Usage)?;
    let mesh_s = t.elapsed().as_secs_f64();
    if m.triangles.is_empty() {
        if crate::compile::undefined_everywhere(&s.tape, &s.bounds, 4096) {
            errln!("{}", crate::compile::UNDEFINED_WARNING);
        }
        errln!("warning: no surface in the bounds box at this cell size: the mesh is empty");
    }
    // Both outputs are staged before either replaces its path.
    let io = |e: RenderError| CliError::Io(e.to_string());
    let out = &a.output;
    let mut staged = vec![stage(out, |w| {
        write_mesh(&m, format, w).map_err(|source| RenderError::Io {
            path: out.clone(),
            source,
        })
    })
    .map_err(io)?];
    let total_s = start.elapsed().as_secs_f64();
    if let Some(p) = &a.stats {
        let j = stats_json(&loaded, &m, &stats, (lipschitz, source), [bound_s, mesh_s, total_s]);
        staged.push(stage_text(p, &format!("{j}\n")).map_err(io)?);
    }
    for f in staged {
        f.commit().map_err(io)?;
    }
    outln!(
        "{}: {} triangles, {} vertices, {:.2} s",
        out.display(),
        m.triangles.len(),
        m.positions.len(),
        total_s
    );
    Ok(0)
}

/// The `--stats` object.
fn stats_json(l: &Loaded, m: &Mesh, s: &MeshStats, bound: (Option<f64>, &str), secs: [f64; 3]) -> Json {
    let t = m.topology();
    let b = &l.surface.bounds;
    Json::obj([
        ("file", Json::Str(l.name.clone())),
        ("bounds", Json::nums(&[b.lo, b.hi].concat())),
        ("cell", Json::Num(s.cell)),
        ("grid", Json::nums(&s.grid.map(|n| n as f64))),
        ("lipschitz", Json::opt(bound.0)),
        ("lipschitz_source", Json::Str(bound.1.to_string())),
        ("triangles", Json::Num(m.triangles.len() as f64)),
        ("vertices", Json::Num(m.positions.len() as f64)),
        ("closed_manifold", Json::Bool(t.is_closed_manifold())),
        ("euler", Json::Num(t.euler as f64)),
        ("volume", Json::Num(m.volume())),
        ("surface_cells", Json::Num(s.surface_cells as f64)),
        ("sheet_splits", Json::Num(s.sheet_splits as f64)),
        ("octree_boxes", Json::Num(s.boxes as f64)),
        ("interval_skips", Json::Num(s.interval_skips as f64)),
        ("lipschitz_skips", Json::Num(s.lipschitz_skips as f64)),
        ("bricks", Json::Num(s.bricks as f64)),
        ("tape_ops", Json::Num(l.surface.tape.len() as f64)),
        ("mean_tape_len", Json::opt(s.mean_tape_len)),
        ("bound_s", Json::Num(secs[0])),
        ("mesh_s", Json::Num(secs[1])),
        ("total_s", Json::Num(secs[2])),
    ])
}

/// How often the progress line is redrawn at most.
const EVERY: Duration = Duration::from_millis(100);

/// A progress line on stderr (when `shown`): the share of the grid
/// resolved, redrawn at most every [`EVERY`], ended once all is done.
fn progress_line(shown: bool) -> impl Fn(f64) + Sync {
    let start = Instant::now();
    // Milliseconds since `start` of the last line drawn, plus one (0: none yet).
    let last = AtomicU64::new(0);
    move |share: f64| {
        if !shown {
            return;
        }
        let ms = start.elapsed().as_millis() as u64 + 1;
        let before = last.load(Ordering::Relaxed);
        let due = before == 0 || ms >= before + EVERY.as_millis() as u64;
        if share >= 1.0 {
            errout!("\r  mesh {:>5.1} %  {:>7.2} s\n", 100.0, start.elapsed().as_secs_f64());
        } else if due
            && last
                .compare_exchange(before, ms, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
        {
            errout!(
                "\r  mesh {:>5.1} %  {:>7.2} s",
                100.0 * share,
                start.elapsed().as_secs_f64()
            );
        }
    }
}
