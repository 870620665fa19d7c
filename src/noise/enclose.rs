//! Interval enclosures of the noise and of its gradient over boxes:
//! [`Noise::range`] and [`Noise::grad_range`], and the enclosures of the
//! fade and of a cell's corner weights that they (and the proofs) use.

use super::*;

/// Largest coordinate magnitude for which [`Noise::range`] and [`Noise::grad_range`]
/// look at the lattice; beyond it they return the global bounds.
const BIG: f64 = 1.0e12;

/// Absolute slack added to the enclosures so that they also hold the values
/// computed by [`Noise::value`] and [`Noise::value_grad`] in floating point.
const FLOAT_SLACK: f64 = 1.0e-12;

/// Enclosure of [`fade`] over `t`, which must lie in `[0, 1]` (fade is increasing).
pub(super) fn fade_iv(t: Interval) -> Interval {
    let at = |x: f64| {
        let x = Interval::point(x);
        let inner = x.mul(x.scale(6.0).sub(Interval::point(15.0)));
        x.mul(x).mul(x).mul(inner.add(Interval::point(10.0)))
    };
    Interval::new(at(t.lo).lo.max(0.0), at(t.hi).hi.min(1.0))
}

/// Enclosure of [`dfade`] over `t`, which must lie in `[0, 1]`:
/// `30 q^2` with `q = t (1 - t)`, which increases up to `1/2` and decreases after.
pub(super) fn dfade_iv(t: Interval) -> Interval {
    let q = |x: f64| {
        let x = Interval::point(x);
        x.mul(Interval::point(1.0).sub(x))
    };
    let (qa, qb) = (q(t.lo), q(t.hi));
    let lo = qa.lo.min(qb.lo).max(0.0);
    let hi = if t.lo <= 0.5 && 0.5 <= t.hi {
        0.25
    } else {
        qa.hi.max(qb.hi)
    };
    Interval::new(lo, hi).square().scale(30.0)
}

/// The intersection of two enclosures of the same set.
fn meet(a: Interval, b: Interval) -> Interval {
    Interval::new(a.lo.max(b.lo), a.hi.min(b.hi))
}

/// `a` widened by [`FLOAT_SLACK`] on each side.
fn pad(a: Interval) -> Interval {
    a.add(Interval::new(-FLOAT_SLACK, FLOAT_SLACK))
}

/// Enclosures, over a box `t` of local coordinates inside the unit cell, of
/// the fade weights of the 8 corners, their gradients, and the offsets `t - c`.
pub(super) struct CellWeights {
    /// `w[c]`: the weight `beta_x beta_y beta_z` of corner `c`.
    pub(super) w: [Interval; 8],
    /// `dw[c][j]`: the derivative of `w[c]` along axis `j`.
    pub(super) dw: [[Interval; 3]; 8],
    /// `d[c][j] = t_j - c_j`.
    pub(super) d: [[Interval; 3]; 8],
}

impl CellWeights {
    /// The enclosures over `t` (each component inside `[0, 1]`).
    pub(super) fn new(t: [Interval; 3]) -> Self {
        let one = Interval::point(1.0);
        let beta: [[Interval; 2]; 3] = std::array::from_fn(|i| {
            let s = fade_iv(t[i]);
            let r = one.sub(s);
            [Interval::new(r.lo.max(0.0), r.hi.min(1.0)), s]
        });
        let dbeta: [[Interval; 2]; 3] = std::array::from_fn(|i| {
            let d = dfade_iv(t[i]);
            [d.neg(), d]
        });
        let off: [[Interval; 2]; 3] = std::array::from_fn(|i| [t[i], t[i].sub(one)]);
        let bits = |c: usize| [c & 1, (c >> 1) & 1, (c >> 2) & 1];
        CellWeights {
            w: std::array::from_fn(|c| {
                let b = bits(c);
                beta[0][b[0]].mul(beta[1][b[1]]).mul(beta[2][b[2]])
            }),
            dw: std::array::from_fn(|c| {
                let b = bits(c);
                let (bx, by, bz) = (beta[0][b[0]], beta[1][b[1]], beta[2][b[2]]);
                [
                    dbeta[0][b[0]].mul(by).mul(bz),
                    bx.mul(dbeta[1][b[1]]).mul(bz),
                    bx.mul(by).mul(dbeta[2][b[2]]),
                ]
            }),
            d: std::array::from_fn(|c| {
                let b = bits(c);
                [off[0][b[0]], off[1][b[1]], off[2][b[2]]]
            }),
        }
    }
}

/// The lattice cells (reduced modulo 256) that `[lo, hi]` meets along one
/// axis, at most two, with the range of the local coordinate in each; `None`
/// when the interval is not finite, too far out, or meets more than two cells.
fn axis_cells(lo: f64, hi: f64) -> Option<([(usize, Interval); 2], usize)> {
    if !(lo <= hi && lo >= -BIG && hi <= BIG) {
        return None;
    }
    let (k0, k1) = (lo.floor(), hi.floor());
    if k1 - k0 > 1.0 {
        return None;
    }
    let local = |k: f64| {
        let t = Interval::point(lo)
            .sub(Interval::point(k))
            .hull(Interval::point(hi).sub(Interval::point(k)));
        (wrap(k), Interval::new(t.lo.max(0.0), t.hi.min(1.0)))
    };
    let first = local(k0);
    Some(if k1 > k0 {
        ([first, local(k1)], 2)
    } else {
        ([first, first], 1)
    })
}

