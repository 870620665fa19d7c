//! Tests of the noise itself: gradient, seeds, periodicity, continuity,
//! batches, and its enclosures over boxes.

use super::proof::{climb, norm, random_point, uniform, unit};
use super::*;
use proptest::prelude::*;

#[test]
fn analytic_gradient_matches_finite_differences() {
    let mut st = 1u64;
    for seed in [0, 3, 99] {
        let n = Noise::new(seed);
        for _ in 0..2000 {
            let p = random_point(&mut st, 300.0);
            let (v, g) = n.value_grad(p);
            assert!((v - n.value(p)).abs() < 1e-13);
            let h = 1e-5;
            for j in 0..3 {
                let (mut a, mut b) = (p, p);
                a[j] += h;
                b[j] -= h;
                let fd = (n.value(a) - n.value(b)) / (2.0 * h);
                assert!((fd - g[j]).abs() < 1e-6, "at {p:?}: d{j} {} vs fd {fd}", g[j]);
            }
        }
    }
}

#[test]
fn sampled_extremes_stay_within_the_bounds() {
    let mut st = 5u64;
    for seed in [0, 1, 42, u64::MAX] {
        let n = Noise::new(seed);
        let gnorm = |p: [f64; 3]| norm(n.value_grad(p).1);
        let gx = |p: [f64; 3]| n.value_grad(p).1[0].abs();
        let (mut vmin, mut vmax, mut gmax, mut pmax) = (f64::MAX, f64::MIN, 0.0f64, 0.0f64);
        for _ in 0..300 {
            let p = random_point(&mut st, 256.0);
            vmax = vmax.max(climb(&|q| n.value(q), p, &mut st, 60));
            vmin = vmin.min(-climb(&|q| -n.value(q), p, &mut st, 60));
            gmax = gmax.max(climb(&gnorm, p, &mut st, 60));
            pmax = pmax.max(climb(&gx, p, &mut st, 60));
        }
        println!("seed {seed}: value in [{vmin:.4}, {vmax:.4}], max |grad| {gmax:.4}, max |d/dx| {pmax:.4}");
        assert!(vmax <= NOISE_MAX && -vmin <= NOISE_MAX);
        assert!(gmax <= NOISE_LIPSCHITZ && pmax <= NOISE_PARTIAL_MAX);
        // Roughly [-1, 1]: the range is used.
        assert!(vmax > 0.8 && vmin < -0.8, "[{vmin}, {vmax}]");
        assert!(gmax > 2.5, "{gmax}");
    }
}

#[test]
fn seeds_select_the_noise() {
    let mut st = 8u64;
    let points: Vec<[f64; 3]> = (0..100).map(|_| random_point(&mut st, 50.0)).collect();
    let values = |seed: u64| {
        let n = Noise::new(seed);
        points.iter().map(|&p| n.value(p)).collect::<Vec<_>>()
    };
    assert_eq!(values(7), values(7));
    assert_eq!(values(0), {
        let d = Noise::default();
        points.iter().map(|&p| d.value(p)).collect::<Vec<_>>()
    });
    let all: Vec<Vec<f64>> = (0..6).chain([u64::MAX]).map(values).collect();
    for i in 0..all.len() {
        for j in 0..i {
            let diff = all[i]
                .iter()
                .zip(&all[j])
                .filter(|(a, b)| (*a - *b).abs() > 1e-3)
                .count();
            assert!(diff > 50, "seeds {i} and {j} agree at {} of 100 points", 100 - diff);
        }
    }
}

#[test]
fn noise_is_periodic_and_zero_on_the_lattice() {
    let n = Noise::new(4);
    let mut st = 2u64;
    for _ in 0..200 {
        let p = random_point(&mut st, 100.0);
        let q = [p[0] + 256.0, p[1] - 512.0, p[2]];
        assert!((n.value(p) - n.value(q)).abs() < 1e-9);
        let k = p.map(f64::floor);
        assert_eq!(n.value(k), 0.0);
    }
}

#[test]
fn an_infinite_coordinate_counts_as_the_lattice_plane_255() {
    let n = Noise::new(4);
    let mut st = 5u64;
    for _ in 0..50 {
        let p = random_point(&mut st, 100.0);
        for axis in 0..3 {
            let mut plane = p;
            plane[axis] = 255.0;
            let (v, vg) = (n.value(plane), n.value_grad(plane));
            for inf in [f64::INFINITY, f64::NEG_INFINITY] {
                let mut q = p;
                q[axis] = inf;
                assert_eq!(n.value(q), v, "{q:?}");
                assert_eq!(n.value_grad(q), vg, "{q:?}");
            }
        }
        assert_eq!(n.value([f64::INFINITY, f64::NEG_INFINITY, p[2].floor()]), 0.0);
    }
    assert!(n.value([0.5, f64::NAN, 0.5]).is_nan());
}

