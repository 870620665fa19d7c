//! The vertex of a piece of surface: the point nearest, in least squares,
//! to the tangent planes at its edge crossings (the quadratic error
//! function of dual contouring), kept inside its cell.

/// Eigenvalues below this share of the largest are taken as 0: a direction
/// the planes barely constrain (a flat or gently curved sheet along its
/// surface) keeps the mass point's coordinate instead of a far, noisy one.
const EIGEN_CUT: f64 = 0.1;

/// Sums of the planes `n . (x - p) = 0`, positions taken from the mass point.
#[derive(Default)]
pub struct Qef {
    points: Vec<([f64; 3], Option<[f64; 3]>)>,
}

impl Qef {
    /// Adds the crossing at `p` with the unit normal `n` (none where the
    /// gradient is undefined: the point still counts in the mass point).
    pub fn add(&mut self, p: [f64; 3], n: Option<[f64; 3]>) {
        self.points.push((p, n));
    }

    /// The minimiser, clamped to the box `[lo, hi]`.
    pub fn solve(&self, lo: [f64; 3], hi: [f64; 3]) -> [f64; 3] {
        let k = self.points.len().max(1) as f64;
        let mass: [f64; 3] = std::array::from_fn(|a| self.points.iter().map(|(p, _)| p[a]).sum::<f64>() / k);
        let mut ata = [[0.0; 3]; 3];
        let mut atb = [0.0; 3];
        for (p, n) in &self.points {
            let Some(n) = n else { continue };
            let dist = (0..3).map(|a| n[a] * (p[a] - mass[a])).sum::<f64>();
            for r in 0..3 {
                atb[r] += n[r] * dist;
                for c in 0..3 {
                    ata[r][c] += n[r] * n[c];
                }
            }
        }
        let step = pseudo_solve(ata, atb);
        std::array::from_fn(|a| (mass[a] + step[a]).clamp(lo[a], hi[a]))
    }
}

/// `x` minimising `|A x - b|` for symmetric `A`, by its eigenvectors, with
/// small eigenvalues ([`EIGEN_CUT`]) dropped.
fn pseudo_solve(a: [[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let (values, vectors) = jacobi(a);
    let top = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut x = [0.0; 3];
    for (i, &l) in values.iter().enumerate() {
        if top == 0.0 || l.abs() < EIGEN_CUT * top {
            continue;
        }
        let e = [vectors[0][i], vectors[1][i], vectors[2][i]];
        let along = (0..3).map(|r| e[r] * b[r]).sum::<f64>() / l;
        for r in 0..3 {
            x[r] += along * e[r];
        }
    }
    x
}

/// Eigenvalues and eigenvectors (columns) of a symmetric 3 x 3 matrix, by
/// Jacobi rotations.
fn jacobi(mut a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..32 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-15 * (a[0][0].abs() + a[1][1].abs() + a[2][2].abs()) || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            rotate(&mut a, &mut v, p, q, c, s);
        }
    }
    ([a[0][0], a[1][1], a[2][2]], v)
}

/// Applies the Jacobi rotation `(p, q, c, s)`: `a = R^T a R`, `v = v R`.
fn rotate(a: &mut [[f64; 3]; 3], v: &mut [[f64; 3]; 3], p: usize, q: usize, c: f64, s: f64) {
    for row in a.iter_mut() {
        let (akp, akq) = (row[p], row[q]);
        row[p] = c * akp - s * akq;
        row[q] = s * akp + c * akq;
    }
    let (rp, rq) = (a[p], a[q]);
    for k in 0..3 {
        a[p][k] = c * rp[k] - s * rq[k];
        a[q][k] = s * rp[k] + c * rq[k];
    }
    for row in v.iter_mut() {
        let (vp, vq) = (row[p], row[q]);
        row[p] = c * vp - s * vq;
        row[q] = s * vp + c * vq;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_planes_meet_at_the_corner() {
        let mut q = Qef::default();
        let corner = [0.3, -0.2, 0.45];
        let r = 1.09f64.sqrt();
        // Oblique planes through the corner, each sampled off it along the plane.
        for (n, along) in [
            ([1.0, 0.0, 0.0], [0.0, 0.1, 0.05]),
            ([0.3 / r, 1.0 / r, 0.0], [-0.1, 0.03, 0.1]),
            ([0.0, 0.3 / r, 1.0 / r], [0.04, 0.1, -0.03]),
        ] {
            let p = std::array::from_fn(|a| corner[a] + along[a]);
            q.add(p, Some(n));
        }
        let x = q.solve([-1.0; 3], [1.0; 3]);
        for a in 0..3 {
            assert!((x[a] - corner[a]).abs() < 1e-9, "{x:?}");
        }
    }

    #[test]
    fn a_flat_sheet_keeps_the_mass_point_along_it_and_the_box_holds_it() {
        let mut q = Qef::default();
        let n = [0.0, 0.0, 1.0];
        for p in [[0.0, 0.0, 0.5], [1.0, 0.0, 0.5], [0.0, 1.0, 0.5]] {
            q.add(p, Some(n));
        }
        let x = q.solve([0.0; 3], [1.0; 3]);
        assert!((x[0] - 1.0 / 3.0).abs() < 1e-12 && (x[2] - 0.5).abs() < 1e-12, "{x:?}");
        // Two nearly parallel planes meet far away: the cell clamps it.
        let mut q = Qef::default();
        q.add([0.0, 0.5, 0.5], Some([0.0, 0.1f64.sin(), 0.1f64.cos()]));
        q.add([1.0, 0.5, 0.5], Some([0.0, -(0.1f64.sin()), 0.1f64.cos()]));
        let x = q.solve([0.0; 3], [1.0; 3]);
        assert!(x.iter().all(|c| (0.0..=1.0).contains(c)), "{x:?}");
    }
}
