//! The operations of the bytecode tape.

use std::fmt;

/// A register index. A tape needs at most 65 536 registers.
pub type Reg = u16;

/// One-argument operations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum UnaryOp {
    /// `-a`
    Neg,
    /// `|a|`
    Abs,
    /// `sqrt(a)` (NaN below 0)
    Sqrt,
    /// `a * a`
    Square,
    /// `e^a`
    Exp,
    /// `ln(a)`, the natural logarithm (NaN below 0, minus infinity at 0;
    /// the `.vm` opcode `ln`)
    Ln,
    /// `sin(a)` (radians)
    Sin,
    /// `cos(a)` (radians)
    Cos,
    /// `tan(a)` (radians; the `.vm` opcode)
    Tan,
    /// `asin(a)` (NaN outside [-1, 1]; the `.vm` opcode)
    Asin,
    /// `acos(a)` (NaN outside [-1, 1]; the `.vm` opcode)
    Acos,
    /// `atan(a)`, 1-Lipschitz (the `.vm` opcode)
    Atan,
    /// `floor(a)`, a step at each integer (the `.vm` opcode)
    Floor,
    /// `ceil(a)`, a step at each integer (the `.vm` opcode)
    Ceil,
    /// `round(a)`, half away from zero: a step at each half integer (the
    /// `.vm` opcode)
    Round,
    /// `1` where `a == 0`, else `0` (the `.vm` opcode `not`)
    Not,
}

/// Two-argument operations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BinaryOp {
    /// `a + b`
    Add,
    /// `a - b`
    Sub,
    /// `a * b`
    Mul,
    /// `a / b`
    Div,
    /// `min(a, b)`
    Min,
    /// `max(a, b)`
    Max,
    /// `sqrt(a^2 + b^2)`, 1-Lipschitz in (a, b): the Euclidean norm that
    /// `length`, `hypot` and sums of squares under a square root lower to.
    Hypot,
    /// The sign of `a - b`: -1, 0 or 1 (NaN if either is NaN; the `.vm`
    /// opcode `compare`). A step, so no Lipschitz bound holds across
    /// `a = b`: models multiply it by a distance that vanishes there.
    Compare,
    /// `atan2(a, b)`, the angle of the point `(b, a)` in `(-pi, pi]` (the
    /// `.vm` opcode `atan2`): |gradient| `1 / hypot(a, b)`, and a jump of
    /// `2 pi` across `b < 0, a = 0`.
    Atan2,
    /// The least non-negative remainder of `a` by `b` (`a.rem_euclid(b)`;
    /// the `.vm` opcode `mod`): slope 1 in `a` between its jumps at the
    /// multiples of `b`.
    Mod,
    /// `a` where `a == 0`, else `b` (the `.vm` opcode `and`).
    And,
    /// `a` where `a != 0`, else `b` (the `.vm` opcode `or`).
    Or,
    /// The mirrored repetition of `a` with period `m = |b|`, a triangle
    /// wave: `m/2 - |mod(a + m/2, 2m) - m|`, in `[-m/2, m/2]`, equal to `a`
    /// on `[-m/2, m/2]` and mirrored at every cell face. Continuous, slope
    /// 1 in `a` (hg_sdf's `pModMirror1`).
    Fold,
    /// The x of the point `(a, b)` folded into the wedge `0 <= angle <= pi/n`
    /// of the dihedral group of `n` copies (see [`polar_fold`]).
    PolarX(u8),
    /// The z (the second coordinate) of the same fold.
    PolarZ(u8),
}

/// Polynomial smooth minimum and maximum with a constant blend width.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BlendOp {
    /// `min(a, b) - max(k - |a - b|, 0)^2 / (4k)`
    SMin,
    /// `-smin(-a, -b, k)`
    SMax,
}