impl Noise {
    /// Enclosures of the value and the gradient over the part of `cell` whose
    /// local coordinates lie in `t`.
    fn cell_enclosure(&self, cell: [usize; 3], t: [Interval; 3]) -> (Interval, [Interval; 3]) {
        let cw = CellWeights::new(t);
        let g = self.corner_gradients(cell);
        let mut v = Interval::point(0.0);
        let mut dv = [Interval::point(0.0); 3];
        for (c, gc) in g.iter().enumerate() {
            let d = &cw.d[c];
            let a = d[0].scale(gc[0]).add(d[1].scale(gc[1])).add(d[2].scale(gc[2]));
            v = v.add(cw.w[c].mul(a));
            for (j, dvj) in dv.iter_mut().enumerate() {
                *dvj = dvj.add(cw.dw[c][j].mul(a)).add(cw.w[c].scale(gc[j]));
            }
        }
        (v, dv)
    }

    /// Enclosures of the value and the gradient over the box `[lo, hi]`, the
    /// hull over the (at most 8) cells it meets; `None` when it meets more.
    fn box_enclosure(&self, lo: [f64; 3], hi: [f64; 3]) -> Option<(Interval, [Interval; 3])> {
        let (cx, nx) = axis_cells(lo[0], hi[0])?;
        let (cy, ny) = axis_cells(lo[1], hi[1])?;
        let (cz, nz) = axis_cells(lo[2], hi[2])?;
        let mut out: Option<(Interval, [Interval; 3])> = None;
        for &(x, tx) in &cx[..nx] {
            for &(y, ty) in &cy[..ny] {
                for &(z, tz) in &cz[..nz] {
                    let (v, g) = self.cell_enclosure([x, y, z], [tx, ty, tz]);
                    out = Some(match out {
                        None => (v, g),
                        Some((ov, og)) => (ov.hull(v), std::array::from_fn(|j| og[j].hull(g[j]))),
                    });
                }
            }
        }
        out
    }

    /// Sound enclosure of the values over the box `[lo, hi]`.
    ///
    /// The intersection of the global range `[-NOISE_MAX, NOISE_MAX]`, the
    /// Lipschitz bound around the box's centre, and, when the box meets at
    /// most two lattice cells per axis, the interval evaluation of the cell
    /// polynomials and the mean-value form with [`Noise::grad_range`]-style
    /// gradient enclosures. It also holds the floating-point results of
    /// [`Noise::value`] at the box's points.
    pub fn range(&self, lo: [f64; 3], hi: [f64; 3]) -> Interval {
        let global = Interval::new(-NOISE_MAX, NOISE_MAX);
        if !(0..3).all(|i| lo[i] <= hi[i] && lo[i] >= -BIG && hi[i] <= BIG) {
            return global;
        }
        let c: [f64; 3] = std::array::from_fn(|i| (0.5 * lo[i] + 0.5 * hi[i]).clamp(lo[i], hi[i]));
        let Some((vc, _)) = self.box_enclosure(c, c) else {
            return global;
        };
        let off: [Interval; 3] = std::array::from_fn(|i| {
            let p = Interval::point(c[i]);
            Interval::point(lo[i]).sub(p).hull(Interval::point(hi[i]).sub(p))
        });
        let r2 = off
            .iter()
            .fold(Interval::point(0.0), |s, o| s.add(Interval::point(o.mag()).square()));
        let r = r2.sqrt().hi;
        let lip = Interval::new(-r, r).scale(NOISE_LIPSCHITZ);
        let mut out = meet(global, vc.add(lip));
        if let Some((v, g)) = self.box_enclosure(lo, hi) {
            let gmax = Interval::new(-NOISE_PARTIAL_MAX, NOISE_PARTIAL_MAX);
            let mv = (0..3).fold(vc, |s, i| s.add(meet(g[i], gmax).mul(off[i])));
            out = meet(meet(out, v), mv);
        }
        meet(pad(out), global)
    }

    /// Sound enclosure of each gradient component over the box `[lo, hi]`.
    ///
    /// When the box meets at most two lattice cells per axis, the hull of the
    /// interval evaluations of the analytic gradient of each cell polynomial,
    /// intersected with `[-NOISE_PARTIAL_MAX, NOISE_PARTIAL_MAX]`; that
    /// interval otherwise. It also holds the floating-point gradients of
    /// [`Noise::value_grad`] at the box's points.
    pub fn grad_range(&self, lo: [f64; 3], hi: [f64; 3]) -> [Interval; 3] {
        let global = Interval::new(-NOISE_PARTIAL_MAX, NOISE_PARTIAL_MAX);
        match self.box_enclosure(lo, hi) {
            Some((_, g)) => g.map(|gi| meet(pad(gi), global)),
            None => [global; 3],
        }
    }
}
