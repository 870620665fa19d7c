//! `peer`: imp against fidget on the same `.vm` models, both on 2 threads.
//!
//! Per model and size it times, alternating in rotated order: fidget's 3D
//! rasterizer with its VM and with its JIT (in process, from the text to
//! the shaded image, as `fidget-cli render3d --mode shaded`), the same as
//! a whole process of this binary (`peer fidget-once`, writing a PNG),
//! imp's library in process as `imp render` calls it, the `imp render`
//! binary as a whole process (reading its `--stats`), and imp's library
//! with the camera closest to fidget's view. See `README.md`.

mod fidget_side;
mod imp_side;
mod mesh_side;
mod models;

use clap::{Parser, Subcommand};
use fidget_side::Eval;
use imp_side::View;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// imp against fidget on the same `.vm` models.
#[derive(Parser, Debug)]
#[command(name = "peer")]
struct Args {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// Models, comma-separated, from colonnade, prospero, csg100, csg1k, csg10k.
    #[arg(long, value_delimiter = ',', default_values_t = models::ALL.map(String::from))]
    models: Vec<String>,
    /// Image sizes (square, in pixels), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [512u32, 1024])]
    sizes: Vec<u32>,
    /// Timed runs of each tool per model and size (the table shows medians).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..))]
    runs: u32,
    /// Quick mode: colonnade and csg100 at 512x512, one run (overrides
    /// --models, --sizes and --runs).
    #[arg(long)]
    quick: bool,
    /// Threads for every tool.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// The `imp` binary timed as a whole process.
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../../target/release/imp"))]
    imp: PathBuf,
    /// The folder of colonnade.vm and prospero.vm (default: `shared/models`
    /// beside the repository).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models"))]
    models_dir: PathBuf,
    /// Keep the model files and the last run's images in this folder.
    #[arg(long)]
    keep: Option<PathBuf>,
    /// Also write every measurement as JSON lines to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Meshing: imp's mesher against fidget's at the same octree depths
    /// (alternating, medians of --runs; --models and --threads apply).
    Mesh {
        /// Octree depths (2^depth cells along each axis of [-1, 1]^3).
        #[arg(long, value_delimiter = ',', default_values_t = [7u8, 8])]
        depths: Vec<u8>,
    },
    /// One fidget render as a whole process (timed by the benchmark):
    /// read the file, render, shade, write a PNG.
    FidgetOnce {
        /// vm or jit.
        #[arg(long, default_value = "vm")]
        eval: String,
        /// Image size (square).
        #[arg(long)]
        size: u32,
        /// Threads.
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        /// The `.vm` file.
        file: PathBuf,
    },
}

