//! How fine a grid of local bounds to build: a budget of jet cost units per
//! pixel, spent where the global bound is loose near the surface, and on
//! fine cells where the grid's cells are loose where the surface may be.

use crate::render::bounds::local::Active;
use crate::render::field::Field;
use crate::render::rounds::gradients;
use glam::DVec3;

/// Jet cost units (see [`Field::local_cost`]) each pixel of the image may
/// spend on building local bounds: the grid is as fine as that budget
/// allows, up to the largest, so its build stays a share of the render
/// that the evaluations it saves repay (BENCHMARKS.md, "Local Lipschitz
/// bounds"). Polynomials and blob sets get 32^3 cells at 512x384, noise 8^3.
const UNITS_PER_PIXEL: f64 = 12.0;

/// How fine a grid of local bounds to build, and the cost units it may take.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan {
    /// Cells per axis.
    pub cells: u32,
    /// Jet cost units the whole build may spend (the grid and its fine cells).
    pub budget: f64,
}

/// The finest grid for an image of `pixels`: `max` cells per axis, halved
/// as often as needed (down to 4) until `cells^3` times the field's cost per
/// cell fits [`UNITS_PER_PIXEL`] per pixel, scaled down where the global
/// bound is hardly above |grad f| near the surface (`loose()`, its
/// [`looseness`], asked for only where the grid could be finer than 8^3, below 2: finer cells could not bound f much better; a
/// coarse grid still gives the one-signed regions and the slopes along
/// rays). Depends on the field and the image only, so a render evaluates
/// the same points on every machine.
pub fn plan(field: &dyn Field, max: u32, pixels: usize, loose: impl FnOnce() -> f64) -> Plan {
    let fits = |budget: f64| {
        let mut n = max.max(1);
        while n > 4 && field.grid_cost(n) > budget {
            n /= 2;
        }
        Plan { cells: n, budget }
    };
    let full = UNITS_PER_PIXEL * pixels as f64;
    let plan = fits(full);
    if plan.cells <= 8 || !field.local_jets(&[], &mut []) {
        // Coarse anyway, or no local bounds at all: no need to look closer.
        return plan;
    }
    fits(full * (loose() - 1.0).clamp(1.0 / 16.0, 1.0))
}

/// How far above |grad f| the grid's bounds must be, in the median cell
/// where f may vanish ([`Active::looseness`]), before fine cells are worth
/// their jets: where the cells are already about as tight as the gradient,
/// fine cells only add build time (BENCHMARKS.md, "Fine cells where the
/// grid is loose").
const REFINE_LOOSENESS: f64 = 2.0;

/// Fine cells per cell (4 or 2 per axis, or 1: none) for the `active` cells
/// where f may vanish: none where the grid's bounds are about as tight as
/// the gradient there ([`REFINE_LOOSENESS`]), else the most that the plan's
/// budget still affords after the grid itself, at the field's `cost` per cell.
pub fn affordable_refine(plan: &Plan, cost: f64, active: &Active) -> u32 {
    if active.looseness < REFINE_LOOSENESS {
        return 1;
    }
    let left = plan.budget - f64::from(plan.cells).powi(3) * cost;
    [4u32, 2]
        .into_iter()
        .find(|&m| active.count as f64 * f64::from(m).powi(3) * cost <= left)
        .unwrap_or(1)
}

/// How far the bound `lipschitz` is above |grad f| near the surface: its
/// ratio to the 90th percentile of |grad f| sampled where f changes sign
/// between neighbours of a 17^3 lattice over the box (infinite when the
/// lattice sees no sign change). Near 1 for distance-like fields, where a
/// finer grid of local bounds buys little.
pub fn looseness(field: &dyn Field, lipschitz: f64) -> f64 {
    const N: usize = 17;
    let (lo, hi) = field.bounds();
    let at = |i: usize| {
        let c = DVec3::new((i % N) as f64, ((i / N) % N) as f64, (i / (N * N)) as f64);
        lo + (hi - lo) * c / (N - 1) as f64
    };
    let points: Vec<DVec3> = (0..N * N * N).map(at).collect();
    let [xs, ys, zs] = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).collect::<Vec<f64>>());
    let mut f = vec![0.0; points.len()];
    field.eval_batch(&xs, &ys, &zs, &mut f);
    let mut near: Vec<DVec3> = Vec::new();
    for i in 0..points.len() {
        for stride in [1, N, N * N] {
            let j = i + stride;
            let inside = (stride == 1 && i % N + 1 < N)
                || (stride == N && (i / N) % N + 1 < N)
                || (stride == N * N && j < points.len());
            if inside && (f[i] > 0.0) != (f[j] > 0.0) && f[i].is_finite() && f[j].is_finite() {
                near.push(if f[i].abs() < f[j].abs() { points[i] } else { points[j] });
            }
        }
    }
    let mut g: Vec<f64> = gradients(field, &near)
        .iter()
        .map(|g| g.length())
        .filter(|g| g.is_finite())
        .collect();
    if g.is_empty() {
        return f64::INFINITY;
    }
    g.sort_by(f64::total_cmp);
    lipschitz / g[(g.len() * 9 / 10).min(g.len() - 1)].max(f64::MIN_POSITIVE)
}
