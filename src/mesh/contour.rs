//! Dual contouring of one brick of cells: the capped field at its corners,
//! the crossings on its edges (by bisection) with their normals (from the
//! gradient evaluator), and a vertex per piece of surface in each cell.

use super::cell::{edge_corners, inside, pieces, NONE};
use super::grid::Grid;
use super::qef::Qef;
use crate::eval::{eval_grads_with_registers, eval_with_registers, Grad, GradRegisters};
use crate::tape::Tape;
use std::cell::RefCell;

/// Bisection steps on a crossed edge: the crossing to 1/1024 of a cell.
const BISECTIONS: usize = 10;

/// A cell the surface crosses: its key, which corners are inside, and for
/// each edge the vertex its crossing's quad uses (`NONE`: no crossing).
#[derive(Clone, Copy, Debug)]
pub struct SurfaceCell {
    /// [`Grid::key`] of the cell.
    pub key: u64,
    /// Bit `c` set where corner `c` is inside.
    pub inside: u8,
    /// Per edge, a vertex number.
    pub vertex: [u32; 12],
}

/// What one brick contributes: its surface cells, vertex numbers local to
/// `vertices`.
#[derive(Default)]
pub struct Brick {
    /// The surface cells.
    pub cells: Vec<SurfaceCell>,
    /// The vertices.
    pub vertices: Vec<[f64; 3]>,
    /// Their unit normals (`[0, 0, 0]` where the gradient is undefined).
    pub normals: Vec<[f64; 3]>,
    /// The cycles cut into arcs, each cut a seam to close.
    pub splits: Vec<Split>,
}

/// A cell's cycle cut into arcs: its cell, and the segments cut (each by
/// its crossed edges, from one arc to the next), in the cycle's order.
#[derive(Clone, Debug)]
pub struct Split {
    /// [`Grid::key`] of the cell.
    pub key: u64,
    /// The segments cut.
    pub cuts: Vec<[u8; 2]>,
}

/// Per-thread buffers of the evaluators.
#[derive(Default)]
struct Scratch {
    regs: Vec<f64>,
    grads: GradRegisters,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// f at the points `xs, ys, zs`.
fn eval(tape: &Tape, xs: &[f64], ys: &[f64], zs: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; xs.len()];
    SCRATCH.with_borrow_mut(|s| eval_with_registers(tape, &mut s.regs, xs, ys, zs, &mut out));
    out
}

/// f and its gradient at `points`.
fn gradients(tape: &Tape, points: &[[f64; 3]]) -> Vec<Grad> {
    let [xs, ys, zs] = columns(points);
    let mut grads = vec![Grad::default(); points.len()];
    SCRATCH.with_borrow_mut(|s| eval_grads_with_registers(tape, &mut s.grads, &xs, &ys, &zs, &mut grads));
    grads
}

/// Points as three coordinate slices.
fn columns(points: &[[f64; 3]]) -> [Vec<f64>; 3] {
    [0, 1, 2].map(|a| points.iter().map(|p| p[a]).collect())
}

/// A crossed edge: its ends inside and outside and the capped field
/// there, narrowed by bisection.
struct Crossing {
    inner: [f64; 3],
    outer: [f64; 3],
    values: [f64; 2],
}

impl Crossing {
    fn mid(&self) -> [f64; 3] {
        std::array::from_fn(|a| 0.5 * (self.inner[a] + self.outer[a]))
    }

    /// The crossing by linear interpolation between the narrowed ends:
    /// exact where the field is linear there (the box's caps, flat faces).
    fn point(&self) -> [f64; 3] {
        let [vi, vo] = self.values;
        let t = (vi / (vi - vo)).clamp(0.0, 1.0);
        let t = if t.is_nan() { 0.5 } else { t };
        std::array::from_fn(|a| self.inner[a] + t * (self.outer[a] - self.inner[a]))
    }
}

