//! Sound bounds of a blob set over boxes: value and gradient enclosures,
//! Lipschitz bounds, and which blobs a box meets.

use super::kernel::{d2k_over, dk_over, iv, k_over, slope_cap};
use super::{box_ok, BlobSet};
use crate::interval::Interval;
use std::ops::ControlFlow;

/// Upper bound of the Euclidean norm of the points of an interval vector.
pub(super) fn norm_up(g: [Interval; 3]) -> f64 {
    g.iter().fold(iv(0.0), |acc, c| acc.add(iv(c.mag()).square())).sqrt().hi
}

/// Gradient bounds of a set over a box `centre + [-half, half]`, summed over
/// the blobs meeting it (Blinn truncation bound included).
pub(super) struct GradBounds {
    /// Direct componentwise enclosure (see [`BlobSet::grad_range`]).
    pub(super) naive: [Interval; 3],
    /// Enclosure of the gradient at the centre.
    mid: [Interval; 3],
    /// Interval Hessian over the box (symmetric).
    hess: [[Interval; 3]; 3],
    /// Sum of the blobs' slope bounds `m_i`.
    pub(super) slope_sum: Interval,
    /// Half-widths of the box about its centre (rounded up).
    half: [f64; 3],
    /// Whether `mid` and `hess` were computed and are finite.
    centered: bool,
    /// Enclosure of the value (as [`BlobSet::range`]), summed in the same visit.
    value: Interval,
    /// Whether some blob's support meets the box.
    met: bool,
}

impl GradBounds {
    /// The direct enclosure intersected with the mean-value one.
    fn components(&self) -> [Interval; 3] {
        // With no blob met the centred form adds nothing to the tails.
        if !self.centered || !self.met {
            return self.naive;
        }
        std::array::from_fn(|j| {
            let mv = (0..3).fold(self.mid[j], |acc, l| {
                acc.add(self.hess[j][l].mul(Interval::new(-self.half[l], self.half[l])))
            });
            let n = self.naive[j];
            // Both contain every gradient component on the box: they meet.
            Interval::new(n.lo.max(mv.lo), n.hi.min(mv.hi))
        })
    }

    /// [`BlobSet::lipschitz`] from these bounds, given their `components`:
    /// the least of the three bounds. With no blob met only the Blinn
    /// tails remain (`[-t, t]` per component, slope sum `t`, vertex bound
    /// `sqrt 3 t`), and the slope sum is the answer without the vertices.
    fn lipschitz(&self, components: [Interval; 3]) -> f64 {
        if !self.met {
            return self.slope_sum.hi;
        }
        norm_up(components).min(self.slope_sum.hi).min(self.vertex_bound())
    }

    /// The mean-value vertex bound of [`BlobSet::lipschitz`].
    fn vertex_bound(&self) -> f64 {
        if !self.centered {
            return f64::INFINITY;
        }
        let hc: [[f64; 3]; 3] = self.hess.map(|row| row.map(|h| h.mid()));
        // e_j = sum_l Hr_jl r_l, with Hr_jl = |H_jl - Hc_jl| (rounded up).
        let e: [f64; 3] = std::array::from_fn(|j| {
            (0..3)
                .fold(iv(0.0), |acc, l| {
                    let hr = self.hess[j][l].sub(iv(hc[j][l])).mag();
                    acc.add(iv(hr).scale(self.half[l]))
                })
                .hi
        });
        // Columns Hc_l r_l; a vertex is base + sum_l +-col_l (negation is exact).
        let base: [Interval; 3] = std::array::from_fn(|j| self.mid[j].add(Interval::new(-e[j], e[j])));
        let col: [[Interval; 3]; 3] =
            std::array::from_fn(|l| std::array::from_fn(|j| iv(hc[j][l]).scale(self.half[l])));
        let mut best = 0.0f64;
        for corner in 0..8 {
            let w: [Interval; 3] = std::array::from_fn(|j| {
                (0..3).fold(base[j], |acc, l| {
                    let c = col[l][j];
                    acc.add(if corner >> l & 1 == 1 { c } else { c.neg() })
                })
            });
            let n = norm_up(w);
            if !n.is_finite() {
                return f64::INFINITY;
            }
            best = best.max(n);
        }
        best
    }
}

