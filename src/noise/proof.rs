//! The proofs of the noise's constants ([`RAW_VALUE_BOUND`],
//! [`RAW_GRAD_BOUND`] and the partial bound): branch and bound over boxes
//! of local coordinates and patches of directions, as the module doc of
//! `noise` sets out (each test fails unless every box is bounded below
//! its target); and tests that the bounds are attained and that the
//! bounding code holds sampled configurations.

use super::enclose::*;
use super::*;

/// A box of local coordinates.
type TBox = [Interval; 3];

/// Upper bound of `h(v) = max_{g in S} g . v` (the sum of the two largest
/// `|v_i|`) over a box of vectors `v`.
fn h_upper(v: &[Interval; 3]) -> f64 {
    let m = v.map(|x| x.mag());
    (m[0] + m[1])
        .next_up()
        .max((m[0] + m[2]).next_up())
        .max((m[1] + m[2]).next_up())
}

/// `g . v` for a vector `g` of point coefficients.
fn dot_iv(g: [f64; 3], v: &[Interval; 3]) -> Interval {
    v[0].scale(g[0]).add(v[1].scale(g[1])).add(v[2].scale(g[2]))
}

/// Enclosure of the second derivative of the fade, `60 t (1 - t) (1 - 2t)`.
fn d2fade_iv(t: Interval) -> Interval {
    let one = Interval::point(1.0);
    t.mul(one.sub(t)).mul(one.sub(t.scale(2.0))).scale(60.0)
}

/// What the bounds need of a box of local coordinates.
struct Local {
    /// Weights, their gradients and offsets over the box.
    cw: CellWeights,
    /// `hess[c][j][k]`: second derivatives of the weight of corner `c` over the box.
    hess: [[[Interval; 3]; 3]; 8],
    /// Weights, their gradients and offsets at the box's midpoint.
    mid: CellWeights,
    /// `t - midpoint` over the box.
    off: [Interval; 3],
}

impl Local {
    fn new(t: &TBox) -> Self {
        let m = t.map(|i| Interval::point(i.mid()));
        let one = Interval::point(1.0);
        // f[l][order][bit]: derivative of that order of the weight factor along axis l.
        let f: [[[Interval; 2]; 3]; 3] = std::array::from_fn(|l| {
            let s = fade_iv(t[l]);
            let d = dfade_iv(t[l]);
            let dd = d2fade_iv(t[l]);
            [[one.sub(s), s], [d.neg(), d], [dd.neg(), dd]]
        });
        let mut hess = [[[one; 3]; 3]; 8];
        for (c, hc) in hess.iter_mut().enumerate() {
            let bits = [c & 1, (c >> 1) & 1, (c >> 2) & 1];
            for j in 0..3 {
                for k in j..3 {
                    let mut p = one;
                    for l in 0..3 {
                        p = p.mul(f[l][(j == l) as usize + (k == l) as usize][bits[l]]);
                    }
                    hc[j][k] = p;
                    hc[k][j] = p;
                }
            }
        }
        Local {
            cw: CellWeights::new(*t),
            hess,
            mid: CellWeights::new(m),
            off: std::array::from_fn(|j| t[j].sub(m[j])),
        }
    }
}

/// One linear upper model `alpha + beta . delta` (with `beta` an enclosure) of a
/// corner's share over the box, `delta` being the offset from the box's midpoint.
#[derive(Clone, Copy)]
struct Model {
    alpha: f64,
    beta: [Interval; 3],
}

/// The models of the 8 corners (at most 12 each).
struct Models {
    m: [[Model; 12]; 8],
    n: [usize; 8],
}

impl Models {
    fn new() -> Self {
        let z = Model {
            alpha: 0.0,
            beta: [Interval::point(0.0); 3],
        };
        Models {
            m: [[z; 12]; 8],
            n: [0; 8],
        }
    }