/// What each tool measured over the runs of one model and size.
#[derive(Default)]
struct Row {
    model: String,
    size: u32,
    tape_ops: usize,
    fidget_tape: usize,
    vm: Vec<f64>,
    jit: Vec<f64>,
    vm_proc: Vec<f64>,
    imp: Vec<f64>,
    imp_proc: Vec<f64>,
    imp_fview: Vec<f64>,
    fidget_hits: usize,
    jit_hits: usize,
    imp_hits: usize,
    imp_proc_hits: f64,
    fview_hits: usize,
    evaluations: f64,
    mean_tape_len: f64,
    imp_total_s: Vec<f64>,
    fview_evaluations: u64,
    fview_mean_tape_len: f64,
    lipschitz: f64,
    notes: Vec<String>,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

fn best(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

/// The median of the runs' ratios `a[i] / b[i]` (each pair measured side by side).
fn ratio(a: &[f64], b: &[f64]) -> f64 {
    let r: Vec<f64> = a.iter().zip(b).map(|(x, y)| x / y).collect();
    median(&r)
}

fn rayon_pool(threads: usize) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        // imp's compiler recurses along the tape; `imp` runs it on a large stack too.
        .stack_size(256 << 20)
        .build()
        .map_err(|e| e.to_string())
}

fn fidget_once(eval: &str, size: u32, threads: usize, out: &Path, file: &Path) -> Result<(), String> {
    let eval = match eval {
        "vm" => Eval::Vm,
        "jit" => Eval::Jit,
        e => return Err(format!("unknown evaluator `{e}` (vm or jit)")),
    };
    let text = std::fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?;
    let pool = fidget::render::ThreadPool::Custom(rayon_pool(threads)?);
    let run = fidget_side::render(&text, size, eval, &pool)?;
    write_rgba(out, &run.rgba, size)
}

fn write_rgba(path: &Path, rgba: &[u8], size: u32) -> Result<(), String> {
    image::save_buffer(path, rgba, size, size, image::ExtendedColorType::Rgba8)
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// Times `peer fidget-once` as a whole process.
fn fidget_process(eval: Eval, file: &Path, size: u32, threads: usize, png: &Path) -> Result<f64, String> {
    let me = std::env::current_exe().map_err(|e| e.to_string())?;
    let start = Instant::now();
    let out = Command::new(me)
        .args(["fidget-once", "--eval", eval.name(), "--size", &size.to_string()])
        .args(["--threads", &threads.to_string()])
        .arg("--out")
        .arg(png)
        .arg(file)
        .output()
        .map_err(|e| e.to_string())?;
    let seconds = start.elapsed().as_secs_f64();
    if !out.status.success() {
        return Err(format!("fidget-once failed: {}", String::from_utf8_lossy(&out.stderr)));
    }
    Ok(seconds)
}

/// The tools, in the order of a run before rotation.
#[derive(Clone, Copy, Debug)]
enum Job {
    Vm,
    Jit,
    VmProc,
    Imp,
    ImpProc,
    ImpFidgetView,
}

const JOBS: [Job; 6] = [
    Job::Vm,
    Job::Jit,
    Job::Imp,
    Job::ImpProc,
    Job::VmProc,
    Job::ImpFidgetView,
];

struct Setup<'a> {
    args: &'a Args,
    dir: &'a Path,
    imp_pool: rayon::ThreadPool,
    fidget_pool: fidget::render::ThreadPool,
}

fn measure(s: &Setup, m: &models::Model, file: &Path, size: u32, runs: u32) -> Result<Row, String> {
    let mut row = Row {
        model: m.name.clone(),
        size,
        ..Row::default()
    };
    let tag = format!("{}-{size}", m.name);
    let keep = |r: u32| s.args.keep.is_some() && r + 1 == runs;
    let png = |what: &str| s.dir.join(format!("{tag}-{what}.png"));
    let vm_name = format!("{}.vm", m.name);
    for r in 0..runs {
        for k in 0..JOBS.len() {
            let job = JOBS[(k + r as usize) % JOBS.len()];
            match job {
                Job::Vm | Job::Jit => {
                    let eval = if matches!(job, Job::Vm) { Eval::Vm } else { Eval::Jit };
                    let run = fidget_side::render(&m.text, size, eval, &s.fidget_pool)?;
                    row.fidget_tape = run.tape_len;
                    if matches!(job, Job::Vm) {
                        row.vm.push(run.seconds);
                        row.fidget_hits = run.hit_pixels;
                    } else {
                        row.jit.push(run.seconds);
                        row.jit_hits = run.hit_pixels;
                    }
                    if keep(r) {
                        write_rgba(&png(&format!("fidget-{}", eval.name())), &run.rgba, size)?;
                    }
                }
                Job::VmProc => {
                    row.vm_proc.push(fidget_process(
                        Eval::Vm,
                        file,
                        size,
                        s.args.threads,
                        &png("fidget-vm-proc"),
                    )?);
                }
                Job::Imp | Job::ImpFidgetView => {
                    let view = if matches!(job, Job::Imp) {
                        View::Default
                    } else {
                        View::Fidget
                    };
                    let run = s
                        .imp_pool
                        .install(|| imp_side::render_in_process(&vm_name, &m.text, size, view))?;
                    row.tape_ops = run.tape_ops;
                    row.lipschitz = run.lipschitz;
                    if matches!(job, Job::Imp) {
                        row.imp.push(run.seconds);
                        row.imp_hits = run.hit_pixels;
                    } else {
                        row.imp_fview.push(run.seconds);
                        row.fview_hits = run.hit_pixels;
                        row.fview_evaluations = run.evaluations;
                        row.fview_mean_tape_len = run.mean_tape_len;
                    }
                    if keep(r) {
                        let what = if matches!(job, Job::Imp) {
                            "imp"
                        } else {
                            "imp-fidget-view"
                        };
                        imp::render::write_png(&png(what), &run.image.image).map_err(|e| e.to_string())?;
                    }
                }
                Job::ImpProc => {
                    let stats = s.dir.join(format!("{tag}-imp.json"));
                    let p = imp_side::render_process(&s.args.imp, file, size, &png("imp-proc"), &stats)?;
                    row.imp_proc.push(p.seconds);
                    row.imp_total_s.push(p.total_s);
                    row.evaluations = p.evaluations;
                    row.mean_tape_len = p.mean_tape_len;
                    row.imp_proc_hits = p.hit_pixels;
                    if row.lipschitz != 0.0 && (p.lipschitz / row.lipschitz - 1.0).abs() > 1e-9 {
                        row.notes.push(format!(
                            "imp render used L = {} where the library run used {}",
                            p.lipschitz, row.lipschitz
                        ));
                    }
                }
            }
        }
        eprintln!(
            "  {tag} run {}/{runs}: fidget vm {:.3} s, jit {:.3} s, vm proc {:.3} s; imp {:.3} s, proc {:.3} s, fidget view {:.3} s",
            r + 1,
            row.vm.last().unwrap(),
            row.jit.last().unwrap(),
            row.vm_proc.last().unwrap(),
            row.imp.last().unwrap(),
            row.imp_proc.last().unwrap(),
            row.imp_fview.last().unwrap()
        );
    }
    if row.jit_hits != row.fidget_hits {
        row.notes.push(format!(
            "fidget's JIT hit {} pixels, its VM {}",
            row.jit_hits, row.fidget_hits
        ));
    }
    if row.imp_proc_hits != row.imp_hits as f64 {
        row.notes.push(format!(
            "imp render hit {} pixels, the library run {}",
            row.imp_proc_hits, row.imp_hits
        ));
    }
    Ok(row)
}

fn table(rows: &[Row], runs: u32) -> String {
    let mut t = String::new();
    writeln!(
        t,
        "| model | ops | size | fidget VM s | fidget JIT s | imp s | imp / VM | fidget VM proc s | imp proc s | imp / VM proc | imp / JIT | imp evaluations | mean tape len | hits fidget | hits imp | imp fidget view s | fidget view / VM | hits imp fidget view |"
    )
    .unwrap();
    writeln!(t, "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |").unwrap();
    for r in rows {
        writeln!(
            t,
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.2} | {:.3} | {:.3} | {:.2} | {:.2} | {:.0} | {:.1} | {} | {} | {:.3} | {:.2} | {} |",
            r.model,
            r.tape_ops,
            r.size,
            median(&r.vm),
            median(&r.jit),
            median(&r.imp),
            ratio(&r.imp, &r.vm),
            median(&r.vm_proc),
            median(&r.imp_proc),
            ratio(&r.imp_proc, &r.vm_proc),
            ratio(&r.imp, &r.jit),
            r.evaluations,
            r.mean_tape_len,
            r.fidget_hits,
            r.imp_hits,
            median(&r.imp_fview),
            ratio(&r.imp_fview, &r.vm),
            r.fview_hits,
        )
        .unwrap();
    }
    writeln!(t).unwrap();
    writeln!(
        t,
        "Times are medians of {runs} alternating runs in rotated order; ratios are medians of the runs' ratios. Best of the runs:"
    )
    .unwrap();
    writeln!(t).unwrap();
    writeln!(
        t,
        "| model | size | fidget VM s | fidget JIT s | imp s | fidget VM proc s | imp proc s | imp render total_s | imp fidget view s |"
    )
    .unwrap();
    writeln!(t, "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |").unwrap();
    for r in rows {
        writeln!(
            t,
            "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            r.model,
            r.size,
            best(&r.vm),
            best(&r.jit),
            best(&r.imp),
            best(&r.vm_proc),
            best(&r.imp_proc),
            best(&r.imp_total_s),
            best(&r.imp_fview),
        )
        .unwrap();
    }
    t
}