#[test]
fn continuous_across_cell_faces() {
    let mut st = 3u64;
    let n = Noise::new(9);
    for _ in 0..500 {
        let k: [f64; 3] = std::array::from_fn(|_| (uniform(&mut st, -300.0, 300.0)).floor());
        let axis = (splitmix64(&mut st) % 3) as usize;
        let mut t: [f64; 3] = std::array::from_fn(|_| unit(&mut st));
        // The face t_axis = 1 of cell k is the face t_axis = 0 of its neighbour.
        t[axis] = 1.0;
        let mut k2 = k;
        k2[axis] += 1.0;
        let g1 = n.corner_gradients(k.map(wrap));
        let g2 = n.corner_gradients(k2.map(wrap));
        let mut t2 = t;
        t2[axis] = 0.0;
        let (v1, d1) = cell_value_grad(&g1, t);
        let (v2, d2) = cell_value_grad(&g2, t2);
        assert!((v1 - v2).abs() < 1e-14, "{v1} vs {v2}");
        for j in 0..3 {
            assert!((d1[j] - d2[j]).abs() < 1e-13, "d{j}: {} vs {}", d1[j], d2[j]);
        }
        // And through the public evaluation, just either side of the face.
        let mut p: [f64; 3] = std::array::from_fn(|i| k[i] + t[i]);
        p[axis] = k2[axis];
        let (mut a, mut b) = (p, p);
        a[axis] -= 1e-9;
        b[axis] += 1e-9;
        let ((va, ga), (vb, gb)) = (n.value_grad(a), n.value_grad(b));
        assert!((va - vb).abs() <= NOISE_LIPSCHITZ * 2e-9 + 1e-13);
        assert!((0..3).all(|j| (ga[j] - gb[j]).abs() < 1e-6));
    }
}

#[test]
fn split_matches_floor() {
    let mut st = 14u64;
    let big = 4503599627370496.0;
    let mut xs = vec![0.0, -0.0, 1.0, -1.0, 0.5, -0.5, -1e-300, big - 0.5, 0.5 - big];
    xs.extend([big, -big - 1.0, 1e300, -1e300, f64::INFINITY, f64::NEG_INFINITY]);
    xs.extend([
        1e20,
        -1e20,
        9.223372036854776e18,
        -9.223372036854776e18,
        2f64.powi(60) + 256.0,
        -3.0 * 2f64.powi(59),
    ]);
    xs.extend((0..10_000).map(|i| uniform(&mut st, -1.0, 1.0) * 10f64.powi(i % 17)));
    for x in xs {
        let (k, t) = split(x);
        if x.abs() < 1e15 {
            assert_eq!(k, wrap(x.floor()), "{x}");
        } else if x.is_finite() {
            // An integer: its remainder by 256, exactly (no saturating cast).
            assert_eq!(k, x.rem_euclid(256.0) as usize, "{x}");
        } else {
            assert_eq!(k, 255, "{x}");
        }
        let want = if x.is_finite() { x - x.floor() } else { 0.0 };
        assert_eq!(t, want, "{x}");
    }
    assert!(split(f64::NAN).1.is_nan());
}

#[test]
fn eval_batch_matches_value() {
    let n = Noise::new(17);
    let mut st = 4u64;
    let len = 1000;
    let mut xs: Vec<f64> = (0..len).map(|_| uniform(&mut st, -1e3, 1e3)).collect();
    let ys: Vec<f64> = (0..len).map(|_| uniform(&mut st, -1e3, 1e3)).collect();
    let zs: Vec<f64> = (0..len).map(|_| uniform(&mut st, -1.0, 1.0)).collect();
    xs[0] = 0.0;
    xs[1] = -1e-20;
    xs[2] = 3.0;
    xs[3] = 1e9 + 0.25;
    let mut out = vec![0.0; len];
    n.eval_batch(&xs, &ys, &zs, &mut out);
    for i in 0..len {
        assert_eq!(out[i], n.value([xs[i], ys[i], zs[i]]), "point {i}");
    }
}

#[test]
#[should_panic(expected = "different lengths")]
fn eval_batch_rejects_mismatched_slices() {
    let mut out = [0.0; 2];
    Noise::new(0).eval_batch(&[0.0; 2], &[0.0; 2], &[0.0; 3], &mut out);
}

#[test]
fn enclosures_of_a_point_are_tight() {
    let n = Noise::new(2);
    let mut st = 6u64;
    for _ in 0..200 {
        let p = random_point(&mut st, 100.0);
        let (v, g) = n.value_grad(p);
        let r = n.range(p, p);
        assert!(r.contains(v) && r.width() < 1e-11, "{r}");
        let gr = n.grad_range(p, p);
        assert!((0..3).all(|j| gr[j].contains(g[j]) && gr[j].width() < 1e-11));
    }
    // Far out or inverted boxes get the global bounds.
    let r = n.range([1e13; 3], [1e13 + 1.0; 3]);
    assert_eq!((r.lo, r.hi), (-NOISE_MAX, NOISE_MAX));
    let r = n.range([1.0; 3], [0.0; 3]);
    assert_eq!((r.lo, r.hi), (-NOISE_MAX, NOISE_MAX));
    let g = n.grad_range([0.0; 3], [5.0; 3]);
    assert_eq!((g[1].lo, g[1].hi), (-NOISE_PARTIAL_MAX, NOISE_PARTIAL_MAX));
}