    /// Adds the models of corner `c` for every lattice gradient `g` that maximises
    /// `g . v` for some `v` of the box `vb` (a superset: `g`'s nonzero entries
    /// `g_i v_i` can be at least the smallest `|v_k|` on its zero entry `k`): the
    /// share is `g . v(t)` with `g . v(mid) <= sum_i g_i a_i` and
    /// `d/dt_l (g . v) in sum_i g_i p[i][l] + g_l x`.
    fn push(&mut self, c: usize, vb: &[Interval; 3], a: &[Interval; 3], p: &[[Interval; 3]; 3], x: Interval) {
        let signed = |s: f64, v: Interval| if s > 0.0 { v } else { v.neg() };
        for (i, j, k) in [(0, 1, 2), (0, 2, 1), (1, 2, 0)] {
            let floor = vb[k].mig();
            for (si, sj) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                if signed(si, vb[i]).hi < floor || signed(sj, vb[j]).hi < floor {
                    continue;
                }
                let mut beta = [Interval::point(0.0); 3];
                for (l, b) in beta.iter_mut().enumerate() {
                    *b = signed(si, p[i][l]).add(signed(sj, p[j][l]));
                }
                beta[i] = beta[i].add(signed(si, x));
                beta[j] = beta[j].add(signed(sj, x));
                self.m[c][self.n[c]] = Model {
                    alpha: signed(si, a[i]).add(signed(sj, a[j])).hi,
                    beta,
                };
                self.n[c] += 1;
            }
        }
    }

    /// Upper bound of `sum_c max_models (alpha + beta . delta)` over the box of
    /// offsets: the function is convex in `delta`, so its maximum is at a vertex.
    fn bound(&self, off: &[Interval; 3]) -> f64 {
        let lin = |b: Interval, d: f64| {
            if d >= 0.0 {
                (b.hi * d).next_up()
            } else {
                (b.lo * d).next_up()
            }
        };
        let mut best = f64::NEG_INFINITY;
        for vertex in 0..8 {
            let delta: [f64; 3] = std::array::from_fn(|j| if (vertex >> j) & 1 == 1 { off[j].hi } else { off[j].lo });
            let mut sum = 0.0f64;
            for c in 0..8 {
                assert!(self.n[c] > 0, "a corner without a candidate gradient");
                let mut share = f64::NEG_INFINITY;
                for m in &self.m[c][..self.n[c]] {
                    let mut s = m.alpha;
                    for (b, d) in m.beta.iter().zip(delta) {
                        s = (s + lin(*b, d)).next_up();
                    }
                    share = share.max(s);
                }
                sum = (sum + share).next_up();
            }
            best = best.max(sum);
        }
        best
    }
}

/// Upper bound over the box of `max_G phi_G = sum_c w_c h(d_c)` (raw units): the
/// natural interval bound when it is at most `enough`, else the smaller of it and
/// the first-order model bound (polynomials `w_c g . d_c`).
fn value_upper(l: &Local, enough: f64) -> f64 {
    let (cw, cm) = (&l.cw, &l.mid);
    let naive = (0..8).fold(0.0f64, |s, c| {
        (s + (cw.w[c].hi * h_upper(&cw.d[c])).next_up()).next_up()
    });
    if naive <= enough {
        return naive;
    }
    let mut models = Models::new();
    for c in 0..8 {
        // d/dt_l (w_c g . d_c) = sum_i g_i d_i dw_l + g_l w_c.
        let mut p = [[Interval::point(0.0); 3]; 3];
        for (i, pi) in p.iter_mut().enumerate() {
            for (l, pil) in pi.iter_mut().enumerate() {
                *pil = cw.d[c][i].mul(cw.dw[c][l]);
            }
        }
        let a = cm.d[c].map(|di| di.mul(cm.w[c]));
        models.push(c, &cw.d[c], &a, &p, cw.w[c]);
    }
    naive.min(models.bound(&l.off))
}

/// `v_c = w_c e + (grad w_c . e) d_c`, whose `h` is corner `c`'s share of `F(t, e)`.
fn corner_vector(cw: &CellWeights, c: usize, e: [f64; 3]) -> [Interval; 3] {
    let de = dot_iv(e, &cw.dw[c]);
    std::array::from_fn(|i| cw.w[c].scale(e[i]).add(de.mul(cw.d[c][i])))
}