impl BlobSet {
    /// Calls `f(k, x, s)` for every blob `k` (sorted index) that may meet the
    /// box `[lo, hi]` (`lo <= hi`), with `x[a]` the interval of `v_a - c_a`
    /// and `s` the enclosure of `|v - c|^2 / R^2` over the box, whenever
    /// `s.lo` is below the cutoff. Every blob whose support meets the box is
    /// visited exactly once: its centre lies within the level's largest
    /// support radius of the box, and cell coordinates are monotone.
    fn visit(&self, lo: [f64; 3], hi: [f64; 3], mut f: impl FnMut(usize, [Interval; 3], Interval)) {
        self.visit_until(lo, hi, |k, x, s| {
            f(k, x, s);
            ControlFlow::Continue(())
        });
    }

    /// [`visit`](Self::visit) until `f` breaks; true if it did.
    fn visit_until(
        &self,
        lo: [f64; 3],
        hi: [f64; 3],
        mut f: impl FnMut(usize, [Interval; 3], Interval) -> ControlFlow<()>,
    ) -> bool {
        let bx: [Interval; 3] = std::array::from_fn(|a| Interval::new(lo[a], hi[a]));
        for lv in &self.levels {
            let elo = lo.map(|x| (x - lv.reach).next_down());
            let ehi = hi.map(|x| (x + lv.reach).next_up());
            let Some((i0, i1)) = lv.cell_range(elo, ehi) else {
                continue;
            };
            for iz in i0[2]..=i1[2] {
                for iy in i0[1]..=i1[1] {
                    // A row of cells is one contiguous range of blobs.
                    let first = lv.center_start[lv.cell_id([i0[0], iy, iz])] as usize;
                    let last = lv.center_start[lv.cell_id([i1[0], iy, iz]) + 1] as usize;
                    for k in first..last {
                        let c = self.packed[k].c;
                        // Cheap rejection in f64: its relative error (< 1e-15)
                        // is far below the margin, so a rejected blob's support
                        // misses the box.
                        let d2: f64 = (0..3).map(|a| (lo[a] - c[a]).max(c[a] - hi[a]).max(0.0).powi(2)).sum();
                        if d2 * self.packed[k].inv_r2 > self.s_cut * (1.0 + 1e-9) {
                            continue;
                        }
                        let x: [Interval; 3] = std::array::from_fn(|a| bx[a].sub(iv(c[a])));
                        let s = x[0]
                            .square()
                            .add(x[1].square())
                            .add(x[2].square())
                            .mul(self.exact[k].inv_r2);
                        if s.lo < self.s_cut && f(k, x, s).is_break() {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }

    /// Sound enclosure of `B` over the box `[lo, hi]`: the sum over blobs
    /// whose support meets the box of `w [k(s_max), k(s_min)]` (k is
    /// nonincreasing in `s`; `s_min`, `s_max` are the outward-rounded extreme
    /// squared distances from the box to the centre over `R^2`), widened by
    /// the Blinn truncation bound. Encloses both the exact and the truncated
    /// Blinn sums. The whole line if the box is inverted or NaN.
    pub fn range(&self, lo: [f64; 3], hi: [f64; 3]) -> Interval {
        if !box_ok(lo, hi) {
            return Interval::entire();
        }
        let mut acc = iv(0.0);
        self.visit(lo, hi, |k, _, s| {
            acc = acc.add(k_over(self.kernel, s).scale(self.packed[k].st));
        });
        if self.value_tail > 0.0 {
            acc = acc.add(Interval::new(-self.value_tail, self.value_tail));
        }
        acc
    }

    /// Accumulates the gradient bounds of the blobs meeting the box
    /// `[lo, hi]` (see [`GradBounds`]).
    pub(super) fn grad_bounds(&self, lo: [f64; 3], hi: [f64; 3]) -> GradBounds {
        let finite = lo.iter().chain(&hi).all(|v| v.is_finite());
        let center: [f64; 3] = std::array::from_fn(|a| 0.5 * lo[a] + 0.5 * hi[a]);
        let half: [f64; 3] = std::array::from_fn(|a| {
            let (l, h) = (iv(center[a]).sub(iv(lo[a])), iv(hi[a]).sub(iv(center[a])));
            l.hi.max(h.hi)
        });
        let mut gb = GradBounds {
            naive: [iv(0.0); 3],
            mid: [iv(0.0); 3],
            hess: [[iv(0.0); 3]; 3],
            slope_sum: iv(0.0),
            half,
            centered: finite,
            value: iv(0.0),
            met: false,
        };
        let kernel = self.kernel;
        self.visit(lo, hi, |k, x, s| {
            let (p, e) = (&self.packed[k], &self.exact[k]);
            gb.met = true;
            gb.value = gb.value.add(k_over(kernel, s).scale(p.st));
            // Slope bound m_i = |w| g_i / R.
            let m = e.inv_r.scale(slope_cap(kernel, s)).scale(p.st.abs()).hi;
            gb.slope_sum = gb.slope_sum.add(iv(m));
            // grad_i = F dk/ds x with F = 2 w / R^2; the direct enclosure is
            // clipped to the slope bound.
            let f = e.inv_r2.scale(2.0 * p.st);
            let fd = f.mul(dk_over(kernel, s));
            for (n, &xa) in gb.naive.iter_mut().zip(&x) {
                let c = fd.mul(xa);
                *n = n.add(Interval::new(c.lo.max(-m), c.hi.min(m)));
            }
            if !finite {
                return;
            }
            // Gradient at the centre, and the Hessian
            // F (dk/ds I + d2k/ds2 2 x x^T / R^2) over the box.
            let xm: [Interval; 3] = std::array::from_fn(|a| iv(center[a]).sub(iv(p.c[a])));
            let sm = xm[0].square().add(xm[1].square()).add(xm[2].square()).mul(e.inv_r2);
            let fm = f.mul(dk_over(kernel, sm));
            let f2 = f.mul(d2k_over(kernel, s)).mul(e.inv_r2).scale(2.0);
            for j in 0..3 {
                gb.mid[j] = gb.mid[j].add(fm.mul(xm[j]));
                gb.hess[j][j] = gb.hess[j][j].add(f2.mul(x[j].square()).add(fd));
                for l in j + 1..3 {
                    gb.hess[j][l] = gb.hess[j][l].add(f2.mul(x[j].mul(x[l])));
                }
            }
        });
        for j in 0..3 {
            for l in 0..j {
                gb.hess[j][l] = gb.hess[l][j];
            }
        }
        // Huge boxes can overflow the Hessian (and `inf - inf` would give NaN
        // ends): use the centred form only when everything is finite.
        let all_finite =
            gb.hess.iter().flatten().chain(&gb.mid).all(|h| h.is_finite()) && gb.half.iter().all(|h| h.is_finite());
        gb.centered &= all_finite;
        if self.value_tail > 0.0 {
            gb.value = gb.value.add(Interval::new(-self.value_tail, self.value_tail));
        }
        if self.grad_tail > 0.0 {
            gb.slope_sum = gb.slope_sum.add(iv(self.grad_tail));
            let t = Interval::new(-self.grad_tail, self.grad_tail);
            gb.naive = gb.naive.map(|c| c.add(t));
            gb.mid = gb.mid.map(|c| c.add(t));
        }
        gb
    }

    /// Sound enclosure of each gradient component over the box: the
    /// intersection of two enclosures, each summed over the blobs meeting the
    /// box componentwise (so that opposite gradients of neighbouring blobs
    /// partly cancel) and widened by the Blinn gradient truncation bound.
    ///
    /// * Direct: per blob, `grad = w dk/ds(s) 2 (v - c) / R^2`, enclosed by
    ///   `w [dk/ds(s_min), dk/ds(s_max)] 2 / R^2 (box_a - c_a)` (dk/ds is
    ///   nondecreasing in `s`) and clipped to the blob's slope bound `+-m_i`
    ///   of [`BlobSet::lipschitz`]. Width `O(box size)`.
    /// * Mean value: `grad(centre) + H (box - centre)`, with `H` the interval
    ///   Hessian `sum_i 2 w_i / R_i^2 (dk/ds I + d2k/ds2 2 x x^T / R_i^2)` over
    ///   the box, `x = v - c_i` (`grad` is continuous and piecewise C1, so the
    ///   mean value theorem holds with `H` in the hull of the one-sided
    ///   Hessians where `d2k/ds2` jumps).
    ///
    /// All components are the whole line if the box is inverted or NaN.
    pub fn grad_range(&self, lo: [f64; 3], hi: [f64; 3]) -> [Interval; 3] {
        if !box_ok(lo, hi) {
            return [Interval::entire(); 3];
        }
        self.grad_bounds(lo, hi).components()
    }

    /// Sound bound of `|grad B|` over the box (hence a Lipschitz constant of
    /// `B` on it, `B` being C1): the smallest of
    ///
    /// * the Euclidean norm of the magnitudes of [`BlobSet::grad_range`];
    /// * `sum_i m_i` over the blobs meeting the box, `m_i = |w_i| g_i / R_i`,
    ///   where `g_i` is the largest slope `2 q |dk/ds(q^2)|` over the blob's
    ///   `q`-range on the box (the slope is unimodal in `q`, so this is its
    ///   value at the end of the range nearest the peak, or
    ///   [`Kernel::max_slope`](super::Kernel::max_slope) if the range holds the peak), plus the Blinn
    ///   gradient truncation bound;
    /// * the mean-value bound: with `H = Hc + [-Hr, Hr]` and `delta = v -
    ///   centre` in `[-r, r]`, `grad(v)` lies in the box
    ///   `grad(centre) + Hc delta + [-Hr r, Hr r]`, whose largest norm is a
    ///   convex function of `delta`, so its maximum over the 8 vertices
    ///   `delta = (+-r_x, +-r_y, +-r_z)` bounds `|grad|` on the box. It is
    ///   exact to first order in the box size (the error is `O(r^2)`), so
    ///   the bound approaches `max |grad|` quickly as boxes shrink.
    ///
    /// Infinite if the box is inverted or NaN.
    pub fn lipschitz(&self, lo: [f64; 3], hi: [f64; 3]) -> f64 {
        if !box_ok(lo, hi) {
            return f64::INFINITY;
        }
        let gb = self.grad_bounds(lo, hi);
        gb.lipschitz(gb.components())
    }

    /// [`range`](Self::range), [`grad_range`](Self::grad_range) and
    /// [`lipschitz`](Self::lipschitz) over the box at once, the same values
    /// from one visit of the blobs meeting it instead of three (what an
    /// interval jet of a blob set needs).
    pub fn box_bounds(&self, lo: [f64; 3], hi: [f64; 3]) -> (Interval, [Interval; 3], f64) {
        if !box_ok(lo, hi) {
            return (Interval::entire(), [Interval::entire(); 3], f64::INFINITY);
        }
        let gb = self.grad_bounds(lo, hi);
        let g = gb.components();
        (gb.value, g, gb.lipschitz(g))
    }

    /// Whether some blob's support meets the box `[lo, hi]`: exactly when
    /// [`blobs_meeting`](Self::blobs_meeting) would list one, found without
    /// listing them (the first one ends the search).
    pub fn meets_any(&self, lo: [f64; 3], hi: [f64; 3]) -> bool {
        if !box_ok(lo, hi) {
            return !self.is_empty();
        }
        self.visit_until(lo, hi, |_, _, _| ControlFlow::Break(()))
    }

    /// Writes into `out` (cleared first), in increasing order, the indices
    /// (into [`BlobSet::blobs`]) of the blobs whose support meets the box
    /// `[lo, hi]`; blobs that miss it only within rounding may be included,
    /// never a blob that meets it left out. Every blob if the box is inverted
    /// or NaN.
    pub fn blobs_meeting(&self, lo: [f64; 3], hi: [f64; 3], out: &mut Vec<u32>) {
        out.clear();
        if !box_ok(lo, hi) {
            out.extend(0..self.len() as u32);
            return;
        }
        self.visit(lo, hi, |k, _, _| out.push(self.exact[k].orig));
        out.sort_unstable();
    }
}
