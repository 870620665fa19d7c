//! The flat bytecode tape that every evaluator runs.
//!
//! A tape is a list of [`Op`]s in evaluation order over a small register
//! file; the last op writes the output register. It is built by
//! [`crate::compile`] and owns the data that its noise and blob ops refer to.

mod code;
mod op;
mod regalloc;

pub use code::{Code, Instr};
pub use op::{
    box_distance, box_gradient, compare, fold, max_nan, min_nan, polar_fold, polar_sector, BinaryOp, BlendOp, Op, Reg,
    UnaryOp,
};
pub(crate) use regalloc::Registers;

use crate::blobs::BlobSet;
use crate::lang::Span;
use crate::noise::Noise;
use std::fmt::Write as _;
use std::sync::Arc;

/// A `param` with a range as a tape reads it ([`Op::Param`]): the point
/// evaluators read its value, the interval evaluators and jets its range. So
/// a box's enclosures and bounds hold for every value in the range, and a
/// point's value is f at the compiled value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TapeParam {
    /// The value at a point.
    pub value: f64,
    /// The range's low end.
    pub low: f64,
    /// The range's high end.
    pub high: f64,
}

impl TapeParam {
    /// The point of the range a fraction `t` of the way from low to high.
    pub fn at(&self, t: f64) -> f64 {
        (self.low + t * (self.high - self.low)).clamp(self.low, self.high)
    }
}

/// A compiled function of (x, y, z).
#[derive(Clone, Debug)]
pub struct Tape {
    ops: Vec<Op>,
    /// The ops as the batch evaluator runs them.
    code: Vec<Instr>,
    spans: Vec<Span>,
    registers: usize,
    output: Reg,
    /// Shared with the tapes pruned from this one.
    noises: Arc<[Noise]>,
    blob_sets: Arc<[BlobSet]>,
    boxes: Arc<[[f64; 3]]>,
    params: Arc<[TapeParam]>,
}

/// What ops index besides registers, shared by a tape and the tapes pruned
/// from it.
#[derive(Clone, Debug, Default)]
pub(crate) struct Tables {
    /// The noise functions of [`Op::Noise`].
    pub noises: Vec<Noise>,
    /// The blob sets of [`Op::Blobs`].
    pub blob_sets: Vec<BlobSet>,
    /// The half extents of [`Op::Box`].
    pub boxes: Vec<[f64; 3]>,
    /// The params of [`Op::Param`].
    pub params: Vec<TapeParam>,
}

impl Tape {
    /// Assembles a tape; `spans[i]` is the source text op `i` came from.
    /// The last op's register is the output. Callers (the scheduler) ensure
    /// every register is written before it is read.
    pub(crate) fn new(ops: Vec<Op>, spans: Vec<Span>, registers: usize, tables: Tables) -> Tape {
        assert!(!ops.is_empty(), "a tape has at least one op");
        assert_eq!(ops.len(), spans.len());
        let params: Arc<[TapeParam]> = tables.params.into();
        Tape {
            output: ops[ops.len() - 1].out(),
            code: ops.iter().map(|op| Instr::of(op, &params)).collect(),
            ops,
            spans,
            registers,
            noises: tables.noises.into(),
            blob_sets: tables.blob_sets.into(),
            boxes: tables.boxes.into(),
            params,
        }
    }

    /// Another tape over the same noises, blob sets, boxes and params
    /// (shared, not copied): what pruning builds. Same contract as
    /// [`Tape::new`].
    pub(crate) fn with_ops(&self, ops: Vec<Op>, spans: Vec<Span>, registers: usize) -> Tape {
        assert!(!ops.is_empty(), "a tape has at least one op");
        assert_eq!(ops.len(), spans.len());
        Tape {
            output: ops[ops.len() - 1].out(),
            code: ops.iter().map(|op| Instr::of(op, &self.params)).collect(),
            ops,
            spans,
            registers,
            noises: self.noises.clone(),
            blob_sets: self.blob_sets.clone(),
            boxes: self.boxes.clone(),
            params: self.params.clone(),
        }
    }

    /// The same tape with param `i` valued `values[i]` at points (its
    /// range unchanged): f at other values of the params, for sampling.
    pub fn with_param_values(&self, values: &[f64]) -> Tape {
        assert_eq!(values.len(), self.params.len(), "one value per param");
        let params: Arc<[TapeParam]> = self
            .params
            .iter()
            .zip(values)
            .map(|(p, &value)| TapeParam { value, ..*p })
            .collect();
        Tape {
            ops: self.ops.clone(),
            code: self.ops.iter().map(|op| Instr::of(op, &params)).collect(),
            spans: self.spans.clone(),
            registers: self.registers,
            output: self.output,
            noises: self.noises.clone(),
            blob_sets: self.blob_sets.clone(),
            boxes: self.boxes.clone(),
            params,
        }
    }