/// Upper bound over the box of `F(t, e) = max_G e . grad phi_G = sum_c h(v_c)`, as
/// in [`value_upper`] with the polynomials `(g . e) w_c + (grad w_c . e) (g . d_c)`.
fn direction_upper(l: &Local, e: [f64; 3], enough: f64) -> f64 {
    let (cw, cm) = (&l.cw, &l.mid);
    let v: [[Interval; 3]; 8] = std::array::from_fn(|c| corner_vector(cw, c, e));
    let naive = v.iter().fold(0.0f64, |s, vc| (s + h_upper(vc)).next_up());
    if naive <= enough {
        return naive;
    }
    let mut models = Models::new();
    for (c, vc) in v.iter().enumerate() {
        // d/dt_m = sum_i g_i (e_i dw_m + d_i (H e)_m) + g_m (grad w_c . e).
        let de = dot_iv(e, &cw.dw[c]);
        let he: [Interval; 3] = std::array::from_fn(|m| dot_iv(e, &l.hess[c][m]));
        let mut p = [[Interval::point(0.0); 3]; 3];
        for (i, pi) in p.iter_mut().enumerate() {
            for (m, pim) in pi.iter_mut().enumerate() {
                *pim = cw.dw[c][m].scale(e[i]).add(cw.d[c][i].mul(he[m]));
            }
        }
        models.push(c, vc, &corner_vector(cm, c, e), &p, de);
    }
    naive.min(models.bound(&l.off))
}

/// A box of local coordinates times a patch `{e_2 = 1, e_0 in a, e_1 in b}` of
/// directions.
#[derive(Clone, Copy, Debug)]
struct DBox {
    t: TBox,
    a: Interval,
    b: Interval,
}

/// Upper bound of `max_G u . grad phi_G` over the t-box and the unit directions `u`
/// of the patch's cone, `|m| max_k F(t, c_k) / (c_k . m)` over the patch corners
/// `c_k` ([`direction_upper`] told `enough` so as to meet `target`); once a
/// corner shows the box is above `target`, the partial maximum is returned.
/// Patches outside `|e_0| <= |e_1|` give `-inf`.
fn lipschitz_upper(d: &DBox, target: f64) -> f64 {
    if d.a.mig() > d.b.mag() {
        return f64::NEG_INFINITY;
    }
    let loc = Local::new(&d.t);
    let m = [d.a.mid(), d.b.mid(), 1.0];
    let norm_m = dot_iv(m, &m.map(Interval::point)).sqrt().hi;
    let mut best = 0.0f64;
    for k in 0..4 {
        let e = [[d.a.lo, d.a.hi][k & 1], [d.b.lo, d.b.hi][k >> 1], 1.0];
        let dot = dot_iv(e, &m.map(Interval::point));
        assert!(dot.lo > 0.0);
        // Only saves work: any returned value is an upper bound.
        let enough = target * dot.lo / norm_m * (1.0 - 1e-9);
        let f = direction_upper(&loc, e, enough);
        best = best.max(Interval::point(f).div(dot).hi);
        if best * norm_m > target {
            break;
        }
    }
    Interval::point(best).mul(Interval::point(norm_m)).hi
}

fn halves(i: Interval) -> (Interval, Interval) {
    let m = i.mid();
    (Interval::new(i.lo, m), Interval::new(m, i.hi))
}

fn split_t(t: &TBox) -> (TBox, TBox) {
    let k = (0..3).fold(0, |k, i| if t[i].width() > t[k].width() { i } else { k });
    let (l, r) = halves(t[k]);
    let (mut a, mut b) = (*t, *t);
    a[k] = l;
    b[k] = r;
    (a, b)
}

fn width_t(t: &TBox) -> f64 {
    t.iter().map(|i| i.width()).fold(0.0, f64::max)
}

/// How much wider than local-coordinate widths patch widths may grow before they
/// are split (tuned: it minimises the number of boxes).
const PATCH_RATIO: f64 = 8.0;

fn split_d(d: &DBox) -> (DBox, DBox) {
    let (mut l, mut r) = (*d, *d);
    if width_t(&d.t) * PATCH_RATIO >= d.a.width().max(d.b.width()) {
        (l.t, r.t) = split_t(&d.t);
    } else if d.a.width() >= d.b.width() {
        (l.a, r.a) = halves(d.a);
    } else {
        (l.b, r.b) = halves(d.b);
    }
    (l, r)
}