#[test]
fn enclosures_shrink_with_the_box() {
    // On boxes of half-width 0.01 the enclosures are far inside the global ones.
    let n = Noise::new(0);
    let mut st = 10u64;
    let (mut rw, mut gw) = (0.0, 0.0);
    for _ in 0..200 {
        let c = random_point(&mut st, 100.0);
        let r = n.range(c.map(|x| x - 0.01), c.map(|x| x + 0.01));
        let g = n.grad_range(c.map(|x| x - 0.01), c.map(|x| x + 0.01));
        rw += r.width() / 200.0;
        gw += g[0].width() / 200.0;
    }
    println!("mean widths at half-width 0.01: value {rw:.4}, d/dx {gw:.4}");
    assert!(rw < 0.1 && gw < 0.5, "{rw} {gw}");
}

fn box_strategy() -> impl Strategy<Value = ([f64; 3], [f64; 3], [f64; 3])> {
    let c = prop::array::uniform3(-600.0f64..600.0);
    let w = prop::array::uniform3(prop_oneof![0.0f64..1e-3, 0.0f64..0.3, 0.0f64..3.0]);
    let s = prop::array::uniform3(0.0f64..1.0);
    (c, w, s)
}

proptest! {
    #[test]
    fn range_and_grad_range_hold_samples((c, w, s) in box_strategy(), seed in 0u64..4) {
        let n = Noise::new(seed);
        let lo: [f64; 3] = std::array::from_fn(|i| c[i] - w[i]);
        let hi: [f64; 3] = std::array::from_fn(|i| c[i] + w[i]);
        let r = n.range(lo, hi);
        let gr = n.grad_range(lo, hi);
        prop_assert!(r.lo >= -NOISE_MAX && r.hi <= NOISE_MAX);
        let mut st = s[0].to_bits() ^ s[1].to_bits();
        let corner: [f64; 3] = std::array::from_fn(|i| if s[i] < 0.5 { lo[i] } else { hi[i] });
        let mut points = vec![lo, hi, corner];
        for _ in 0..40 {
            points.push(std::array::from_fn(|i| lo[i] + (hi[i] - lo[i]) * unit(&mut st)));
        }
        for p in points {
            let (v, g) = n.value_grad(p);
            let v2 = n.value(p);
            prop_assert!(r.contains(v) && r.contains(v2), "{v} not in {r} at {p:?}");
            for j in 0..3 {
                prop_assert!(gr[j].contains(g[j]), "d{j} {} not in {} at {p:?}", g[j], gr[j]);
            }
        }
    }
}

// ----- a slow search (run with --release --ignored --nocapture) -----

#[test]
#[ignore]
fn search_extremes() {
    // Screen the cells of one period on a grid of local points, then hill-climb the best.
    for seed in [0u64, 1, 2] {
        let n = Noise::new(seed);
        let mut st = 13u64 + seed;
        let grid = [0.25, 0.5, 0.75];
        let mut top_g: Vec<(f64, [f64; 3])> = vec![];
        let mut top_v = top_g.clone();
        for x in 0..256 {
            for y in 0..256 {
                for z in 0..64 {
                    let (mut bg, mut bv) = ((0.0, [0.0; 3]), (0.0, [0.0; 3]));
                    for &a in &grid {
                        for &b in &grid {
                            for &c in &grid {
                                let p = [x as f64 + a, y as f64 + b, z as f64 + c];
                                let (v, g) = n.value_grad(p);
                                if norm(g) > bg.0 {
                                    bg = (norm(g), p);
                                }
                                if v.abs() > bv.0 {
                                    bv = (v.abs(), p);
                                }
                            }
                        }
                    }
                    top_g.push(bg);
                    top_v.push(bv);
                }
            }
            if x % 64 == 63 {
                top_g.sort_by(|a, b| b.0.total_cmp(&a.0));
                top_g.truncate(300);
                top_v.sort_by(|a, b| b.0.total_cmp(&a.0));
                top_v.truncate(300);
            }
        }
        let gnorm = |p: [f64; 3]| norm(n.value_grad(p).1);
        let vabs = |p: [f64; 3]| n.value(p).abs();
        let gm = top_g
            .iter()
            .map(|&(_, p)| (0..20).map(|_| climb(&gnorm, p, &mut st, 400)).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        let vm = top_v
            .iter()
            .map(|&(_, p)| (0..20).map(|_| climb(&vabs, p, &mut st, 400)).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        println!(
            "seed {seed}: max |grad| {gm:.5} (NOISE_LIPSCHITZ / it = {:.4}), max |value| {vm:.5} (NOISE_MAX / it = {:.4})",
            NOISE_LIPSCHITZ / gm,
            NOISE_MAX / vm
        );
        // The proven bounds hold what the search found, and are not
        // far above it (the search finds most of the maximum).
        assert!(gm <= NOISE_LIPSCHITZ && vm <= NOISE_MAX, "seed {seed}: {gm} {vm}");
        assert!(
            gm > 0.8 * NOISE_LIPSCHITZ && vm > 0.8 * NOISE_MAX,
            "seed {seed}: {gm} {vm}"
        );
    }
}
