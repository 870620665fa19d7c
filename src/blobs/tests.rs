//! Tests of blob sets: kernels, index, evaluation and bounds.

use super::bounds::norm_up;
use super::kernel::{dk_point, k_point, slope_cap, WYVILL_PEAK_S};
use super::*;
use crate::interval::Interval;
use proptest::prelude::*;
use std::time::Instant;

const KERNELS: [Kernel; 3] = [Kernel::Wyvill, Kernel::Blinn, Kernel::Metaball];

/// SplitMix64.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn point(&mut self, a: f64, b: f64) -> [f64; 3] {
        [self.uniform(a, b), self.uniform(a, b), self.uniform(a, b)]
    }
}

/// `n` blobs with centres in `[-1, 1]^3`, radii `10^[lr0, lr1]`,
/// strengths in `[-1, 1.5]`.
fn random_blobs(rng: &mut Rng, n: usize, lr0: f64, lr1: f64) -> Vec<Blob> {
    (0..n)
        .map(|_| Blob {
            center: rng.point(-1.0, 1.0),
            radius: 10f64.powf(rng.uniform(lr0, lr1)),
            strength: rng.uniform(-1.0, 1.5),
        })
        .collect()
}

/// Brute-force sum over all blobs, truncated like the set, and the sum of
/// the terms' magnitudes.
fn brute(set: &BlobSet, v: [f64; 3]) -> (f64, f64) {
    let (mut sum, mut mag) = (0.0, 0.0);
    for b in set.blobs() {
        let q = dist(v, b.center) / b.radius;
        if q < set.cutoff() {
            let t = b.strength * set.kernel().value(q);
            sum += t;
            mag += t.abs();
        }
    }
    (sum, mag)
}