/// One instruction of the tape. Every instruction writes one register, `out`,
/// which never aliases any of its inputs (the register allocator ensures it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Op {
    /// `out = value`
    Const {
        /// Destination.
        out: Reg,
        /// The constant.
        value: f64,
    },
    /// `out = ` the tape's param number `index`: its value at a point, its
    /// range over a box (see [`TapeParam`](super::TapeParam)).
    Param {
        /// Destination.
        out: Reg,
        /// Which of the tape's params.
        index: u16,
    },
    /// `out = x`, `y` or `z` (axis 0, 1, 2).
    Input {
        /// Destination.
        out: Reg,
        /// 0 for x, 1 for y, 2 for z.
        axis: u8,
    },
    /// `out = op(a)`
    Unary {
        /// The operation.
        op: UnaryOp,
        /// Destination.
        out: Reg,
        /// Operand.
        a: Reg,
    },
    /// `out = op(a, b)`
    Binary {
        /// The operation.
        op: BinaryOp,
        /// Destination.
        out: Reg,
        /// Left operand.
        a: Reg,
        /// Right operand.
        b: Reg,
    },
    /// `out = op(a, imm)`, or `op(imm, a)` when `imm_left`.
    BinaryImm {
        /// The operation.
        op: BinaryOp,
        /// True when the constant is the left operand.
        imm_left: bool,
        /// Destination.
        out: Reg,
        /// The register operand.
        a: Reg,
        /// The constant operand.
        imm: f64,
    },
    /// `out = op(a, b, k)` with a constant blend width `k > 0`.
    Blend {
        /// The operation.
        op: BlendOp,
        /// Destination.
        out: Reg,
        /// Left operand.
        a: Reg,
        /// Right operand.
        b: Reg,
        /// Blend width.
        k: f64,
    },
    /// `out = noise([x, y, z])` with the tape's noise number `index`.
    Noise {
        /// Destination.
        out: Reg,
        /// Point, x.
        x: Reg,
        /// Point, y.
        y: Reg,
        /// Point, z.
        z: Reg,
        /// Which of the tape's noises.
        index: u16,
    },
    /// `out = box([x, y, z], h)`: the exact distance to the box of half
    /// extents `h` = the tape's box number `index`.
    Box {
        /// Destination.
        out: Reg,
        /// Point, x.
        x: Reg,
        /// Point, y.
        y: Reg,
        /// Point, z.
        z: Reg,
        /// Which of the tape's box extents.
        index: u16,
    },
    /// `out = blobs([x, y, z])`: the sum of the tape's blob set `index`.
    Blobs {
        /// Destination.
        out: Reg,
        /// Point, x.
        x: Reg,
        /// Point, y.
        y: Reg,
        /// Point, z.
        z: Reg,
        /// Which of the tape's blob sets.
        index: u16,
    },
}

impl Op {
    /// Feeds every field of the op to `state`, constants by their bits: equal
    /// ops feed the same words (ops whose constants differ only in the sign
    /// of a zero, or are NaN, may feed different words for equal values).
    pub fn hash_into(&self, state: &mut impl std::hash::Hasher) {
        let (tag, regs, extra): (u8, [Reg; 4], u64) = match *self {
            Op::Const { out, value } => (0, [out, 0, 0, 0], value.to_bits()),
            Op::Input { out, axis } => (1, [out, 0, 0, 0], u64::from(axis)),
            Op::Unary { op, out, a } => (2, [out, a, 0, 0], op as u64),
            Op::Binary { op, out, a, b } => (3, [out, a, b, 0], op.word()),
            Op::BinaryImm {
                op,
                imm_left,
                out,
                a,
                imm,
            } => {
                state.write_u64(imm.to_bits());
                (4, [out, a, u16::from(imm_left), 0], op.word())
            }
            Op::Blend { op, out, a, b, k } => {
                state.write_u64(k.to_bits());
                (5, [out, a, b, 0], op as u64)
            }
            Op::Noise { out, x, y, z, index } => (6, [out, x, y, z], u64::from(index)),
            Op::Box { out, x, y, z, index } => (7, [out, x, y, z], u64::from(index)),
            Op::Blobs { out, x, y, z, index } => (8, [out, x, y, z], u64::from(index)),
            Op::Param { out, index } => (9, [out, 0, 0, 0], u64::from(index)),
        };
        state.write_u8(tag);
        for r in regs {
            state.write_u16(r);
        }
        state.write_u64(extra);
    }

    /// The register the op writes.
    pub fn out(&self) -> Reg {
        match *self {
            Op::Const { out, .. }
            | Op::Param { out, .. }
            | Op::Input { out, .. }
            | Op::Unary { out, .. }
            | Op::Binary { out, .. }
            | Op::BinaryImm { out, .. }
            | Op::Blend { out, .. }
            | Op::Noise { out, .. }
            | Op::Box { out, .. }
            | Op::Blobs { out, .. } => out,
        }
    }
}

