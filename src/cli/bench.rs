//! `imp bench`: what the tape costs, in points per second and ns per op.

use super::input::load;
use super::{CliError, SurfaceArgs};
use crate::eval::BatchEval;
use crate::json::Json;
use rayon::prelude::*;
use std::time::Instant;

/// Arguments of `imp bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    surface: SurfaceArgs,
    /// Points evaluated per run, on a regular grid over the bounds box
    /// (over the axes the surface depends on); default 2^20, fewer for
    /// tapes over 1 024 ops (2^30 op evaluations a run, at least 4 096
    /// points), so that a long tape is timed in seconds too.
    #[arg(long)]
    points: Option<usize>,
    /// Points per evaluator call, from 1 to 8 192 (default): a renderer's
    /// rays of one tape come a few to a few hundred at a time.
    #[arg(long, default_value_t = CHUNK)]
    batch: usize,
    /// Worker threads (default, or 0: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// The default points per run, and the op evaluations a run of a long
/// tape takes at most by default (see [`BenchArgs`]).
const DEFAULT_POINTS: usize = 1 << 20;
const DEFAULT_OP_POINTS: usize = 1 << 30;
const MIN_DEFAULT_POINTS: usize = 4096;

/// Points per parallel task.
const CHUNK: usize = 8192;

/// Most points per run: their coordinates and values take 2 GB.
const MAX_POINTS: usize = 1 << 26;

/// Most worker threads.
const MAX_THREADS: usize = 1024;

/// A regular grid of about `n` points over the used axes of the box.
fn grid(lo: [f64; 3], hi: [f64; 3], used: [bool; 3], n: usize) -> [Vec<f64>; 3] {
    let dims = used.iter().filter(|&&u| u).count().max(1);
    let side = ((n as f64).powf(1.0 / dims as f64).round() as usize).max(1);
    let count = [0, 1, 2].map(|i| if used[i] { side } else { 1 });
    let total = count[0] * count[1] * count[2];
    let mut xyz = [
        Vec::with_capacity(total),
        Vec::with_capacity(total),
        Vec::with_capacity(total),
    ];
    let coord = |i: usize, k: usize| {
        if count[i] == 1 {
            0.5 * (lo[i] + hi[i])
        } else {
            lo[i] + (hi[i] - lo[i]) * (k as f64 + 0.5) / count[i] as f64
        }
    };
    for k in 0..count[2] {
        for j in 0..count[1] {
            for i in 0..count[0] {
                xyz[0].push(coord(0, i));
                xyz[1].push(coord(1, j));
                xyz[2].push(coord(2, k));
            }
        }
    }
    xyz
}

/// Runs the benchmark.
pub fn run(a: BenchArgs) -> Result<u8, CliError> {
    if let Some(points) = a.points.filter(|p| !(1..=MAX_POINTS).contains(p)) {
        return Err(CliError::Usage(format!(
            "--points must be from 1 to {MAX_POINTS}, found {points}"
        )));
    }
    if !(1..=CHUNK).contains(&a.batch) {
        return Err(CliError::Usage(format!(
            "--batch must be from 1 to {CHUNK}, found {}",
            a.batch
        )));
    }
    if a.threads.is_some_and(|t| t > MAX_THREADS) {
        return Err(CliError::Usage(format!("--threads must be at most {MAX_THREADS}")));
    }
    let l = load(&a.surface)?;
    let tape = &l.surface.tape;
    let points = a
        .points
        .unwrap_or_else(|| (DEFAULT_OP_POINTS / tape.len().max(1)).clamp(MIN_DEFAULT_POINTS, DEFAULT_POINTS));
    let [xs, ys, zs] = grid(l.surface.bounds.lo, l.surface.bounds.hi, tape.used_axes(), points);
    let n = xs.len();
    let threads = a.threads.filter(|&t| t > 0).unwrap_or_else(rayon::current_num_threads);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start {threads} threads: {e}")))?;
    let mut out = vec![0.0; n];
    let mut best = f64::INFINITY;
    let started = Instant::now();
    let mut runs = 0;
    // Best of several runs, at least 3 and at least about one second.
    while runs < 3 || (started.elapsed().as_secs_f64() < 1.0 && runs < 50) {
        let t = Instant::now();
        pool.install(|| {
            out.par_chunks_mut(CHUNK).enumerate().for_each_init(
                || BatchEval::new(tape),
                |ev, (c, o)| {
                    for (b, o) in o.chunks_mut(a.batch).enumerate() {
                        let s = c * CHUNK + b * a.batch;
                        let e = s + o.len();
                        ev.eval(&xs[s..e], &ys[s..e], &zs[s..e], o);
                    }
                },
            )
        });
        best = best.min(t.elapsed().as_secs_f64());
        runs += 1;
    }
    let checksum: f64 = out.iter().filter(|v| v.is_finite()).sum();
    let points_per_s = n as f64 / best;
    let ns_per_op_point = best * 1e9 / (n as f64 * tape.len() as f64);
    if a.json {
        let j = Json::obj([
            ("file", Json::Str(l.name.clone())),
            ("points", Json::Num(n as f64)),
            ("batch", Json::Num(a.batch as f64)),
            ("threads", Json::Num(threads as f64)),
            ("tape_ops", Json::Num(tape.len() as f64)),
            ("seconds", Json::Num(best)),
            ("points_per_s", Json::Num(points_per_s)),
            ("ns_per_op_point", Json::Num(ns_per_op_point)),
            ("runs", Json::Num(runs as f64)),
            ("checksum", Json::Num(checksum)),
        ]);
        outln!("{j}");
    } else {
        outln!(
            "{}: {} ops, {} points, {} thread(s), best of {runs} runs",
            l.name,
            tape.len(),
            n,
            threads
        );
        outln!("time        {:.3} ms", best * 1e3);
        outln!("throughput  {:.3e} points/s", points_per_s);
        outln!("cost        {:.4} ns per op per point", ns_per_op_point);
    }
    Ok(0)
}