/// Depth-first branch and bound proving `upper(box, target) <= target` on a
/// cover of the root; `Err` when a box of width below `1e-6` is still above.
fn prove<B: Copy + std::fmt::Debug>(
    root: B,
    upper: impl Fn(&B, f64) -> f64,
    split: impl Fn(&B) -> (B, B),
    width: impl Fn(&B) -> f64,
    target: f64,
) -> Result<usize, String> {
    let mut stack = vec![root];
    let mut n = 0usize;
    while let Some(b) = stack.pop() {
        n += 1;
        let u = upper(&b, target);
        if u <= target {
            continue;
        }
        if width(&b) < 1e-6 {
            return Err(format!("bound {u} > {target} on {b:?}"));
        }
        let (l, r) = split(&b);
        stack.push(l);
        stack.push(r);
    }
    Ok(n)
}

fn half_cube() -> TBox {
    [Interval::new(0.0, 0.5); 3]
}

fn value_box_upper(t: &TBox, target: f64) -> f64 {
    if t[0].lo > t[1].hi || t[1].lo > t[2].hi {
        return f64::NEG_INFINITY; // outside t_0 <= t_1 <= t_2
    }
    value_upper(&Local::new(t), target)
}

fn partial_box_upper(t: &TBox, target: f64) -> f64 {
    if t[1].lo > t[2].hi {
        return f64::NEG_INFINITY; // outside t_1 <= t_2
    }
    direction_upper(&Local::new(t), [1.0, 0.0, 0.0], target)
}

fn root_d() -> DBox {
    DBox {
        t: half_cube(),
        a: Interval::new(-1.0, 1.0),
        b: Interval::new(-1.0, 1.0),
    }
}

fn width_d(d: &DBox) -> f64 {
    width_t(&d.t).max(d.a.width()).max(d.b.width())
}

#[test]
fn value_bound_is_proven() {
    let r = prove(half_cube(), value_box_upper, split_t, width_t, RAW_VALUE_BOUND);
    assert!(r.is_ok(), "{r:?}");
}

#[test]
fn partial_bound_is_proven() {
    let r = prove(half_cube(), partial_box_upper, split_t, width_t, RAW_GRAD_BOUND);
    assert!(r.is_ok(), "{r:?}");
}

#[test]
fn lipschitz_bound_is_proven() {
    let r = prove(root_d(), lipschitz_upper, split_d, width_d, RAW_GRAD_BOUND);
    assert!(r.is_ok(), "{r:?}");
}

#[test]
fn a_bound_below_the_maximum_is_not_proven() {
    // The machinery can fail: 1.03 is below the attained 1.03635.
    assert!(prove(half_cube(), value_box_upper, split_t, width_t, 1.03).is_err());
}

#[test]
fn public_constants_cover_the_raw_bounds() {
    let s = Interval::point(SCALE);
    assert!(s.mul(Interval::point(RAW_VALUE_BOUND)).hi <= NOISE_MAX);
    assert!(s.mul(Interval::point(RAW_GRAD_BOUND)).hi <= NOISE_LIPSCHITZ);
    assert!(s.mul(Interval::point(RAW_GRAD_BOUND)).hi <= NOISE_PARTIAL_MAX);
    const { assert!(NOISE_PARTIAL_MAX <= NOISE_LIPSCHITZ) };
}

// ----- helpers -----