impl Op {
    /// The registers the op reads, in order (immediates excluded).
    pub fn inputs(&self) -> impl Iterator<Item = Reg> {
        let (n, r) = match *self {
            Op::Const { .. } | Op::Param { .. } | Op::Input { .. } => (0, [0; 3]),
            Op::Unary { a, .. } | Op::BinaryImm { a, .. } => (1, [a, 0, 0]),
            Op::Binary { a, b, .. } | Op::Blend { a, b, .. } => (2, [a, b, 0]),
            Op::Noise { x, y, z, .. } | Op::Box { x, y, z, .. } | Op::Blobs { x, y, z, .. } => (3, [x, y, z]),
        };
        r.into_iter().take(n)
    }

    /// The same op writing `out` and reading `inputs[k]` where it read its
    /// `k`-th input register (see [`Op::inputs`]).
    pub fn with_registers(&self, out: Reg, inputs: [Reg; 3]) -> Op {
        let [i, j, k] = inputs;
        match *self {
            Op::Const { value, .. } => Op::Const { out, value },
            Op::Param { index, .. } => Op::Param { out, index },
            Op::Input { axis, .. } => Op::Input { out, axis },
            Op::Unary { op, .. } => Op::Unary { op, out, a: i },
            Op::Binary { op, .. } => Op::Binary { op, out, a: i, b: j },
            Op::BinaryImm { op, imm_left, imm, .. } => Op::BinaryImm {
                op,
                imm_left,
                out,
                a: i,
                imm,
            },
            Op::Blend { op, k: w, .. } => Op::Blend {
                op,
                out,
                a: i,
                b: j,
                k: w,
            },
            Op::Noise { index, .. } => Op::Noise {
                out,
                x: i,
                y: j,
                z: k,
                index,
            },
            Op::Box { index, .. } => Op::Box {
                out,
                x: i,
                y: j,
                z: k,
                index,
            },
            Op::Blobs { index, .. } => Op::Blobs {
                out,
                x: i,
                y: j,
                z: k,
                index,
            },
        }
    }
}

impl UnaryOp {
    /// The operation on one number; every evaluator and the constant folder
    /// share this definition.
    #[inline(always)]
    pub fn apply(self, a: f64) -> f64 {
        match self {
            UnaryOp::Neg => -a,
            UnaryOp::Abs => a.abs(),
            UnaryOp::Sqrt => a.sqrt(),
            UnaryOp::Square => a * a,
            UnaryOp::Exp => a.exp(),
            UnaryOp::Ln => a.ln(),
            UnaryOp::Sin => a.sin(),
            UnaryOp::Cos => a.cos(),
            UnaryOp::Tan => a.tan(),
            UnaryOp::Asin => a.asin(),
            UnaryOp::Acos => a.acos(),
            UnaryOp::Atan => a.atan(),
            UnaryOp::Floor => a.floor(),
            UnaryOp::Ceil => a.ceil(),
            UnaryOp::Round => a.round(),
            UnaryOp::Not if a.is_nan() => f64::NAN,
            UnaryOp::Not => f64::from(u8::from(a == 0.0)),
        }
    }

    /// Lower-case name used by the disassembler.
    pub fn name(self) -> &'static str {
        match self {
            UnaryOp::Neg => "neg",
            UnaryOp::Abs => "abs",
            UnaryOp::Sqrt => "sqrt",
            UnaryOp::Square => "square",
            UnaryOp::Exp => "exp",
            UnaryOp::Ln => "ln",
            UnaryOp::Sin => "sin",
            UnaryOp::Cos => "cos",
            UnaryOp::Tan => "tan",
            UnaryOp::Asin => "asin",
            UnaryOp::Acos => "acos",
            UnaryOp::Atan => "atan",
            UnaryOp::Floor => "floor",
            UnaryOp::Ceil => "ceil",
            UnaryOp::Round => "round",
            UnaryOp::Not => "not",
        }
    }
}

