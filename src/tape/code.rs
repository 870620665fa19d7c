//! The ops in the form the batch evaluator runs: one opcode per operation
//! and operand order, so that an op costs one dispatch (an [`Op`] takes two
//! or three: its kind, its operation, the side of its constant).

use super::{BinaryOp, BlendOp, Op, Reg, TapeParam, UnaryOp};

/// What an [`Instr`] computes; `a`, `b`, `c` are its register operands,
/// `imm` its constant. The common operations have opcodes of their own, the
/// rest go through the operation's `apply`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Code {
    /// `imm`
    Const,
    /// x
    X,
    /// y
    Y,
    /// z
    Z,
    /// `-a`
    Neg,
    /// `|a|`
    Abs,
    /// `sqrt(a)`
    Sqrt,
    /// `a * a`
    Square,
    /// Another one-argument operation of `a`.
    Unary(UnaryOp),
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
    /// `hypot(a, b)`
    Hypot,
    /// Another two-argument operation of `a` and `b`.
    Binary(BinaryOp),
    /// `a + imm`
    AddImm,
    /// `a * imm`
    MulImm,
    /// `a - imm`
    SubImm,
    /// `imm - a`
    ImmSub,
    /// `a / imm`
    DivImm,
    /// `imm / a`
    ImmDiv,
    /// `min(a, imm)`
    MinImm,
    /// `min(imm, a)`
    ImmMin,
    /// `max(a, imm)`
    MaxImm,
    /// `max(imm, a)`
    ImmMax,
    /// Another operation of `a` and `imm`.
    BinaryImm(BinaryOp),
    /// Another operation of `imm` and `a`.
    ImmBinary(BinaryOp),
    /// A smooth minimum or maximum of `a` and `b` of width `imm`.
    Blend(BlendOp),
    /// The distance to the tape's box number `.0` at (a, b, c).
    Box(u16),
    /// The tape's noise number `.0` at (a, b, c).
    Noise(u16),
    /// The tape's blob set number `.0` at (a, b, c).
    Blobs(u16),
}

/// One instruction: `out = code(a, b, c, imm)`; `out` is none of its inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Instr {
    /// The operation.
    pub code: Code,
    /// Destination.
    pub out: Reg,
    /// First operand (0 when unused).
    pub a: Reg,
    /// Second operand (0 when unused).
    pub b: Reg,
    /// Third operand (0 when unused).
    pub c: Reg,
    /// The constant (0 when unused).
    pub imm: f64,
}

impl Instr {
    /// The instruction of `op`, an op of a tape whose params are `params`:
    /// a param is its value, as at every point.
    pub fn of(op: &Op, params: &[TapeParam]) -> Instr {
        let mut i = Instr {
            code: Code::Const,
            out: op.out(),
            a: 0,
            b: 0,
            c: 0,
            imm: 0.0,
        };
        match *op {
            Op::Const { value, .. } => i.imm = value,
            Op::Param { index, .. } => i.imm = params[usize::from(index)].value,
            Op::Input { axis, .. } => i.code = [Code::X, Code::Y, Code::Z][usize::from(axis)],
            Op::Unary { op, a, .. } => (i.code, i.a) = (unary(op), a),
            Op::Binary { op, a, b, .. } => (i.code, i.a, i.b) = (binary(op), a, b),
            Op::BinaryImm {
                op, imm_left, a, imm, ..
            } => (i.code, i.a, i.imm) = (binary_imm(op, imm_left), a, imm),
            Op::Blend { op, a, b, k, .. } => (i.code, i.a, i.b, i.imm) = (Code::Blend(op), a, b, k),
            Op::Box { x, y, z, index, .. } => (i.code, i.a, i.b, i.c) = (Code::Box(index), x, y, z),
            Op::Noise { x, y, z, index, .. } => (i.code, i.a, i.b, i.c) = (Code::Noise(index), x, y, z),
            Op::Blobs { x, y, z, index, .. } => (i.code, i.a, i.b, i.c) = (Code::Blobs(index), x, y, z),
        }
        i
    }
}

fn unary(op: UnaryOp) -> Code {
    match op {
        UnaryOp::Neg => Code::Neg,
        UnaryOp::Abs => Code::Abs,
        UnaryOp::Sqrt => Code::Sqrt,
        UnaryOp::Square => Code::Square,
        op => Code::Unary(op),
    }
}

fn binary(op: BinaryOp) -> Code {
    match op {
        BinaryOp::Add => Code::Add,
        BinaryOp::Sub => Code::Sub,
        BinaryOp::Mul => Code::Mul,
        BinaryOp::Div => Code::Div,
        BinaryOp::Min => Code::Min,
        BinaryOp::Max => Code::Max,
        BinaryOp::Hypot => Code::Hypot,
        op => Code::Binary(op),
    }
}

fn binary_imm(op: BinaryOp, imm_left: bool) -> Code {
    match (op, imm_left) {
        // Addition and multiplication commute bit for bit.
        (BinaryOp::Add, _) => Code::AddImm,
        (BinaryOp::Mul, _) => Code::MulImm,
        (BinaryOp::Sub, false) => Code::SubImm,
        (BinaryOp::Sub, true) => Code::ImmSub,
        (BinaryOp::Div, false) => Code::DivImm,
        (BinaryOp::Div, true) => Code::ImmDiv,
        // Operands in order: at a tie of zeros min and max give their second.
        (BinaryOp::Min, false) => Code::MinImm,
        (BinaryOp::Min, true) => Code::ImmMin,
        (BinaryOp::Max, false) => Code::MaxImm,
        (BinaryOp::Max, true) => Code::ImmMax,
        (op, false) => Code::BinaryImm(op),
        (op, true) => Code::ImmBinary(op),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The evaluator streams these through the cache once per chunk of
    /// points: a larger instruction would cost on long tapes.
    #[test]
    fn an_instruction_is_twenty_four_bytes() {
        assert_eq!(std::mem::size_of::<Instr>(), 24);
    }

    #[test]
    fn constants_keep_their_side() {
        let op = |imm_left| Op::BinaryImm {
            op: BinaryOp::Sub,
            imm_left,
            out: 2,
            a: 1,
            imm: 0.5,
        };
        assert_eq!(Instr::of(&op(true), &[]).code, Code::ImmSub);
        assert_eq!(Instr::of(&op(false), &[]).code, Code::SubImm);
        let i = Instr::of(&op(true), &[]);
        assert_eq!((i.out, i.a, i.imm), (2, 1, 0.5));
    }
}