/// Uniform in `[0, 1)`.
pub(super) fn unit(state: &mut u64) -> f64 {
    (splitmix64(state) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

pub(super) fn uniform(state: &mut u64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * unit(state)
}

pub(super) fn random_point(state: &mut u64, r: f64) -> [f64; 3] {
    std::array::from_fn(|_| uniform(state, -r, r))
}

pub(super) fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The configuration that maximises `sum_c g_c . v_c` corner by corner.
fn best_config(v: impl Fn(usize) -> [f64; 3]) -> [[f64; 3]; 8] {
    std::array::from_fn(|c| {
        let vc = v(c);
        let score = |g: &[f64; 3]| g[0] * vc[0] + g[1] * vc[1] + g[2] * vc[2];
        *GRADIENTS.iter().max_by(|a, b| score(a).total_cmp(&score(b))).unwrap()
    })
}

/// Local hill climbing from `p`: the best value of `f` found.
pub(super) fn climb(f: &impl Fn([f64; 3]) -> f64, mut p: [f64; 3], state: &mut u64, steps: usize) -> f64 {
    let mut best = f(p);
    let mut step = 0.05;
    for _ in 0..steps {
        let q: [f64; 3] = std::array::from_fn(|i| p[i] + step * uniform(state, -1.0, 1.0));
        let v = f(q);
        if v > best {
            best = v;
            p = q;
            step *= 1.5;
        } else {
            step = (step * 0.8).max(1e-7);
        }
    }
    best
}

// ----- the bounds are tight and the bounding code is sound -----

#[test]
fn bounds_are_attained() {
    // Gradient: at the centre along x.
    let t = [0.5; 3];
    let cw = CellWeights::new(t.map(Interval::point));
    let g = best_config(|c| corner_vector(&cw, c, [1.0, 0.0, 0.0]).map(|i| i.mid()));
    let (_, d) = cell_value_grad(&g, t);
    assert!(
        (norm(d) - 3.75).abs() < 1e-12 && (d[0].abs() - 3.75).abs() < 1e-12,
        "{d:?}"
    );
    // Value: near (0.355, 0.482, 0.5).
    let t = [0.35523, 0.48193, 0.5];
    let cw = CellWeights::new(t.map(Interval::point));
    let g = best_config(|c| cw.d[c].map(|i| i.mid()));
    let (v, _) = cell_value_grad(&g, t);
    assert!(v > 1.03635 && v <= RAW_VALUE_BOUND, "{v}");
}

#[test]
fn bounding_functions_hold_sampled_configurations() {
    let mut st = 11u64;
    for i in 0..400 {
        // A random sub-box of [0, 1/2]^3 (the bounds are valid on all of [0, 1]^3).
        let w = 0.5 * 0.5f64.powi(i % 9);
        let t: TBox = std::array::from_fn(|_| {
            let lo = uniform(&mut st, 0.0, 0.5 - w);
            Interval::new(lo, lo + w)
        });
        let loc = Local::new(&t);
        let a = uniform(&mut st, -1.0, 1.0 - w);
        let b = uniform(&mut st, -1.0, 1.0 - w);
        let d = DBox {
            t,
            a: Interval::new(a, a + w),
            b: Interval::new(b, b + w),
        };
        let e = [uniform(&mut st, -1.0, 1.0), uniform(&mut st, -1.0, 1.0), 1.0];
        let (vu, du) = (
            value_upper(&loc, f64::NEG_INFINITY),
            direction_upper(&loc, e, f64::NEG_INFINITY),
        );
        let lu = lipschitz_upper(&d, f64::INFINITY);
        for _ in 0..20 {
            let p: [f64; 3] = std::array::from_fn(|j| uniform(&mut st, t[j].lo, t[j].hi));
            let pw = CellWeights::new(p.map(Interval::point));
            // Random and worst configurations.
            let random: [[f64; 3]; 8] = std::array::from_fn(|_| GRADIENTS[(splitmix64(&mut st) % 12) as usize]);
            let worst_v = best_config(|c| pw.d[c].map(|i| i.mid()));
            let worst_e = best_config(|c| corner_vector(&pw, c, e).map(|i| i.mid()));
            let u = [uniform(&mut st, d.a.lo, d.a.hi), uniform(&mut st, d.b.lo, d.b.hi), 1.0];
            let u = u.map(|x| x / norm(u));
            let worst_u = best_config(|c| corner_vector(&pw, c, u).map(|i| i.mid()));
            for g in [random, worst_v, worst_e, worst_u] {
                let (v, grad) = cell_value_grad(&g, p);
                let along = |e: [f64; 3]| grad[0] * e[0] + grad[1] * e[1] + grad[2] * e[2];
                assert!(v <= vu, "value {v} > {vu}");
                assert!(along(e) <= du, "directional {} > {du}", along(e));
                if d.a.mig() <= d.b.mag() {
                    assert!(along(u) <= lu, "unit directional {} > {lu}", along(u));
                }
            }
        }
    }
}