    /// A hash of the ops (and so of the function the tape computes, given
    /// the noises, blob sets, boxes and params it shares): tapes with equal ops have
    /// equal fingerprints.
    pub fn fingerprint(&self) -> u64 {
        use std::hash::Hasher;
        let mut h = WordHasher(0);
        for op in &self.ops {
            op.hash_into(&mut h);
        }
        h.finish()
    }

    /// A 128-bit hash of all the tape computes with: its ops, output,
    /// noises, blob sets, boxes and params. Tapes with equal hashes compute the same
    /// function (what a cache of work done on a tape needs; [`Self::fingerprint`]
    /// hashes the ops alone).
    pub fn content_hash(&self) -> u128 {
        let blobs: Vec<String> = self.blob_sets.iter().map(BlobSet::content).collect();
        let boxes: Vec<[u64; 3]> = self.boxes.iter().map(|b| b.map(f64::to_bits)).collect();
        let noises = format!("{:?}", self.noises);
        let params: Vec<[u64; 3]> = self
            .params
            .iter()
            .map(|p| [p.value, p.low, p.high].map(f64::to_bits))
            .collect();
        hash128(&(
            self.fingerprint(),
            self.ops.len(),
            self.output,
            noises,
            blobs,
            boxes,
            params,
        ))
    }

    /// The ops in evaluation order.
    pub fn ops(&self) -> &[Op] {
        &self.ops
    }

    /// The ops as single-dispatch instructions, in the same order.
    pub fn code(&self) -> &[Instr] {
        &self.code
    }

    /// Which of x, y and z f reads (an axis it ignores need not be split
    /// or sampled).
    pub fn used_axes(&self) -> [bool; 3] {
        let mut used = [false; 3];
        for op in &self.ops {
            if let Op::Input { axis, .. } = op {
                used[usize::from(*axis)] = true;
            }
        }
        used
    }

    /// The source span op `i` was compiled from.
    pub fn span(&self, i: usize) -> Span {
        self.spans[i]
    }

    /// Number of registers the evaluators must provide.
    pub fn registers(&self) -> usize {
        self.registers
    }

    /// The register holding f after the last op.
    pub fn output(&self) -> Reg {
        self.output
    }

    /// Number of ops.
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    /// Always false: a tape has at least one op.
    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }

    /// The noise functions that `Op::Noise` indexes.
    pub fn noises(&self) -> &[Noise] {
        &self.noises
    }

    /// The blob sets that `Op::Blobs` indexes.
    pub fn blob_sets(&self) -> &[BlobSet] {
        &self.blob_sets
    }

    /// The half extents that `Op::Box` indexes.
    pub fn boxes(&self) -> &[[f64; 3]] {
        &self.boxes
    }

    /// The params that `Op::Param` indexes: none unless the tape was
    /// compiled for a bound over the params' ranges.
    pub fn params(&self) -> &[TapeParam] {
        &self.params
    }

    /// A readable listing: one op a line, then the op and register counts.
    pub fn disassemble(&self) -> String {
        let mut s = String::new();
        for (i, op) in self.ops.iter().enumerate() {
            let _ = writeln!(s, "{i:>6}  {op}");
        }
        for (i, h) in self.boxes.iter().enumerate() {
            let _ = writeln!(s, "# box#{i}: half extents {h:?}");
        }
        for (i, p) in self.params.iter().enumerate() {
            let _ = writeln!(s, "# param#{i}: {} in [{}, {}]", p.value, p.low, p.high);
        }
        for (i, b) in self.blob_sets.iter().enumerate() {
            let _ = writeln!(s, "# blobs#{i}: {} {} blobs", b.len(), b.kernel().name());
        }
        let _ = writeln!(
            s,
            "# {} ops, {} registers, output r{}",
            self.ops.len(),
            self.registers,
            self.output
        );
        s
    }
}

/// A fast multiplicative hash of words (FxHash's step): fingerprints are
/// taken of every pruned tape, and need no resistance to chosen inputs.
struct WordHasher(u64);

impl std::hash::Hasher for WordHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_u8(&mut self, v: u8) {
        self.write_u64(u64::from(v));
    }

    fn write_u16(&mut self, v: u16) {
        self.write_u64(u64::from(v));
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

/// A 128-bit hash of `value`: two 64-bit hashes, seeded apart. Stable within
/// one build of imp (the standard hasher may change between Rust releases).
pub fn hash128(value: &impl std::hash::Hash) -> u128 {
    use std::hash::{Hash, Hasher};
    let half = |seed: u64| {
        let mut h = std::hash::DefaultHasher::new();
        seed.hash(&mut h);
        value.hash(&mut h);
        h.finish()
    };
    (u128::from(half(1)) << 64) | u128::from(half(2))
}