impl BinaryOp {
    /// The operation on two numbers (shared by every evaluator).
    #[inline(always)]
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            BinaryOp::Add => a + b,
            BinaryOp::Sub => a - b,
            BinaryOp::Mul => a * b,
            BinaryOp::Div => a / b,
            BinaryOp::Min => min_nan(a, b),
            BinaryOp::Max => max_nan(a, b),
            BinaryOp::Hypot => (a * a + b * b).sqrt(),
            BinaryOp::Compare => compare(a, b),
            BinaryOp::Atan2 => a.atan2(b),
            BinaryOp::Mod => a.rem_euclid(b),
            // An undefined `a` selects nothing: the result is undefined
            // too (as every op's with an undefined operand), not `b`.
            BinaryOp::And => {
                if a == 0.0 || a.is_nan() {
                    a
                } else {
                    b
                }
            }
            BinaryOp::Or => {
                if a != 0.0 {
                    a
                } else {
                    b
                }
            }
            BinaryOp::Fold => fold(a, b),
            BinaryOp::PolarX(n) => polar_fold(a, b, n).0,
            BinaryOp::PolarZ(n) => polar_fold(a, b, n).1,
        }
    }

    /// A word that tells the op from every other (its constant included),
    /// for tape fingerprints.
    pub fn word(self) -> u64 {
        match self {
            BinaryOp::Add => 0,
            BinaryOp::Sub => 1,
            BinaryOp::Mul => 2,
            BinaryOp::Div => 3,
            BinaryOp::Min => 4,
            BinaryOp::Max => 5,
            BinaryOp::Hypot => 6,
            BinaryOp::Compare => 7,
            BinaryOp::Atan2 => 8,
            BinaryOp::Mod => 9,
            BinaryOp::And => 10,
            BinaryOp::Or => 11,
            BinaryOp::Fold => 12,
            BinaryOp::PolarX(n) => 13 | u64::from(n) << 8,
            BinaryOp::PolarZ(n) => 14 | u64::from(n) << 8,
        }
    }

    /// True when `op(a, b) == op(b, a)`.
    pub fn commutes(self) -> bool {
        !matches!(
            self,
            BinaryOp::Sub
                | BinaryOp::Div
                | BinaryOp::Compare
                | BinaryOp::Atan2
                | BinaryOp::Mod
                | BinaryOp::And
                | BinaryOp::Or
                | BinaryOp::Fold
                | BinaryOp::PolarX(_)
                | BinaryOp::PolarZ(_)
        )
    }

    /// Lower-case name used by the disassembler.
    pub fn name(self) -> &'static str {
        match self {
            BinaryOp::Add => "add",
            BinaryOp::Sub => "sub",
            BinaryOp::Mul => "mul",
            BinaryOp::Div => "div",
            BinaryOp::Min => "min",
            BinaryOp::Max => "max",
            BinaryOp::Hypot => "hypot",
            BinaryOp::Compare => "compare",
            BinaryOp::Atan2 => "atan2",
            BinaryOp::Mod => "mod",
            BinaryOp::And => "and",
            BinaryOp::Or => "or",
            BinaryOp::Fold => "fold",
            BinaryOp::PolarX(_) => "polar_x",
            BinaryOp::PolarZ(_) => "polar_z",
        }
    }
}

impl BlendOp {
    /// The operation on two numbers with blend width `k > 0`.
    #[inline(always)]
    pub fn apply(self, a: f64, b: f64, k: f64) -> f64 {
        match self {
            BlendOp::SMin => smin(a, b, k),
            BlendOp::SMax => -smin(-a, -b, k),
        }
    }

    /// The weight `s` of the first operand in the gradient: the gradient of
    /// the blend is `s grad a + (1 - s) grad b`, with `s` in [0, 1].
    #[inline(always)]
    pub fn weight(self, a: f64, b: f64, k: f64) -> f64 {
        let d = match self {
            BlendOp::SMin => b - a,
            BlendOp::SMax => a - b,
        };
        (0.5 + d / (2.0 * k)).clamp(0.0, 1.0)
    }

    /// Lower-case name used by the disassembler.
    pub fn name(self) -> &'static str {
        match self {
            BlendOp::SMin => "smin",
            BlendOp::SMax => "smax",
        }
    }
}

/// The sign of `a - b` as `-1`, `0` or `1`; NaN if either is NaN.
#[inline(always)]
pub fn compare(a: f64, b: f64) -> f64 {
    if a < b {
        -1.0
    } else if a > b {
        1.0
    } else if a == b {
        0.0
    } else {
        f64::NAN
    }
}

