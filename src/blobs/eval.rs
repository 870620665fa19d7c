//! Point and batch evaluation of a blob set (values and gradients).

use super::kernel::{Bl, Kernel, Mb, Profile, Wy};
use super::BlobSet;

impl BlobSet {
    #[inline(always)]
    fn point_value<P: Profile>(&self, v: [f64; 3]) -> f64 {
        if v.iter().any(|c| c.is_nan()) {
            return f64::NAN;
        }
        let s_cut = self.s_cut;
        let mut acc = 0.0;
        for lv in &self.levels {
            let Some(cell) = lv.cell_of(v) else {
                continue;
            };
            let term = |k: u32| {
                let p = &self.packed[k as usize];
                let (dx, dy, dz) = (v[0] - p.c[0], v[1] - p.c[1], v[2] - p.c[2]);
                let s = (dx * dx + dy * dy + dz * dz) * p.inv_r2;
                p.st * P::cut(s, s_cut)
            };
            // Four partial sums break the latency chain of the additions.
            let list = Self::list(lv, cell);
            let mut quads = list.chunks_exact(4);
            let mut part = [0.0; 4];
            for q in &mut quads {
                for (a, &k) in part.iter_mut().zip(q) {
                    *a += term(k);
                }
            }
            for &k in quads.remainder() {
                part[0] += term(k);
            }
            acc += (part[0] + part[1]) + (part[2] + part[3]);
        }
        acc
    }

    fn point_value_grad<P: Profile>(&self, v: [f64; 3]) -> (f64, [f64; 3]) {
        if v.iter().any(|c| c.is_nan()) {
            return (f64::NAN, [f64::NAN; 3]);
        }
        let mut acc = 0.0;
        let mut g = [0.0; 3];
        for lv in &self.levels {
            let Some(cell) = lv.cell_of(v) else {
                continue;
            };
            // The value is summed exactly as in `point_value` (same four
            // partial sums), so both return the same bits.
            let list = Self::list(lv, cell);
            let quads = list.len() - list.len() % 4;
            let mut part = [0.0; 4];
            for (i, &k) in list.iter().enumerate() {
                let p = &self.packed[k as usize];
                let d = [v[0] - p.c[0], v[1] - p.c[1], v[2] - p.c[2]];
                let s = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) * p.inv_r2;
                let (kv, dk) = if s < self.s_cut { P::k_dk(s) } else { (0.0, 0.0) };
                part[if i < quads { i % 4 } else { 0 }] += p.st * kv;
                let f = 2.0 * p.st * dk * p.inv_r2;
                for a in 0..3 {
                    g[a] += f * d[a];
                }
            }
            acc += (part[0] + part[1]) + (part[2] + part[3]);
        }
        (acc, g)
    }

    fn batch<P: Profile>(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        for (((o, &x), &y), &z) in out.iter_mut().zip(xs).zip(ys).zip(zs) {
            *o = self.point_value::<P>([x, y, z]);
        }
    }

    /// `B(v)` (Blinn truncated at [`BlobSet::cutoff`]); 0 outside all supports.
    pub fn value(&self, v: [f64; 3]) -> f64 {
        match self.kernel {
            Kernel::Wyvill => self.point_value::<Wy>(v),
            Kernel::Metaball => self.point_value::<Mb>(v),
            Kernel::Blinn => self.point_value::<Bl>(v),
        }
    }

    /// `B(v)` and its gradient `sum_i w_i dk/ds(s_i) 2 (v - c_i) / R_i^2`.
    pub fn value_grad(&self, v: [f64; 3]) -> (f64, [f64; 3]) {
        match self.kernel {
            Kernel::Wyvill => self.point_value_grad::<Wy>(v),
            Kernel::Metaball => self.point_value_grad::<Mb>(v),
            Kernel::Blinn => self.point_value_grad::<Bl>(v),
        }
    }

    /// `out[i] = B(xs[i], ys[i], zs[i])`, identical to [`BlobSet::value`]. No
    /// allocation; each point tests only its cell's list in each level.
    ///
    /// # Panics
    ///
    /// If the four slices do not have the same length.
    pub fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        assert!(
            xs.len() == out.len() && ys.len() == out.len() && zs.len() == out.len(),
            "eval_batch: slices of different lengths"
        );
        match self.kernel {
            Kernel::Wyvill => self.batch::<Wy>(xs, ys, zs, out),
            Kernel::Metaball => self.batch::<Mb>(xs, ys, zs, out),
            Kernel::Blinn => self.batch::<Bl>(xs, ys, zs, out),
        }
    }
}
