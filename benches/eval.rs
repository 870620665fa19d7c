//! Batch evaluation: the tape interpreter against hand-written Rust closures
//! of the same functions, in points per second, and the two gradient
//! evaluators side by side (`cargo bench --bench eval`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use imp::compile::compile_source;
use imp::eval::{eval_grads_with_registers, BatchEval, Grad, GradEval, GradRegisters};
use imp::noise::Noise;

const PHI: f64 = 1.618_033_988_749_895;

fn barth(p: [f64; 3]) -> f64 {
    let (x, y, z) = (p[0], p[1], p[2]);
    let p2 = PHI * PHI;
    let r = x * x + y * y + z * z - 1.0;
    4.0 * (p2 * x * x - y * y) * (p2 * y * y - z * z) * (p2 * z * z - x * x) - (1.0 + 2.0 * PHI) * r * r
}

/// 12 blob centres on a ring and a helix.
fn centres() -> Vec<[f64; 3]> {
    (0..12)
        .map(|i| {
            let t = i as f64 * std::f64::consts::FRAC_PI_6;
            [t.cos() * 0.9, (i as f64 - 6.0) * 0.08, t.sin() * 0.9]
        })
        .collect()
}

fn wyvill(d2: f64, r: f64) -> f64 {
    let s = d2 / (r * r);
    if s >= 1.0 {
        0.0
    } else {
        1.0 - 4.0 / 9.0 * s * s * s + 17.0 / 9.0 * s * s - 22.0 / 9.0 * s
    }
}

fn blobs_source() -> String {
    let mut s = String::from("blobs b {\n");
    for c in centres() {
        s += &format!("  blob [{}, {}, {}] radius 0.6;\n", c[0], c[1], c[2]);
    }
    s + "}\nsurface 0.3 - b(p);\n"
}

fn noisy(n: &Noise, p: [f64; 3]) -> f64 {
    let mut f = 0.0;
    for i in 0..4 {
        let freq = 2f64.powi(i) * 2.0;
        let o = [5.371, 7.177, 3.839].map(|v| v * i as f64);
        f += 0.5f64.powi(i) * n.value([p[0] * freq + o[0], p[1] * freq + o[1], p[2] * freq + o[2]]);
    }
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0 + 0.2 * f
}

fn points(n: usize) -> [Vec<f64>; 3] {
    let mut s = 12345u64;
    let mut r = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 3.2 - 1.6
    };
    let mut xyz = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..n {
        for v in xyz.iter_mut() {
            v.push(r());
        }
    }
    xyz
}

/// Times the tape and the closure side by side on batches of 256 and 4096.
/// The closure is a generic parameter, so it is inlined like hand-written code.
fn compare<F: Fn([f64; 3]) -> f64>(c: &mut Criterion, name: &str, src: &str, closure: F) {
    let tape = compile_source(src).expect("bench surface compiles").tape;
    let mut group = c.benchmark_group(name);
    for &n in &[256usize, 4096] {
        let [xs, ys, zs] = points(n);
        let mut out = vec![0.0; n];
        group.throughput(Throughput::Elements(n as u64));
        let mut ev = BatchEval::new(&tape);
        group.bench_function(BenchmarkId::new("tape", n), |b| {
            b.iter(|| ev.eval(&xs, &ys, &zs, &mut out));
        });
        group.bench_function(BenchmarkId::new("closure", n), |b| {
            b.iter(|| {
                for (i, o) in out.iter_mut().enumerate() {
                    *o = closure([xs[i], ys[i], zs[i]]);
                }
            })
        });
    }
    group.finish();
}

/// Gradients of the tape on 4096 points: the op-by-op lanes of `Grad`
/// (`GradEval::eval_slice`) against the batch gradient evaluator, both in
/// chunks of 64 points as the renderer's shading asks for them.
fn gradients(c: &mut Criterion, name: &str, src: &str) {
    let tape = compile_source(src).expect("bench surface compiles").tape;
    let mut group = c.benchmark_group(format!("{name}_gradients"));
    let n = 4096;
    let [xs, ys, zs] = points(n);
    let mut out = vec![Grad::default(); n];
    group.throughput(Throughput::Elements(n as u64));
    let mut lanes = GradEval::new(&tape);
    group.bench_function("lanes", |b| {
        b.iter(|| {
            for k in (0..n).step_by(64) {
                let r = k..k + 64;
                lanes.eval_slice(&xs[r.clone()], &ys[r.clone()], &zs[r.clone()], &mut out[r]);
            }
        })
    });
    let mut regs = GradRegisters::default();
    group.bench_function("batch", |b| {
        b.iter(|| {
            for k in (0..n).step_by(64) {
                let r = k..k + 64;
                eval_grads_with_registers(
                    &tape,
                    &mut regs,
                    &xs[r.clone()],
                    &ys[r.clone()],
                    &zs[r.clone()],
                    &mut out[r],
                );
            }
        })
    });
    group.finish();
}

fn bench(c: &mut Criterion) {
    let barth_src = format!(
        "let phi = {PHI}; surface 4 * (phi^2 * x^2 - y^2) * (phi^2 * y^2 - z^2) * (phi^2 * z^2 - x^2) - (1 + 2 * phi) * (x^2 + y^2 + z^2 - 1)^2;"
    );
    compare(c, "barth_sextic", &barth_src, barth);
    let blob_centres = centres();
    compare(c, "blobs_12", &blobs_source(), |p| {
        let mut s = 0.0;
        for c in &blob_centres {
            let d2 = (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2);
            s += wyvill(d2, 0.6);
        }
        0.3 - s
    });
    let noise = Noise::new(0);
    compare(c, "noisy_sphere", "surface length(p) - 1 + 0.2 * fbm(p * 2, 4);", |p| {
        noisy(&noise, p)
    });
    gradients(c, "barth_sextic", &barth_src);
    gradients(c, "blobs_12", &blobs_source());
    gradients(c, "noisy_sphere", "surface length(p) - 1 + 0.2 * fbm(p * 2, 4);");
    gradients(
        c,
        "csg",
        "surface smin(max(abs(x) - 1, abs(y) - 0.5), sphere(p - [0.5, 0, 0], 0.7), 0.3) - 0.01 * box(p, [0.3, 0.3, 0.3]);",
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