/// [`BinaryOp::Fold`]: `h - |mod(a + h, 2m) - m|` with `m = |b|`, `h = m/2`
/// (NaN for `b = 0`, as `mod` by 0).
#[inline(always)]
pub fn fold(a: f64, b: f64) -> f64 {
    let m = b.abs();
    let h = 0.5 * m;
    h - ((a + h).rem_euclid(2.0 * m) - m).abs()
}

/// The sector of the point `(a, b)` in the dihedral fold of `n` copies:
/// the angle `phi = k w` (`w = 2 pi / n`) of the nearest copy's centre line
/// and the side `s` (1 or -1) of it, so that the folded point is the point
/// turned by `-phi` and, where `s = -1`, mirrored: `(a cos phi + b sin phi,
/// s (b cos phi - a sin phi))`. At the origin, `(0, 1)`.
#[inline(always)]
pub fn polar_sector(a: f64, b: f64, n: u8) -> (f64, f64) {
    let w = std::f64::consts::TAU / f64::from(n);
    let t = b.atan2(a);
    let phi = w * (t / w).round();
    (phi, if t >= phi { 1.0 } else { -1.0 })
}

/// The dihedral fold of `(a, b)` for `n` copies around the origin: with
/// `t = atan2(b, a)` and `w = 2 pi / n`, the angle `t' = |t - w round(t / w)|`
/// in `[0, pi/n]` at the same radius, `(r cos t', r sin t')`. Each wedge is
/// turned (and every other one mirrored) onto the first, so the map is a
/// continuous piecewise isometry: 1-Lipschitz, its Jacobian orthogonal.
#[inline(always)]
pub fn polar_fold(a: f64, b: f64, n: u8) -> (f64, f64) {
    let (phi, s) = polar_sector(a, b, n);
    let (sin, cos) = phi.sin_cos();
    (a * cos + b * sin, s * (b * cos - a * sin))
}

/// `min(a, b)`, NaN if either is: an undefined operand (a square root of a
/// negative number) makes the result undefined, as everywhere else, and not
/// the other operand (which `f64::min` would give, and which the interval
/// bounds, computed over where f is defined, do not enclose).
#[inline(always)]
pub fn min_nan(a: f64, b: f64) -> f64 {
    // A select by comparison, not `f64::min`: that may give either zero of
    // `min(-0, 0)`, and did differently in the batch evaluator's vector
    // loop than at a point (`1 / min(..)` then is `-inf` in one, `inf` in
    // the other). This gives `b` at ties, in every evaluator. One select
    // (a NaN `b` fails `a < b` and is given), so that loops vectorise.
    if a < b || a.is_nan() {
        a
    } else {
        b
    }
}

/// `max(a, b)`, NaN if either is (see [`min_nan`]); `b` at ties.
#[inline(always)]
pub fn max_nan(a: f64, b: f64) -> f64 {
    if a > b || a.is_nan() {
        a
    } else {
        b
    }
}