/// The brick of `size` cells from cell `at`, with `tape` equal to f over
/// the brick's part of the bounds box.
pub fn contour(grid: &Grid, tape: &Tape, at: [usize; 3], size: [usize; 3]) -> Brick {
    let m = size.map(|s| s + 1);
    let corner_index = |i: [usize; 3]| i[0] + m[0] * (i[1] + m[1] * i[2]);
    let mut points = Vec::with_capacity(m[0] * m[1] * m[2]);
    for k in 0..m[2] {
        for j in 0..m[1] {
            for i in 0..m[0] {
                points.push(grid.corner([at[0] + i, at[1] + j, at[2] + k]));
            }
        }
    }
    let [xs, ys, zs] = columns(&points);
    let f = eval(tape, &xs, &ys, &zs);
    let values: Vec<f64> = points
        .iter()
        .zip(&f)
        .map(|(p, &f)| Grid::capped(f, grid.box_distance(*p)))
        .collect();
    // Crossed edges, numbered once per brick: slot = axis * corners + low corner.
    let mut slot = vec![NONE; 3 * values.len()];
    let mut crossings = Vec::new();
    let mut cells = Vec::new();
    for k in 0..size[2] {
        for j in 0..size[1] {
            for i in 0..size[0] {
                let at_corner = |c: usize| corner_index([i + (c & 1), j + (c >> 1 & 1), k + (c >> 2 & 1)]);
                let v: [f64; 8] = std::array::from_fn(|c| values[at_corner(c)]);
                let mask = (0..8).fold(0u8, |m, c| m | (u8::from(inside(v[c])) << c));
                if mask == 0 || mask == u8::MAX {
                    continue;
                }
                let mut edge_slot = [NONE; 12];
                for (e, s) in edge_slot.iter_mut().enumerate() {
                    let (lo, hi) = edge_corners(e);
                    if inside(v[lo]) == inside(v[hi]) {
                        continue;
                    }
                    let id = (e / 4) * values.len() + at_corner(lo);
                    if slot[id] == NONE {
                        slot[id] = crossings.len() as u32;
                        let (a, b) = (points[at_corner(lo)], points[at_corner(hi)]);
                        let (inner, outer, values) = match inside(v[lo]) {
                            true => (a, b, [v[lo], v[hi]]),
                            false => (b, a, [v[hi], v[lo]]),
                        };
                        crossings.push(Crossing { inner, outer, values });
                    }
                    *s = slot[id];
                }
                cells.push((([at[0] + i, at[1] + j, at[2] + k]), mask, v, edge_slot));
            }
        }
    }
    let hermite = hermite_data(grid, tape, &mut crossings);
    let mut brick = Brick::default();
    for (i, mask, v, edge_slot) in cells {
        let (piece, count, splits) = pieces(&v);
        brick.splits.extend(splits.into_iter().map(|cuts| Split {
            key: Grid::key(i),
            cuts,
        }));
        // The vertex stays in its cell, and in the box: every crossing is.
        let (lo, hi) = (grid.corner(i), grid.corner([i[0] + 1, i[1] + 1, i[2] + 1]));
        let (lo, hi) = (
            [0, 1, 2].map(|a| lo[a].max(grid.lo[a])),
            [0, 1, 2].map(|a| hi[a].min(grid.hi[a])),
        );
        let base = brick.vertices.len() as u32;
        for p in 0..count {
            let mut qef = Qef::default();
            for e in (0..12).filter(|&e| piece[e] == p) {
                let (point, normal) = hermite[edge_slot[e] as usize];
                qef.add(point, normal);
            }
            brick.vertices.push(qef.solve(lo, hi));
        }
        brick.cells.push(SurfaceCell {
            key: Grid::key(i),
            inside: mask,
            vertex: piece.map(|p| if p == NONE { NONE } else { base + p }),
        });
    }
    // The brick's tape serves its vertices too: they lie in its cells.
    let grads = gradients(tape, &brick.vertices);
    brick.normals = brick
        .vertices
        .iter()
        .zip(&grads)
        .map(|(p, g)| normal_at(grid, *p, g).unwrap_or([0.0; 3]))
        .collect();
    brick
}

/// The crossing point of each edge and the unit normal there: the box's
/// where the cap is the field, else f's gradient (none where it is not a
/// finite non-zero vector).
fn hermite_data(grid: &Grid, tape: &Tape, crossings: &mut [Crossing]) -> Vec<([f64; 3], Option<[f64; 3]>)> {
    for _ in 0..BISECTIONS {
        let points: Vec<[f64; 3]> = crossings.iter().map(Crossing::mid).collect();
        let [xs, ys, zs] = columns(&points);
        let f = eval(tape, &xs, &ys, &zs);
        for ((c, p), f) in crossings.iter_mut().zip(&points).zip(f) {
            let v = Grid::capped(f, grid.box_distance(*p));
            match inside(v) {
                true => (c.inner, c.values[0]) = (*p, v),
                false => (c.outer, c.values[1]) = (*p, v),
            }
        }
    }
    let points: Vec<[f64; 3]> = crossings.iter().map(Crossing::point).collect();
    let grads = gradients(tape, &points);
    points
        .iter()
        .zip(&grads)
        .map(|(p, g)| (*p, normal_at(grid, *p, g)))
        .collect()
}

/// The unit normal of the capped field at `p` where f and its gradient are
/// `g`: the box's where the box term is the larger (none where f is
/// undefined).
fn normal_at(grid: &Grid, p: [f64; 3], g: &Grad) -> Option<[f64; 3]> {
    if grid.box_distance(p) >= g.v {
        return Some(grid.box_normal(p));
    }
    let len = g.norm();
    (len > 0.0 && len.is_finite()).then(|| g.d.map(|d| d / len))
}
