//! The pruner's cost per op of the tape it prunes (`cargo bench --bench prune`),
//! on fidget's colonnade and prospero models (`../shared/models`, or the
//! folder in `IMP_MODELS`) and on a generated union of spheres, over a box
//! that holds the whole model and over small boxes at its surface.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use imp::compile::{compile_source, compile_vm};
use imp::eval::IntervalEval;
use imp::prune::Pruner;
use imp::tape::Tape;

/// A union of `n` small spheres on a grid in [-1, 1]^3.
fn spheres(n: usize) -> Tape {
    let side = (n as f64).cbrt().ceil() as usize;
    let terms: Vec<String> = (0..n)
        .map(|i| {
            let c = [i % side, i / side % side, i / side / side].map(|k| -1.0 + 2.0 * (k as f64 + 0.5) / side as f64);
            format!("sphere(p - [{}, {}, {}], {})", c[0], c[1], c[2], 0.4 / side as f64)
        })
        .collect();
    let mut expr = terms[0].clone();
    for t in &terms[1..] {
        expr = format!("min({expr}, {t})");
    }
    compile_source(&format!("bounds [-1, -1, -1] .. [1, 1, 1]; surface {expr};"))
        .expect("compiles")
        .tape
}

fn models() -> Vec<(String, Tape)> {
    let dir =
        std::env::var("IMP_MODELS").unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/models").into());
    let mut out = vec![("spheres64".to_string(), spheres(64))];
    for name in ["colonnade", "prospero"] {
        if let Ok(text) = std::fs::read_to_string(format!("{dir}/{name}.vm")) {
            out.push((name.to_string(), compile_vm(&text).expect("compiles").tape));
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("prune");
    for (name, tape) in models() {
        group.throughput(Throughput::Elements(tape.len() as u64));
        let boxes = [
            ("whole", [-1.0; 3], [1.0; 3]),
            ("small", [0.1, 0.1, -0.05], [0.15, 0.15, 0.0]),
        ];
        for (size, lo, hi) in boxes {
            let mut pruner = Pruner::new();
            group.bench_function(BenchmarkId::new(&name, size), |b| {
                b.iter(|| pruner.prune(&tape, lo, hi))
            });
            // The interval pass alone, the part of a prune that no pruner can skip.
            let mut eval = IntervalEval::new(&tape);
            group.bench_function(BenchmarkId::new(format!("{name}/interval"), size), |b| {
                b.iter(|| eval.eval(lo, hi))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