/// The exact distance from `v` to the box `[-h, h]` (LANGUAGE.md):
/// `length(max(q, 0)) + min(max(q.x, q.y, q.z), 0)` with `q = |v| - h`.
#[inline(always)]
pub fn box_distance(v: [f64; 3], h: [f64; 3]) -> f64 {
    let q = [0, 1, 2].map(|i| v[i].abs() - h[i]);
    let o = q.map(|c| max_nan(c, 0.0));
    (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt() + min_nan(max_nan(max_nan(q[0], q[1]), q[2]), 0.0)
}

/// The gradient of [`box_distance`] (a unit vector; at ties and on the
/// box's medial planes, one of the one-sided gradients).
pub fn box_gradient(v: [f64; 3], h: [f64; 3]) -> [f64; 3] {
    let q = [0, 1, 2].map(|i| v[i].abs() - h[i]);
    let sign = v.map(|c| if c < 0.0 { -1.0 } else { 1.0 });
    let o = q.map(|c| c.max(0.0));
    let len = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
    if len > 0.0 {
        return [0, 1, 2].map(|i| sign[i] * o[i] / len);
    }
    let i = if q[0] >= q[1] && q[0] >= q[2] {
        0
    } else if q[1] >= q[2] {
        1
    } else {
        2
    };
    let mut g = [0.0; 3];
    g[i] = sign[i];
    g
}

/// `min(a, b) - max(k - |a - b|, 0)^2 / (4k)` (LANGUAGE.md).
#[inline(always)]
fn smin(a: f64, b: f64, k: f64) -> f64 {
    let h = max_nan(k - (a - b).abs(), 0.0);
    min_nan(a, b) - h * h * (0.25 / k)
}

impl fmt::Display for Op {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Op::Const { out, value } => write!(f, "r{out} = const {value}"),
            Op::Param { out, index } => write!(f, "r{out} = param#{index}"),
            Op::Input { out, axis } => write!(f, "r{out} = {}", ["x", "y", "z"][axis as usize]),
            Op::Unary { op, out, a } => write!(f, "r{out} = {} r{a}", op.name()),
            Op::Binary { op, out, a, b } => write!(f, "r{out} = {} r{a} r{b}", op.name()),
            Op::BinaryImm {
                op,
                imm_left: true,
                out,
                a,
                imm,
            } => {
                write!(f, "r{out} = {} {imm} r{a}", op.name())
            }
            Op::BinaryImm { op, out, a, imm, .. } => write!(f, "r{out} = {} r{a} {imm}", op.name()),
            Op::Blend { op, out, a, b, k } => write!(f, "r{out} = {} r{a} r{b} k={k}", op.name()),
            Op::Noise { out, x, y, z, index } => {
                write!(f, "r{out} = noise#{index} r{x} r{y} r{z}")
            }
            Op::Blobs { out, x, y, z, index } => {
                write!(f, "r{out} = blobs#{index} r{x} r{y} r{z}")
            }
            Op::Box { out, x, y, z, index } => write!(f, "r{out} = box#{index} r{x} r{y} r{z}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_registers_keeps_the_op_and_moves_its_registers() {
        let ops = [
            Op::Const { out: 1, value: 2.5 },
            Op::Param { out: 1, index: 3 },
            Op::Input { out: 1, axis: 2 },
            Op::Unary {
                op: UnaryOp::Sin,
                out: 1,
                a: 2,
            },
            Op::BinaryImm {
                op: BinaryOp::Sub,
                imm_left: true,
                out: 1,
                a: 2,
                imm: 0.5,
            },
            Op::Blend {
                op: BlendOp::SMax,
                out: 1,
                a: 2,
                b: 3,
                k: 0.25,
            },
            Op::Blobs {
                out: 1,
                x: 2,
                y: 3,
                z: 4,
                index: 7,
            },
        ];
        for op in ops {
            let inputs: Vec<Reg> = op.inputs().collect();
            assert_eq!(inputs, [2, 3, 4][..inputs.len()].to_vec(), "{op}");
            let moved = op.with_registers(9, [12, 13, 14]);
            assert_eq!(moved.out(), 9);
            assert_eq!(
                moved.inputs().collect::<Vec<_>>(),
                [12, 13, 14][..inputs.len()].to_vec()
            );
            assert_eq!(moved.with_registers(1, [2, 3, 4]), op, "round trip of {op}");
        }
    }

    #[test]
    fn op_is_sixteen_bytes() {
        assert_eq!(std::mem::size_of::<Op>(), 16);
    }

    #[test]
    fn blend_weight_matches_finite_differences() {
        for op in [BlendOp::SMin, BlendOp::SMax] {
            for &(a, b) in &[(0.1, 0.3), (0.5, -0.2), (2.0, 0.0), (0.0, 0.05)] {
                let k = 0.5;
                let h = 1e-6;
                let da = (op.apply(a + h, b, k) - op.apply(a - h, b, k)) / (2.0 * h);
                let db = (op.apply(a, b + h, k) - op.apply(a, b - h, k)) / (2.0 * h);
                let s = op.weight(a, b, k);
                assert!((da - s).abs() < 1e-6 && (db - (1.0 - s)).abs() < 1e-6, "{op:?} {a} {b}");
            }
        }
    }

    #[test]
    fn smin_matches_the_contract() {
        assert_eq!(BlendOp::SMin.apply(1.0, 3.0, 0.5), 1.0);
        assert!((BlendOp::SMin.apply(1.0, 1.0, 0.5) - (1.0 - 0.125)).abs() < 1e-15);
        assert!((BlendOp::SMax.apply(1.0, 1.0, 0.5) - (1.0 + 0.125)).abs() < 1e-15);
    }
}