fn json_line(r: &Row) -> String {
    use imp::json::Json;
    let nums = |v: &[f64]| Json::nums(v);
    let mut j = Json::obj([("model", Json::Str(r.model.clone()))]);
    j.set("size", Json::Num(f64::from(r.size)));
    j.set("imp_tape_ops", Json::Num(r.tape_ops as f64));
    j.set("fidget_vm_tape_len", Json::Num(r.fidget_tape as f64));
    j.set("lipschitz", Json::Num(r.lipschitz));
    j.set("fidget_vm_s", nums(&r.vm));
    j.set("fidget_jit_s", nums(&r.jit));
    j.set("fidget_vm_process_s", nums(&r.vm_proc));
    j.set("imp_s", nums(&r.imp));
    j.set("imp_process_s", nums(&r.imp_proc));
    j.set("imp_render_total_s", nums(&r.imp_total_s));
    j.set("imp_fidget_view_s", nums(&r.imp_fview));
    j.set("imp_evaluations", Json::Num(r.evaluations));
    j.set("imp_mean_tape_len", Json::Num(r.mean_tape_len));
    j.set("imp_fidget_view_evaluations", Json::Num(r.fview_evaluations as f64));
    j.set("imp_fidget_view_mean_tape_len", Json::Num(r.fview_mean_tape_len));
    j.set("fidget_hit_pixels", Json::Num(r.fidget_hits as f64));
    j.set("imp_hit_pixels", Json::Num(r.imp_hits as f64));
    j.set("imp_fidget_view_hit_pixels", Json::Num(r.fview_hits as f64));
    j.to_string()
}