/// Exact (untruncated) value and gradient, brute force in `q`.
fn exact(set: &BlobSet, v: [f64; 3]) -> (f64, [f64; 3]) {
    let (mut sum, mut g) = (0.0, [0.0; 3]);
    for b in set.blobs() {
        let d = dist(v, b.center);
        let q = d / b.radius;
        sum += b.strength * set.kernel().value(q);
        if d > 0.0 {
            let f = b.strength * set.kernel().slope(q) / (b.radius * d);
            for a in 0..3 {
                g[a] += f * (v[a] - b.center[a]);
            }
        }
    }
    (sum, g)
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn norm(g: [f64; 3]) -> f64 {
    (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt()
}

#[test]
fn names_round_trip() {
    for k in KERNELS {
        assert_eq!(Kernel::from_name(k.name()), Some(k));
    }
    assert_eq!(Kernel::from_name("gauss"), None);
}

#[test]
fn kernels_match_language_formulas() {
    for i in 0..=3000 {
        let q = i as f64 * 0.0005;
        let wy = if q < 1.0 {
            1.0 - 4.0 / 9.0 * q.powi(6) + 17.0 / 9.0 * q.powi(4) - 22.0 / 9.0 * q.powi(2)
        } else {
            0.0
        };
        let mb = if q <= 1.0 / 3.0 {
            1.0 - 3.0 * q * q
        } else if q <= 1.0 {
            1.5 * (1.0 - q).powi(2)
        } else {
            0.0
        };
        let bl = (-4.0 * q * q).exp();
        assert!((Kernel::Wyvill.value(q) - wy).abs() < 1e-14, "wyvill {q}");
        assert!((Kernel::Metaball.value(q) - mb).abs() < 1e-14, "metaball {q}");
        assert!((Kernel::Blinn.value(q) - bl).abs() < 1e-14, "blinn {q}");
        // The rigorous point enclosures hold the formulas too.
        for (k, want) in [(Kernel::Wyvill, wy), (Kernel::Metaball, mb), (Kernel::Blinn, bl)] {
            let e = k_point(k, q * q);
            assert!(e.lo - 1e-14 <= want && want <= e.hi + 1e-14, "{k:?} {q} {e}");
            assert!(e.width() < 1e-14);
        }
    }
    assert_eq!(Kernel::Wyvill.value(0.0), 1.0);
    assert_eq!(Kernel::Metaball.value(1.0), 0.0);
    assert_eq!(Kernel::Wyvill.value(1.0), 0.0);
}

#[test]
fn slopes_are_derivatives_and_enclosed() {
    for k in KERNELS {
        for i in 1..4000 {
            let q = i as f64 * 0.0003 + 1e-4;
            let h = 1e-6;
            let fd = (k.value(q + h) - k.value(q - h)) / (2.0 * h);
            assert!((fd - k.slope(q)).abs() < 1e-5, "{k:?} q {q}: {fd} vs {}", k.slope(q));
            let e = dk_point(k, q * q);
            let ds = k.profile_ds(q * q);
            assert!(e.lo - 1e-13 <= ds && ds <= e.hi + 1e-13, "{k:?} {q}");
        }
    }
}

#[test]
fn monotone_in_s() {
    for k in KERNELS {
        let top = if k == Kernel::Blinn { 20.0 } else { 1.5 };
        let n = 200_000;
        let (mut pk, mut pd) = (k.profile(0.0), k.profile_ds(0.0));
        for i in 1..=n {
            let s = top * i as f64 / n as f64;
            let (kv, d) = (k.profile(s), k.profile_ds(s));
            assert!(d <= 0.0, "{k:?} dk/ds({s}) = {d} > 0");
            assert!(kv <= pk + 1e-15, "{k:?} k increases at {s}");
            assert!(d >= pd - 1e-12, "{k:?} dk/ds decreases at {s}: {pd} -> {d}");
            (pk, pd) = (kv, d);
        }
    }
}

#[test]
fn kernels_are_c1_and_c2_where_documented() {
    let second = |k: Kernel, q: f64, e: f64| (k.slope(q + e) - k.slope(q)) / e;
    // (kernel, breakpoint, C2 there?)
    let cases = [
        (Kernel::Wyvill, 1.0 / 3.0, true),
        (Kernel::Wyvill, 1.0, false),
        (Kernel::Metaball, 1.0 / 3.0, false),
        (Kernel::Metaball, 1.0, false),
        (Kernel::Blinn, 1.0 / 3.0, true),
        (Kernel::Blinn, 1.0, true),
    ];
    for (k, q0, c2) in cases {
        let e = 1e-8;
        assert!((k.value(q0 + e) - k.value(q0 - e)).abs() < 1e-7, "{k:?} C0 at {q0}");
        assert!((k.slope(q0 + e) - k.slope(q0 - e)).abs() < 1e-6, "{k:?} C1 at {q0}");
        let e = 1e-5;
        let left = second(k, q0 - 2.0 * e, e);
        let right = second(k, q0 + e, e);
        let jump = (right - left).abs();
        if c2 {
            assert!(jump < 1e-2, "{k:?} should be C2 at {q0}: jump {jump}");
        } else {
            assert!(jump > 1.0, "{k:?} should not be C2 at {q0}: jump {jump}");
        }
    }
    // The documented jumps: wyvill 40/9 at 1, metaball -6 | 3 and 3 | 0.
    let e = 1e-6;
    let wy = second(Kernel::Wyvill, 1.0 - 2.0 * e, e);
    assert!((wy - 40.0 / 9.0).abs() < 1e-3, "{wy}");
    let mb = second(Kernel::Metaball, 1.0 / 3.0 - 2.0 * e, e);
    assert!((mb + 6.0).abs() < 1e-3, "{mb}");
    let mb = second(Kernel::Metaball, 1.0 / 3.0 + e, e);
    assert!((mb - 3.0).abs() < 1e-3, "{mb}");
}

#[test]
fn max_slopes_match_dense_sampling() {
    // Exact suprema (40 digits computed with mpmath), and q*.
    let exact = [
        (Kernel::Wyvill, 1.583_429_747_740_170_6, 0.503_470_284_850_612_9),
        (Kernel::Blinn, 1.715_527_769_921_413_6, 0.353_553_390_593_273_8),
        (Kernel::Metaball, 2.0, 1.0 / 3.0),
    ];
    for (k, sup, qstar) in exact {
        let n = 2_000_000;
        let (mut best, mut at) = (0.0f64, 0.0);
        for i in 0..=n {
            let q = k.support() * i as f64 / n as f64;
            let g = k.slope(q).abs();
            assert!(g <= k.max_slope(), "{k:?}: slope {g} at {q} above max_slope");
            if g > best {
                (best, at) = (g, q);
            }
        }
        assert!(
            (best - k.max_slope()).abs() < 1e-6,
            "{k:?}: {best} vs {}",
            k.max_slope()
        );
        assert!((at - qstar).abs() < 1e-5, "{k:?}: peak at {at}, want {qstar}");
        assert!((k.peak() - qstar).abs() < 1e-12, "{k:?} peak()");
        assert!(k.max_slope() >= sup && k.max_slope() - sup < 1e-13, "{k:?}");
    }
    // Derived closed forms.
    let s = (51.0 - 1281f64.sqrt()) / 60.0;
    assert!((s - WYVILL_PEAK_S).abs() < 1e-16);
    let w = 8.0 / 45.0 * s.sqrt() * (22.0 - 17.0 * s);
    assert!((w - 1.583_429_747_740_170_6).abs() < 1e-14);
    assert!(((8.0 / std::f64::consts::E).sqrt() - 1.715_527_769_921_413_6).abs() < 1e-14);
}

#[test]
fn slope_cap_bounds_sampled_slopes() {
    let mut rng = Rng(11);
    for k in KERNELS {
        for _ in 0..2000 {
            let a = rng.uniform(0.0, 1.2);
            let b = a + rng.uniform(0.0, 0.3).powi(2);
            // Outward-rounded, as the box queries make them.
            let s = Interval::new((a * a).next_down(), (b * b).next_up());
            let cap = slope_cap(k, s);
            for j in 0..=20 {
                let q = a + (b - a) * j as f64 / 20.0;
                let g = k.slope(q).abs();
                // (f64 slopes carry ~1e-16 absolute rounding)
                let tol = cap * 1e-14 + 1e-15;
                assert!(g <= cap + tol, "{k:?} [{a}, {b}] at {q}: {g} > {cap}");
            }
        }
    }
}

#[test]
fn mean_visits_counts_blobs_near_a_query() {
    let row = |gap: f64| {
        let blobs = (0..20)
            .map(|i| Blob {
                center: [i as f64 * gap, 0.0, 0.0],
                radius: 0.5,
                strength: 1.0,
            })
            .collect();
        BlobSet::new(Kernel::Wyvill, blobs).mean_visits()
    };
    // Far apart, a query near one blob meets about one; packed at a
    // tenth of their radius, about ten.
    let (apart, packed) = (row(10.0), row(0.05));
    assert!((1.0..3.0).contains(&apart), "{apart}");
    assert!(packed > 3.0 * apart, "{packed} vs {apart}");
    assert_eq!(BlobSet::new(Kernel::Wyvill, vec![]).mean_visits(), 0.0);
}

#[test]
fn empty_set() {
    for k in KERNELS {
        let set = BlobSet::new(k, vec![]);
        assert!(set.is_empty());
        assert_eq!(set.len(), 0);
        assert_eq!(set.value([0.0; 3]), 0.0);
        assert_eq!(set.value_grad([1.0; 3]), (0.0, [0.0; 3]));
        let mut out = [1.0; 2];
        set.eval_batch(&[0.0, 1.0], &[0.0, 1.0], &[0.0, 1.0], &mut out);
        assert_eq!(out, [0.0, 0.0]);
        assert_eq!(set.range([-1.0; 3], [1.0; 3]), Interval::point(0.0));
        assert_eq!(set.grad_range([-1.0; 3], [1.0; 3]), [Interval::point(0.0); 3]);
        assert_eq!(set.lipschitz([-1.0; 3], [1.0; 3]), 0.0);
        let mut ids = vec![7];
        set.blobs_meeting([-1.0; 3], [1.0; 3], &mut ids);
        assert!(ids.is_empty());
        assert_eq!(set.index_stats().levels, 0);
    }
}

#[test]
fn boxes_out_of_every_support_take_the_short_path() {
    // No support meets the box: the short path of the gradient bounds
    // must give what the full one would (with the Blinn tails nonzero),
    // the same from `box_bounds` as from the three separate bounds.
    let blobs = vec![Blob {
        center: [0.0; 3],
        radius: 0.5,
        strength: 2.0,
    }];
    for k in KERNELS {
        let set = BlobSet::new(k, blobs.clone());
        let (lo, hi) = ([5.0, 5.0, 5.0], [6.0, 6.5, 7.0]);
        let (v, g, lip) = set.box_bounds(lo, hi);
        assert_eq!(v, set.range(lo, hi));
        assert_eq!(g, set.grad_range(lo, hi));
        assert_eq!(lip.to_bits(), set.lipschitz(lo, hi).to_bits(), "{k:?}");
        // What the full path gives: the tails, and the least of the
        // bounds `t` (norm and vertex bound `sqrt 3 t`).
        let (vt, t) = set.truncation();
        let tail = |t: f64| {
            if t > 0.0 {
                Interval::new(-t, t)
            } else {
                Interval::point(0.0)
            }
        };
        assert_eq!((v, g, lip), (tail(vt), [tail(t); 3], t), "{k:?}");
        assert!(lip < 1e-15 && v.mag() < 1e-15);
        assert!(!set.meets_any(lo, hi) && set.meets_any([-0.1; 3], [0.1; 3]));
    }
}

#[test]
fn unbounded_and_degenerate_boxes() {
    let mut rng = Rng(9);
    for k in KERNELS {
        let set = BlobSet::new(k, random_blobs(&mut rng, 20, -0.7, -0.2));
        let (lo, hi) = ([f64::NEG_INFINITY; 3], [f64::INFINITY; 3]);
        let r = set.range(lo, hi);
        let g = set.grad_range(lo, hi);
        let lip = set.lipschitz(lo, hi);
        let sum: f64 = set
            .blobs()
            .iter()
            .map(|b| b.strength.abs() * k.max_slope() / b.radius)
            .sum();
        assert!(r.is_finite() && lip.is_finite() && lip <= sum * 1.000_001 + 1e-12);
        let mut ids = Vec::new();
        set.blobs_meeting(lo, hi, &mut ids);
        assert_eq!(ids.len(), set.len());
        for _ in 0..200 {
            let p = rng.point(-2.0, 2.0);
            let (v, gv) = set.value_grad(p);
            assert!(r.contains(v));
            assert!((0..3).all(|a| g[a].contains(gv[a])));
            assert!(norm(gv) <= lip);
            // A point box.
            let gp = set.grad_range(p, p);
            assert!((0..3).all(|a| gp[a].contains(gv[a]) && gp[a].width() < 1e-9 * (1.0 + sum)));
            assert!(set.range(p, p).contains(v));
            assert!(set.lipschitz(p, p) >= norm(gv));
        }
        // A huge finite box.
        let (lo, hi) = ([-1e200; 3], [1e200; 3]);
        let lip = set.lipschitz(lo, hi);
        let g = set.grad_range(lo, hi);
        assert!(lip.is_finite() && lip <= sum * 1.000_001 + 1e-12);
        for _ in 0..50 {
            let (_, gv) = set.value_grad(rng.point(-2.0, 2.0));
            assert!(norm(gv) <= lip && (0..3).all(|a| g[a].contains(gv[a])));
        }
        let nan = [f64::NAN, 0.0, 0.0];
        assert_eq!(set.range(nan, [1.0; 3]), Interval::entire());
        // An undefined point is not beyond every radius: f is undefined there.
        let (v, g) = set.value_grad(nan);
        assert!(set.value(nan).is_nan() && v.is_nan() && g.iter().all(|c| c.is_nan()));
        let mut out = [0.0];
        set.eval_batch(&[f64::NAN], &[0.0], &[0.0], &mut out);
        assert!(out[0].is_nan());
        assert_eq!(set.lipschitz([1.0; 3], [0.0; 3]), f64::INFINITY);
    }
}

#[test]
#[should_panic(expected = "invalid blob")]
fn invalid_blob_is_rejected() {
    let b = Blob {
        center: [0.0; 3],
        radius: 0.0,
        strength: 1.0,
    };
    assert!(!b.is_valid());
    BlobSet::new(Kernel::Wyvill, vec![b]);
}

/// Random sets: uniform radii, radii over 2.5 decades, and outliers (a far
/// blob, a huge blob, two blobs at the same centre).
fn test_sets(rng: &mut Rng, k: Kernel) -> Vec<BlobSet> {
    let mut mixed = random_blobs(rng, 300, -2.0, 0.5);
    mixed.push(Blob {
        center: [40.0, -3.0, 2.0],
        radius: 0.2,
        strength: 2.0,
    });
    mixed.push(Blob {
        center: [0.0, 0.5, 0.0],
        radius: 6.0,
        strength: -0.5,
    });
    mixed.push(mixed[0]);
    vec![
        BlobSet::new(k, random_blobs(rng, 200, -0.7, -0.5)),
        BlobSet::new(k, mixed),
        BlobSet::new(k, random_blobs(rng, 1, -0.3, -0.3)),
    ]
}

#[test]
fn index_matches_brute_force() {
    let mut rng = Rng(1);
    for k in KERNELS {
        for set in test_sets(&mut rng, k) {
            let mut pts: Vec<[f64; 3]> = (0..3000).map(|_| rng.point(-3.0, 3.0)).collect();
            pts.extend((0..200).map(|_| rng.point(-60.0, 60.0)));
            pts.extend(set.blobs().iter().take(20).map(|b| b.center));
            pts.push([40.1, -3.0, 2.0]);
            let xs: Vec<f64> = pts.iter().map(|p| p[0]).collect();
            let ys: Vec<f64> = pts.iter().map(|p| p[1]).collect();
            let zs: Vec<f64> = pts.iter().map(|p| p[2]).collect();
            let mut out = vec![f64::NAN; pts.len()];
            set.eval_batch(&xs, &ys, &zs, &mut out);
            let mut nonzero = 0;
            for (p, &o) in pts.iter().zip(&out) {
                let v = set.value(*p);
                assert_eq!(o.to_bits(), v.to_bits(), "batch vs value at {p:?}");
                assert_eq!(set.value_grad(*p).0.to_bits(), v.to_bits());
                let (b, mag) = brute(&set, *p);
                assert!((v - b).abs() <= 1e-13 * (1.0 + mag), "{k:?} {p:?}: {v} vs {b}");
                let (e, _) = exact(&set, *p);
                assert!((v - e).abs() <= 1e-13 * (1.0 + mag) + set.truncation().0);
                nonzero += usize::from(v != 0.0);
            }
            assert!(nonzero > 5, "{k:?}: test points miss the set");
        }
    }
}

#[test]
fn value_grad_matches_finite_differences() {
    let mut rng = Rng(2);
    for k in KERNELS {
        for set in test_sets(&mut rng, k).into_iter().skip(1) {
            // |d2B/dv2| <= sum |w| 10 / R^2 bounds the central-difference error.
            let c2: f64 = set
                .blobs()
                .iter()
                .map(|b| b.strength.abs() * 10.0 / (b.radius * b.radius))
                .sum();
            for _ in 0..500 {
                let p = rng.point(-1.5, 1.5);
                let (v, g) = set.value_grad(p);
                let h = 1e-6;
                for a in 0..3 {
                    let (mut p1, mut p0) = (p, p);
                    p1[a] += h;
                    p0[a] -= h;
                    let fd = (set.value(p1) - set.value(p0)) / (2.0 * h);
                    let tol = h * c2 + 1e-7 * (1.0 + v.abs());
                    assert!((fd - g[a]).abs() <= tol, "{k:?} {p:?} axis {a}: {fd} vs {}", g[a]);
                }
                let (_, ge) = exact(&set, p);
                for a in 0..3 {
                    assert!((ge[a] - g[a]).abs() <= 1e-9 * (1.0 + c2) + set.truncation().1);
                }
            }
        }
    }
}

#[test]
fn blinn_cutoff_and_truncation() {
    let mut rng = Rng(3);
    let set = BlobSet::new(Kernel::Blinn, random_blobs(&mut rng, 50, -1.0, -0.3));
    assert_eq!(set.cutoff(), 4.0);
    let (vt, gt) = set.truncation();
    assert!(vt > 0.0 && vt < 1e-25 && gt > 0.0 && gt < 1e-23, "{vt} {gt}");
    // A huge total strength pushes the cutoff out, keeping the bound.
    let heavy: Vec<Blob> = (0..10)
        .map(|i| Blob {
            center: [i as f64, 0.0, 0.0],
            radius: 1e-3,
            strength: 1e20,
        })
        .collect();
    let set = BlobSet::new(Kernel::Blinn, heavy);
    assert!(set.cutoff() > 4.0);
    let (vt, gt) = set.truncation();
    assert!(vt < BLINN_TRUNCATION && gt < BLINN_TRUNCATION);
    // Just outside the cutoff the exact value is within the bound of 0.
    let q = set.cutoff() * 1.000_001;
    let p = [1e-3 * q, 0.0, 0.0];
    assert_eq!(set.value(p), 0.0);
    assert!(exact(&set, p).0 < vt);
    assert!(Kernel::Wyvill.support() == 1.0 && Kernel::Blinn.support() == 4.0);
}

#[test]
fn an_untruncated_blinn_is_its_formula_everywhere() {
    let blob = Blob {
        center: [0.5, 0.0, 0.0],
        radius: 2.0,
        strength: 1.0,
    };
    let set = BlobSet::untruncated(Kernel::Blinn, vec![blob]);
    assert_eq!(set.truncation(), (0.0, 0.0));
    // Beyond the usual cutoff (q = 4) the kernel is still exp(-4 q^2) > 0.
    for q in [3.9f64, 4.0, 5.0, 9.0, 13.0, 13.6] {
        let p = [0.5 + 2.0 * q, 0.0, 0.0];
        let want = (-4.0 * q * q).exp();
        assert!(want > 0.0);
        assert!(
            (set.value(p) - want).abs() <= 1e-12 * want,
            "q {q}: {} vs {want}",
            set.value(p)
        );
        let (v, g) = set.value_grad(p);
        assert!(v > 0.0 && g[0] < 0.0, "q {q}: {v} {g:?}");
    }
    // Where exp underflows both are 0, and so is what the set computes.
    assert_eq!(set.value([0.5 + 2.0 * 14.0, 0.0, 0.0]), 0.0);
    // A set keeps its cheap cutoff.
    assert_eq!(BlobSet::new(Kernel::Blinn, vec![blob]).cutoff(), 4.0);
}

#[test]
fn uniform_10k_lists_are_short() {
    let mut rng = Rng(4);
    let mut blobs: Vec<Blob> = (0..10_000)
        .map(|_| Blob {
            center: rng.point(-2.0, 2.0),
            radius: rng.uniform(0.2, 0.3),
            strength: 1.0,
        })
        .collect();
    // A few huge blobs get their own level instead of flooding the lists.
    blobs.extend((0..5).map(|i| Blob {
        center: [i as f64 - 2.0, 0.0, 0.0],
        radius: 3.0,
        strength: -0.1,
    }));
    let t = Instant::now();
    let set = BlobSet::new(Kernel::Wyvill, blobs);
    let build = t.elapsed().as_secs_f64();
    let st = set.index_stats();
    println!("10 005 blobs: build {:.1} ms (debug), {st:?}", build * 1e3);
    // ~156 blobs per unit^3, support ball 0.065 => ~10 per point on average.
    assert_eq!(st.levels, 2);
    assert!(st.max_list < 150, "{st:?}");
    assert!(st.entries < 60 * set.len(), "{st:?}");
    for _ in 0..300 {
        let p = rng.point(-2.5, 2.5);
        let (b, mag) = brute(&set, p);
        assert!((set.value(p) - b).abs() <= 1e-13 * (1.0 + mag));
    }
}

fn arb_blobs() -> impl Strategy<Value = (Kernel, Vec<Blob>)> {
    let blob =
        (prop::array::uniform3(-1.0f64..1.0), -1.5f64..0.2, -1.0f64..1.5).prop_map(|(center, lr, strength)| Blob {
            center,
            radius: 10f64.powf(lr),
            strength,
        });
    (0usize..3, prop::collection::vec(blob, 0..14)).prop_map(|(k, v)| (KERNELS[k], v))
}

fn arb_box() -> impl Strategy<Value = ([f64; 3], [f64; 3])> {
    (prop::array::uniform3(-1.6f64..1.6), prop::array::uniform3(-3.0f64..0.5)).prop_map(|(lo, lw)| {
        let hi = std::array::from_fn(|a| lo[a] + 10f64.powf(lw[a]));
        (lo, hi)
    })
}

fn arb_fracs() -> impl Strategy<Value = Vec<[f64; 3]>> {
    let t = prop_oneof![Just(0.0), Just(1.0), 0.0f64..1.0];
    prop::collection::vec([t.clone(), t.clone(), t], 12)
}

fn at(lo: [f64; 3], hi: [f64; 3], t: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|a| (lo[a] + (hi[a] - lo[a]) * t[a]).clamp(lo[a], hi[a]))
}

proptest! {
    #[test]
    fn range_contains_values((k, blobs) in arb_blobs(), (lo, hi) in arb_box(), ts in arb_fracs()) {
        let set = BlobSet::new(k, blobs);
        let r = set.range(lo, hi);
        for t in ts {
            let p = at(lo, hi, t);
            let v = set.value(p);
            prop_assert!(r.contains(v), "{k:?} {r} misses {v} at {p:?}");
            let e = exact(&set, p).0;
            prop_assert!(r.contains(e), "{k:?} {r} misses exact {e} at {p:?}");
        }
    }

    #[test]
    fn grad_range_contains_gradients((k, blobs) in arb_blobs(), (lo, hi) in arb_box(), ts in arb_fracs()) {
        let set = BlobSet::new(k, blobs);
        let g = set.grad_range(lo, hi);
        let lip = set.lipschitz(lo, hi);
        for t in ts {
            let p = at(lo, hi, t);
            let (_, gv) = set.value_grad(p);
            let (_, ge) = exact(&set, p);
            for a in 0..3 {
                prop_assert!(g[a].contains(gv[a]), "{k:?} axis {a}: {} misses {}", g[a], gv[a]);
                prop_assert!(g[a].contains(ge[a]), "{k:?} axis {a}: {} misses exact {}", g[a], ge[a]);
            }
            prop_assert!(lip >= norm(gv), "{k:?} lipschitz {lip} < |grad| {}", norm(gv));
            prop_assert!(lip >= norm(ge) * (1.0 - 1e-12), "{k:?} lipschitz {lip} < exact {}", norm(ge));
        }
    }

    #[test]
    fn box_bounds_are_range_grad_range_and_lipschitz((k, blobs) in arb_blobs(), (lo, hi) in arb_box()) {
        let set = BlobSet::new(k, blobs);
        let (v, g, lip) = set.box_bounds(lo, hi);
        prop_assert_eq!(v, set.range(lo, hi));
        prop_assert_eq!(g, set.grad_range(lo, hi));
        prop_assert_eq!(lip.to_bits(), set.lipschitz(lo, hi).to_bits());
    }

    #[test]
    fn blobs_meeting_is_exactly_the_touching_blobs((k, blobs) in arb_blobs(), (lo, hi) in arb_box()) {
        let set = BlobSet::new(k, blobs);
        let mut ids = Vec::new();
        set.blobs_meeting(lo, hi, &mut ids);
        prop_assert!(ids.windows(2).all(|w| w[0] < w[1]));
        prop_assert_eq!(set.meets_any(lo, hi), !ids.is_empty());
        for (i, b) in set.blobs().iter().enumerate() {
            let d2: f64 = (0..3)
                .map(|a| (lo[a] - b.center[a]).max(b.center[a] - hi[a]).max(0.0).powi(2))
                .sum();
            let rho2 = (b.radius * set.cutoff()).powi(2);
            let listed = ids.binary_search(&(i as u32)).is_ok();
            if d2 < rho2 * (1.0 - 1e-9) {
                prop_assert!(listed, "blob {i} meets the box but is not listed");
            }
            if d2 > rho2 * (1.0 + 1e-9) {
                prop_assert!(!listed, "blob {i} misses the box but is listed");
            }
        }
    }
}

/// The largest `|grad B|` found by sampling `[-2, 2]^3` on a lattice and
/// hill-climbing from the 30 best lattice points.
fn best_sampled_grad(set: &BlobSet) -> f64 {
    let (a, w, m) = (-2.0, 4.0, 80);
    let gn = |p: [f64; 3]| norm(set.value_grad(p).1);
    let mut samples: Vec<(f64, [f64; 3])> = Vec::new();
    for i in 0..=m {
        for j in 0..=m {
            for l in 0..=m {
                let p = [i, j, l].map(|t| a + w * t as f64 / m as f64);
                samples.push((gn(p), p));
            }
        }
    }
    samples.sort_by(|x, y| y.0.total_cmp(&x.0));
    let mut best = 0.0f64;
    for &(mut g, mut p) in samples.iter().take(30) {
        let mut step = w / m as f64;
        while step > 1e-7 {
            let mut moved = false;
            for a in 0..3 {
                for sgn in [-1.0, 1.0] {
                    let mut q = p;
                    q[a] += sgn * step;
                    let gq = gn(q);
                    if gq > g {
                        (g, p, moved) = (gq, q, true);
                    }
                }
            }
            if !moved {
                step *= 0.5;
            }
        }
        best = best.max(g);
    }
    best
}

/// Brute force: max of `lipschitz(cell)` over the `n^3` cells of `[-2, 2]^3`.
fn max_cell_lipschitz_brute(set: &BlobSet, n: usize) -> f64 {
    let h = 4.0 / n as f64;
    let mut lip = 0.0f64;
    for i in 0..n {
        for j in 0..n {
            for l in 0..n {
                let lo = [i, j, l].map(|t| -2.0 + t as f64 * h);
                lip = lip.max(set.lipschitz(lo, lo.map(|x| x + h)));
            }
        }
    }
    lip
}

/// Cell of an octree over `[-2, 2]^3`, ordered by its Lipschitz bound.
struct Node(f64, [f64; 3], u32);
impl PartialEq for Node {
    fn eq(&self, o: &Self) -> bool {
        self.0 == o.0
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

/// Max of `lipschitz(cell)` over the `(2^depth)^3` cells of `[-2, 2]^3`,
/// by best-first branch and bound. Coarser cells are keyed by the part of
/// the bound that is inclusion-monotone (direct componentwise norm and
/// slope sum; interval arithmetic is inclusion-isotone), which is at
/// least `lipschitz` of every finest cell inside, so the first finest
/// cell popped has the largest bound of all.
fn max_cell_lipschitz(set: &BlobSet, depth: u32) -> f64 {
    let key = |lo: [f64; 3], hi: [f64; 3], d: u32| {
        if d == depth {
            set.lipschitz(lo, hi)
        } else {
            let gb = set.grad_bounds(lo, hi);
            norm_up(gb.naive).min(gb.slope_sum.hi)
        }
    };
    let mut heap = std::collections::BinaryHeap::new();
    heap.push(Node(key([-2.0; 3], [2.0; 3], 0), [-2.0; 3], 0));
    while let Some(Node(bound, lo, d)) = heap.pop() {
        if d == depth {
            return bound;
        }
        let h = 4.0 / f64::from(1u32 << (d + 1));
        for c in 0..8 {
            let clo: [f64; 3] = std::array::from_fn(|a| lo[a] + h * f64::from((c >> a) & 1));
            let b = key(clo, clo.map(|x| x + h), d + 1);
            assert!(b <= bound, "bound not inclusion-monotone");
            heap.push(Node(b, clo, d + 1));
        }
    }
    unreachable!("the heap never empties before the finest level")
}

fn twelve(k: Kernel, seed: u64) -> BlobSet {
    let mut rng = Rng(seed);
    let blobs = (0..12)
        .map(|_| Blob {
            center: rng.point(-1.0, 1.0),
            radius: rng.uniform(0.4, 0.9),
            strength: rng.uniform(-0.5, 1.5),
        })
        .collect();
    BlobSet::new(k, blobs)
}

#[test]
fn lipschitz_is_tight_on_fine_cells() {
    for k in KERNELS {
        let set = twelve(k, 5);
        let best = best_sampled_grad(&set);
        // The branch and bound agrees with brute force.
        let brute = max_cell_lipschitz_brute(&set, 16);
        assert_eq!(brute, max_cell_lipschitz(&set, 4), "{k:?}");
        let ratios: Vec<f64> = (4..=7).map(|d| max_cell_lipschitz(&set, d) / best).collect();
        println!("{k:?}: max |grad| sampled {best:.6}; max cell bound / it, 16^3..128^3: {ratios:.4?}");
        assert!(ratios.iter().all(|&r| r >= 1.0), "{k:?}: unsound");
        assert!(ratios.windows(2).all(|w| w[1] <= w[0]), "{k:?}: finer cells looser");
        assert!(ratios[3] <= 1.5, "{k:?}: ratio {} at 128^3", ratios[3]);
    }
}

/// Smallest wall time of `reps` runs of `f`, in seconds (the machine is
/// shared: the minimum is the least disturbed run).
fn best_of(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// `cargo test --release -- --ignored --nocapture timing`
#[test]
#[ignore]
fn timing() {
    use std::hint::black_box;
    for (k, r) in [
        (Kernel::Wyvill, 0.15),
        (Kernel::Wyvill, 0.25),
        (Kernel::Wyvill, 0.35),
        (Kernel::Metaball, 0.25),
        (Kernel::Blinn, 0.1),
    ] {
        let mut rng = Rng(6);
        let blobs: Vec<Blob> = (0..10_000)
            .map(|_| Blob {
                center: rng.point(-2.0, 2.0),
                radius: r * rng.uniform(0.8, 1.2),
                strength: rng.uniform(-0.2, 1.0),
            })
            .collect();
        let build = best_of(7, || {
            black_box(BlobSet::new(k, black_box(blobs.clone())));
        });
        let set = BlobSet::new(k, blobs.clone());
        let st = set.index_stats();
        // Coherent points: a 100 x 100 x 20 lattice slab in scan order;
        // random points in the set's cube.
        let (mut xs, mut ys, mut zs) = (vec![], vec![], vec![]);
        for i in 0..20 {
            for j in 0..100 {
                for l in 0..100 {
                    xs.push(-2.0 + 0.04 * l as f64);
                    ys.push(-2.0 + 0.04 * j as f64);
                    zs.push(-0.4 + 0.04 * i as f64);
                }
            }
        }
        let m = xs.len();
        let (mut xr, mut yr, mut zr) = (vec![], vec![], vec![]);
        for _ in 0..m {
            let p = rng.point(-2.0, 2.0);
            xr.push(p[0]);
            yr.push(p[1]);
            zr.push(p[2]);
        }
        let mut out = vec![0.0; m];
        let coherent = best_of(9, || set.eval_batch(&xs, &ys, &zs, black_box(&mut out)));
        let random = best_of(9, || set.eval_batch(&xr, &yr, &zr, black_box(&mut out)));
        let (coherent, random) = (coherent * 1e9 / m as f64, random * 1e9 / m as f64);
        let supports = (0..2000)
            .map(|p| {
                let v = [xr[p], yr[p], zr[p]];
                let inside = |b: &&Blob| dist(v, b.center) < b.radius * set.cutoff();
                blobs.iter().filter(inside).count()
            })
            .sum::<usize>() as f64
            / 2000.0;
        let scanned = (0..m)
            .map(|p| {
                let v = [xr[p], yr[p], zr[p]];
                let len = |lv: &Level| lv.cell_of(v).map_or(0, |c| BlobSet::list(lv, c).len());
                set.levels.iter().map(len).sum::<usize>()
            })
            .sum::<usize>() as f64
            / m as f64;
        // Calibration: the same kernel on 32 contiguous blobs per point.
        let few = BlobSet::new(k, blobs[..32].to_vec());
        let calib = best_of(9, || {
            let mut acc = 0.0;
            for p in 0..20_000 {
                let v = black_box([xr[p], yr[p], zr[p]]);
                for q in &few.packed {
                    let d = [v[0] - q.c[0], v[1] - q.c[1], v[2] - q.c[2]];
                    let s = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) * q.inv_r2;
                    acc += q.st * few.kernel.profile(s.min(few.s_cut));
                }
            }
            black_box(acc);
        }) * 1e9
            / (20_000.0 * 32.0);
        let boxes: Vec<[f64; 3]> = (0..5000).map(|_| rng.point(-2.0, 1.95)).collect();
        let per_box = |f: &dyn Fn([f64; 3], [f64; 3]) -> f64| {
            best_of(5, || {
                for lo in &boxes {
                    black_box(f(*lo, lo.map(|x| x + 0.05)));
                }
            }) * 1e6
                / boxes.len() as f64
        };
        let t_range = per_box(&|lo, hi| set.range(lo, hi).hi);
        let t_lip = per_box(&|lo, hi| set.lipschitz(lo, hi));
        let meeting = boxes
            .iter()
            .map(|lo| {
                let mut ids = Vec::new();
                set.blobs_meeting(*lo, lo.map(|x| x + 0.05), &mut ids);
                ids.len()
            })
            .sum::<usize>() as f64
            / boxes.len() as f64;
        println!(
            "{k:?} R {r}: build {:.2} ms, {st:?}; {supports:.1} supports and {scanned:.1} \
             list entries per point; eval_batch {coherent:.1} ns/pt coherent, {random:.1} \
             ns/pt random (plain loop {calib:.2} ns/term); 0.05 box ({meeting:.1} blobs): \
             range {t_range:.2} us, lipschitz {t_lip:.2} us",
            build * 1e3,
        );
        assert!(build < 0.1);
    }
    for k in KERNELS {
        let set = twelve(k, 5);
        let best = best_sampled_grad(&set);
        let t = Instant::now();
        let r: Vec<f64> = (4..=9).map(|d| max_cell_lipschitz(&set, d) / best).collect();
        let secs = t.elapsed().as_secs_f64();
        println!("{k:?}: tightness ratios 16^3..512^3 {r:.4?} ({secs:.2} s)");
    }
}