fn run(args: Args) -> Result<(), String> {
    if let Some(Cmd::FidgetOnce {
        eval,
        size,
        threads,
        out,
        file,
    }) = &args.cmd
    {
        return fidget_once(eval, *size, *threads, out, file);
    }
    if let Some(Cmd::Mesh { depths }) = &args.cmd {
        return mesh_table(&args, depths);
    }
    let (names, sizes, runs) = if args.quick {
        (vec!["colonnade".to_string(), "csg100".to_string()], vec![512], 1)
    } else {
        (args.models.clone(), args.sizes.clone(), args.runs)
    };
    if !args.imp.is_file() {
        return Err(format!(
            "{}: no imp binary (build it with `cargo build --release` at the repository's root, or give --imp)",
            args.imp.display()
        ));
    }
    let dir = match &args.keep {
        Some(d) => d.clone(),
        None => std::env::temp_dir().join(format!("imp-peer-{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let setup = Setup {
        args: &args,
        dir: &dir,
        imp_pool: rayon_pool(args.threads)?,
        fidget_pool: fidget::render::ThreadPool::Custom(rayon_pool(args.threads)?),
    };
    let start = Instant::now();
    let mut rows = Vec::new();
    let mut origins = Vec::new();
    for name in &names {
        let m = models::model(name, &args.models_dir)?;
        let file = dir.join(format!("{}.vm", m.name));
        std::fs::write(&file, &m.text).map_err(|e| format!("{}: {e}", file.display()))?;
        for &size in &sizes {
            let row = measure(&setup, &m, &file, size, runs)?;
            if let Some(j) = &args.json {
                let mut line = json_line(&row);
                line.push('\n');
                use std::io::Write;
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(j)
                    .and_then(|mut f| f.write_all(line.as_bytes()))
                    .map_err(|e| format!("{}: {e}", j.display()))?;
            }
            rows.push(row);
        }
        let r = rows.last().unwrap();
        origins.push(format!(
            "- {}: {}; imp's tape {} ops, fidget's VM tape {}, imp's bound L = {:.3}",
            m.name, m.origin, r.tape_ops, r.fidget_tape, r.lipschitz
        ));
    }
    if args.keep.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    println!("{}", table(&rows, runs));
    println!("Models:");
    for o in &origins {
        println!("{o}");
    }
    let notes: Vec<String> = rows
        .iter()
        .flat_map(|r| r.notes.iter().map(move |n| format!("- {} {}: {n}", r.model, r.size)))
        .collect();
    if !notes.is_empty() {
        println!("\nNotes:");
        for n in notes {
            println!("{n}");
        }
    }
    println!(
        "\nViews differ: fidget renders [-1, 1]^3 orthographically looking down -z (hits: pixels with depth > 0); \
         imp's default (`hits imp`, `imp render`) is its 3/4 perspective view framing the box; \
         `imp fidget view` is imp's pinhole camera at z = 1000 looking down -z with [-1, 1]^2 filling the image, \
         the closest match to fidget's view.\n\
         {} threads per tool; whole run {:.1} s.",
        args.threads,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Times both meshers per model and depth, in alternating order, and
/// prints a Markdown table of the medians.
fn mesh_table(args: &Args, depths: &[u8]) -> Result<(), String> {
    let imp_pool = rayon_pool(args.threads)?;
    let fidget_pool = fidget::render::ThreadPool::Custom(rayon_pool(args.threads)?);
    println!("| model | depth | imp s | fidget s | imp / fidget | imp triangles | fidget triangles |");
    println!("| --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    for name in &args.models {
        let m = models::model(name, &args.models_dir)?;
        for &depth in depths {
            let (mut ti, mut tf) = (Vec::new(), Vec::new());
            let (mut ni, mut nf) = (0, 0);
            for run in 0..args.runs {
                let imp_run = || imp_pool.install(|| mesh_side::imp(&format!("{name}.vm"), &m.text, depth));
                let fidget_run = || mesh_side::fidget(&m.text, depth, &fidget_pool);
                let (i, f) = if run % 2 == 0 {
                    let i = imp_run()?;
                    (i, fidget_run()?)
                } else {
                    let f = fidget_run()?;
                    (imp_run()?, f)
                };
                ti.push(i.seconds);
                tf.push(f.seconds);
                (ni, nf) = (i.triangles, f.triangles);
            }
            println!(
                "| {name} | {depth} | {:.3} | {:.3} | {:.2} | {ni} | {nf} |",
                median(&ti),
                median(&tf),
                ratio(&ti, &tf)
            );
        }
    }
    println!("\n{} threads per tool, medians of {} runs.", args.threads, args.runs);
    Ok(())
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(2)
        }
    }
}
