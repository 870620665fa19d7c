//! The SSA expression graph: hash-consed (common subexpressions are shared),
//! constant-folded and lightly simplified as it is built.
//!
//! Nodes are created after their inputs, so node order is a topological
//! order, and the scheduler can emit them as they are numbered. The graph
//! also holds the blob sets, boxes and noise functions its nodes index.

use crate::blobs::BlobSet;
use crate::lang::{Diagnostic, Span};
use crate::noise::Noise;
use crate::tape::{BinaryOp, BlendOp, TapeParam, UnaryOp};
use std::collections::HashMap;

/// Index of a node in its [`Graph`].
pub type NodeId = u32;

/// An `f64` compared and hashed by its bits, so constants can be hash-consed.
#[derive(Clone, Copy, Debug)]
pub struct Bits(pub f64);

impl PartialEq for Bits {
    fn eq(&self, o: &Self) -> bool {
        self.0.to_bits() == o.0.to_bits()
    }
}
impl Eq for Bits {}
impl std::hash::Hash for Bits {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.0.to_bits().hash(h)
    }
}

/// One node of the graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// A constant.
    Const(Bits),
    /// x, y or z.
    Input(u8),
    /// `op(a)`
    Unary(UnaryOp, NodeId),
    /// `op(a, b)`
    Binary(BinaryOp, NodeId, NodeId),
    /// `op(a, b, k)`
    Blend(BlendOp, NodeId, NodeId, Bits),
    /// Noise number `index` at (x, y, z).
    Noise(NodeId, NodeId, NodeId, u16),
    /// Blob set number `index` at (x, y, z).
    Blobs(NodeId, NodeId, NodeId, u16),
    /// Distance to box number `index` at (x, y, z).
    Box(NodeId, NodeId, NodeId, u16),
    /// Param number `index`: never folded, as its value over a box is a range.
    Param(u16),
}

impl Node {
    /// The node's inputs, in order.
    pub fn inputs(&self) -> impl Iterator<Item = NodeId> {
        let (n, a) = match *self {
            Node::Const(_) | Node::Input(_) | Node::Param(_) => (0, [0; 3]),
            Node::Unary(_, a) => (1, [a, 0, 0]),
            Node::Binary(_, a, b) | Node::Blend(_, a, b, _) => (2, [a, b, 0]),
            Node::Noise(x, y, z, _) | Node::Blobs(x, y, z, _) | Node::Box(x, y, z, _) => (3, [x, y, z]),
        };
        a.into_iter().take(n)
    }
}

/// The graph under construction.
#[derive(Clone, Default, Debug)]
pub struct Graph {
    nodes: Vec<Node>,
    spans: Vec<Span>,
    index: HashMap<Node, NodeId>,
    /// The blob sets that [`Node::Blobs`] index.
    pub blob_sets: Vec<BlobSet>,
    /// Half extents of the boxes that [`Node::Box`] index.
    pub boxes: Vec<[f64; 3]>,
    /// The noise functions that [`Node::Noise`] index (index 0, the file's
    /// seed, is the only one: made on first use, so a tape without noise
    /// carries none).
    pub noises: Vec<Noise>,
    /// The params that [`Node::Param`] index.
    pub params: Vec<TapeParam>,
    /// The seed of the file's noise.
    seed: u64,
}

impl Graph {
    /// An empty graph whose noise has the seed 0.
    pub fn new() -> Self {
        Graph::default()
    }

    /// An empty graph whose noise has the seed `seed`.
    pub fn seeded(seed: u64) -> Self {
        Graph {
            seed,
            ..Graph::default()
        }
    }

    /// Registers a blob set and returns its index.
    pub fn add_blob_set(&mut self, set: BlobSet, span: Span) -> Result<u16, Diagnostic> {
        if self.blob_sets.len() >= u16::MAX as usize {
            return Err(Diagnostic::new(span, "too many blob sets (at most 65 535)"));
        }
        self.blob_sets.push(set);
        Ok((self.blob_sets.len() - 1) as u16)
    }

    /// Registers the half extents of a box and returns its index, or none
    /// when the indices run out.
    pub fn add_box(&mut self, half_extents: [f64; 3]) -> Option<u16> {
        if self.boxes.len() >= u16::MAX as usize {
            return None;
        }
        self.boxes.push(half_extents);
        Some((self.boxes.len() - 1) as u16)
    }

    /// A node for a new param, or none when the indices run out.
    pub fn param(&mut self, param: TapeParam, span: Span) -> Option<NodeId> {
        let index = u16::try_from(self.params.len()).ok()?;
        self.params.push(param);
        Some(self.intern(Node::Param(index), span))
    }

    /// The index of the file's noise, made on first use.
    pub fn noise_index(&mut self) -> u16 {
        if self.noises.is_empty() {
            self.noises.push(Noise::new(self.seed));
        }
        0
    }

    /// The nodes, in creation (topological) order.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The span of the source that first created node `id`.
    pub fn span(&self, id: NodeId) -> Span {
        self.spans[id as usize]
    }

    /// Node `id`.
    pub fn node(&self, id: NodeId) -> Node {
        self.nodes[id as usize]
    }

    /// The constant value of `id`, if it is a constant.
    pub fn constant(&self, id: NodeId) -> Option<f64> {
        match self.node(id) {
            Node::Const(Bits(v)) => Some(v),
            _ => None,
        }
    }

    fn intern(&mut self, node: Node, span: Span) -> NodeId {
        if let Some(&id) = self.index.get(&node) {
            return id;
        }
        let id = self.nodes.len() as NodeId;
        self.nodes.push(node);
        self.spans.push(span);
        self.index.insert(node, id);
        id
    }

    /// A constant node.
    pub fn constant_node(&mut self, v: f64, span: Span) -> NodeId {
        self.intern(Node::Const(Bits(v)), span)
    }

    /// The input x (0), y (1) or z (2).
    pub fn input(&mut self, axis: u8, span: Span) -> NodeId {
        self.intern(Node::Input(axis), span)
    }

    /// `op(a)`, folded and simplified.
    pub fn unary(&mut self, op: UnaryOp, a: NodeId, span: Span) -> NodeId {
        if let Some(v) = self.constant(a) {
            return self.constant_node(op.apply(v), span);
        }
        match (op, self.node(a)) {
            (UnaryOp::Neg, Node::Unary(UnaryOp::Neg, inner)) => return inner,
            (UnaryOp::Square | UnaryOp::Abs, Node::Unary(UnaryOp::Neg, inner)) => return self.unary(op, inner, span),
            (UnaryOp::Abs, Node::Unary(UnaryOp::Abs | UnaryOp::Square | UnaryOp::Exp, _)) => return a,
            (UnaryOp::Abs, Node::Binary(BinaryOp::Hypot, _, _)) => return a,
            (UnaryOp::Sqrt, _) => {
                if let Some(h) = self.norm_of_squares(a, span) {
                    return h;
                }
            }
            _ => {}
        }
        self.intern(Node::Unary(op, a), span)
    }

    /// `op(a, b)`, folded, simplified and with commutative operands ordered.
    pub fn binary(&mut self, op: BinaryOp, a: NodeId, b: NodeId, span: Span) -> NodeId {
        let (ca, cb) = (self.constant(a), self.constant(b));
        // `e * 0` and `e - e` are 0 for every `e`, constant or not, defined or not.
        if op == BinaryOp::Mul && (ca == Some(0.0) || cb == Some(0.0)) || op == BinaryOp::Sub && a == b {
            return self.constant_node(0.0, span);
        }
        if let (Some(x), Some(y)) = (ca, cb) {
            return self.constant_node(op.apply(x, y), span);
        }
        match op {
            BinaryOp::Add if cb == Some(0.0) => return a,
            BinaryOp::Add if ca == Some(0.0) => return b,
            BinaryOp::Sub if cb == Some(0.0) => return a,
            BinaryOp::Sub if ca == Some(0.0) => return self.unary(UnaryOp::Neg, b, span),
            BinaryOp::Mul if cb == Some(1.0) => return a,
            BinaryOp::Mul if ca == Some(1.0) => return b,
            BinaryOp::Mul if cb == Some(-1.0) => return self.unary(UnaryOp::Neg, a, span),
            BinaryOp::Mul if ca == Some(-1.0) => return self.unary(UnaryOp::Neg, b, span),
            BinaryOp::Mul if a == b => return self.unary(UnaryOp::Square, a, span),
            BinaryOp::Div if cb == Some(1.0) => return a,
            BinaryOp::Min | BinaryOp::Max if a == b => return a,
            BinaryOp::Hypot => {
                if cb == Some(0.0) {
                    return self.unary(UnaryOp::Abs, a, span);
                }
                if ca == Some(0.0) {
                    return self.unary(UnaryOp::Abs, b, span);
                }
                let a = self.strip_neg(a);
                let b = self.strip_neg(b);
                if let Some((p, q)) = self.unturned(a, b) {
                    return self.binary(BinaryOp::Hypot, p, q, span);
                }
                return self.intern_commutative(op, a, b, span);
            }
            _ => {}
        }
        if op.commutes() {
            self.intern_commutative(op, a, b, span)
        } else {
            self.intern(Node::Binary(op, a, b), span)
        }
    }

    /// The pair `(p, q)` that `(a, b)` (in either order) is turned from by an
    /// angle `t`, as `[p cos t - q sin t, p sin t + q cos t]` (the form
    /// rotations lower to), where `t` is built from ops defined everywhere:
    /// then `hypot(a, b) = hypot(p, q)`. Written so, the norm's bound is
    /// that of `(p, q)`; the turned components' slopes grow with the
    /// angle's (`length(rotate_x(p, 100 * z))` bounded at 20 instead of 1).
    pub fn unturned(&self, a: NodeId, b: NodeId) -> Option<(NodeId, NodeId)> {
        [(a, b), (b, a)]
            .into_iter()
            .find_map(|(a, b)| self.turned(a, b).or_else(|| self.turned_by_constant(a, b)))
    }

    /// [`unturned`](Self::unturned) for a constant angle, whose cosine and
    /// sine are folded to constants `c`, `s` (`c^2 + s^2 = 1` up to rounding;
    /// the norm then differs from the pair's by about an ulp).
    fn turned_by_constant(&self, a: NodeId, b: NodeId) -> Option<(NodeId, NodeId)> {
        let Node::Binary(BinaryOp::Sub, pc, qs) = self.node(a) else {
            return None;
        };
        let Node::Binary(BinaryOp::Add, l, r) = self.node(b) else {
            return None;
        };
        let (p, c) = self.scaled(pc)?;
        let (q, sn) = self.scaled(qs)?;
        if (c * c + sn * sn - 1.0).abs() > 4.0 * f64::EPSILON {
            return None;
        }
        let ps = self.find(Node::Const(Bits(sn)))?;
        let qc = self.find(Node::Const(Bits(c)))?;
        let ps = self.find_commutative(BinaryOp::Mul, p, ps)?;
        let qc = self.find_commutative(BinaryOp::Mul, q, qc)?;
        ((l, r) == (ps.min(qc), ps.max(qc))).then_some((p, q))
    }

    /// Node `m` read as `e * c` for a constant `c` that is not 0 or 1.
    fn scaled(&self, m: NodeId) -> Option<(NodeId, f64)> {
        let Node::Binary(BinaryOp::Mul, l, r) = self.node(m) else {
            return None;
        };
        match (self.constant(l), self.constant(r)) {
            (Some(c), None) => Some((r, c)),
            (None, Some(c)) => Some((l, c)),
            _ => None,
        }
    }

    fn turned(&self, a: NodeId, b: NodeId) -> Option<(NodeId, NodeId)> {
        let Node::Binary(BinaryOp::Sub, pc, qs) = self.node(a) else {
            return None;
        };
        let Node::Binary(BinaryOp::Add, l, r) = self.node(b) else {
            return None;
        };
        for (p, t) in self.factor_of(pc, UnaryOp::Cos) {
            for (q, t2) in self.factor_of(qs, UnaryOp::Sin) {
                if t != t2 || !self.defined_everywhere(t) {
                    continue;
                }
                let sin = self.find(Node::Unary(UnaryOp::Sin, t));
                let cos = self.find(Node::Unary(UnaryOp::Cos, t));
                let ps = sin.and_then(|s| self.find_commutative(BinaryOp::Mul, p, s));
                let qc = cos.and_then(|c| self.find_commutative(BinaryOp::Mul, q, c));
                if let (Some(ps), Some(qc)) = (ps, qc) {
                    if (l, r) == (ps.min(qc), ps.max(qc)) {
                        return Some((p, q));
                    }
                }
            }
        }
        None
    }

    /// The ways of reading node `m` as `e * op(t)`: each `(e, t)`.
    fn factor_of(&self, m: NodeId, op: UnaryOp) -> Vec<(NodeId, NodeId)> {
        let Node::Binary(BinaryOp::Mul, l, r) = self.node(m) else {
            return Vec::new();
        };
        [(l, r), (r, l)]
            .into_iter()
            .filter_map(|(e, f)| match self.node(f) {
                Node::Unary(o, t) if o == op => Some((e, t)),
                _ => None,
            })
            .collect()
    }

    fn find(&self, node: Node) -> Option<NodeId> {
        self.index.get(&node).copied()
    }

    fn find_commutative(&self, op: BinaryOp, a: NodeId, b: NodeId) -> Option<NodeId> {
        self.find(Node::Binary(op, a.min(b), a.max(b)))
    }

    /// Whether node `id` is built from the coordinates and finite constants
    /// by ops defined everywhere (sums, products, sines, min, max, norms...):
    /// no division, root, logarithm or step, so it is never undefined.
    fn defined_everywhere(&self, id: NodeId) -> bool {
        let mut todo = vec![id];
        let mut seen = std::collections::HashSet::new();
        while let Some(n) = todo.pop() {
            if !seen.insert(n) {
                continue;
            }
            let total = match self.node(n) {
                Node::Const(Bits(v)) => v.is_finite(),
                // A param's range is finite.
                Node::Input(_) | Node::Param(_) => true,
                Node::Unary(op, _) => matches!(
                    op,
                    UnaryOp::Neg | UnaryOp::Abs | UnaryOp::Square | UnaryOp::Sin | UnaryOp::Cos | UnaryOp::Atan
                ),
                Node::Binary(op, _, _) => matches!(
                    op,
                    BinaryOp::Add | BinaryOp::Sub | BinaryOp::Mul | BinaryOp::Min | BinaryOp::Max | BinaryOp::Hypot
                ),
                _ => false,
            };
            if !total {
                return false;
            }
            todo.extend(self.node(n).inputs());
        }
        true
    }

    fn intern_commutative(&mut self, op: BinaryOp, a: NodeId, b: NodeId, span: Span) -> NodeId {
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        self.intern(Node::Binary(op, a, b), span)
    }

    fn strip_neg(&self, a: NodeId) -> NodeId {
        match self.node(a) {
            Node::Unary(UnaryOp::Neg, inner) => inner,
            _ => a,
        }
    }

    /// `op(a, b, k)`; `k` must be a positive constant.
    pub fn blend(&mut self, op: BlendOp, a: NodeId, b: NodeId, k: f64, span: Span) -> NodeId {
        if let (Some(x), Some(y)) = (self.constant(a), self.constant(b)) {
            return self.constant_node(op.apply(x, y, k), span);
        }
        if a == b {
            // smin(a, a, k) = a - k/4 and smax(a, a, k) = a + k/4.
            let shift = self.constant_node(0.25 * k, span);
            let bop = if op == BlendOp::SMin {
                BinaryOp::Sub
            } else {
                BinaryOp::Add
            };
            return self.binary(bop, a, shift, span);
        }
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        self.intern(Node::Blend(op, a, b, Bits(k)), span)
    }

    /// Noise number `index` at (x, y, z).
    pub fn noise(&mut self, xyz: [NodeId; 3], index: u16, span: Span) -> NodeId {
        self.intern(Node::Noise(xyz[0], xyz[1], xyz[2], index), span)
    }

    /// Blob set number `index` at (x, y, z).
    pub fn blobs(&mut self, xyz: [NodeId; 3], index: u16, span: Span) -> NodeId {
        self.intern(Node::Blobs(xyz[0], xyz[1], xyz[2], index), span)
    }

    /// Distance to box number `index` at (x, y, z).
    pub fn box_sdf(&mut self, xyz: [NodeId; 3], index: u16, span: Span) -> NodeId {
        self.intern(Node::Box(xyz[0], xyz[1], xyz[2], index), span)
    }

    /// When `a` is a sum of squares and non-negative constants, each
    /// perhaps scaled by a non-negative constant factor or divisor (`4 y^2`,
    /// `2 (x^2 + y^2)`, `(x^2 + y^2) / 4`), the node `hypot(hypot(e1, e2),
    /// ...)` equal to `sqrt(a)`, with `sqrt(w) e` for a square `e^2` scaled
    /// by `w` (equal to `sqrt(w e^2)` up to rounding): a norm is 1-Lipschitz
    /// in its arguments, where a plain square root has an unbounded slope at 0.
    fn norm_of_squares(&mut self, a: NodeId, span: Span) -> Option<NodeId> {
        let mut stack = vec![(a, 1.0f64)];
        let mut terms: Vec<(NodeId, f64)> = Vec::new();
        let mut constant = 0.0;
        while let Some((n, w)) = stack.pop() {
            if !(w.is_finite() && w >= 0.0) {
                return None;
            }
            // A non-negative constant factor.
            let factor = |c: NodeId| self.constant(c).filter(|&c| c >= 0.0);
            match self.node(n) {
                Node::Binary(BinaryOp::Add, l, r) => {
                    stack.push((r, w));
                    stack.push((l, w));
                }
                Node::Binary(BinaryOp::Mul, l, r) => match (factor(l), factor(r)) {
                    (Some(c), _) => stack.push((r, w * c)),
                    (None, Some(c)) => stack.push((l, w * c)),
                    (None, None) => return None,
                },
                Node::Binary(BinaryOp::Div, l, r) => match factor(r) {
                    Some(c) if c > 0.0 => stack.push((l, w / c)),
                    _ => return None,
                },
                Node::Unary(UnaryOp::Square, e) => terms.push((e, w)),
                Node::Const(Bits(c)) if c >= 0.0 => constant += w * c,
                _ => return None,
            }
            if terms.len() > 4096 {
                return None;
            }
        }
        let mut parts: Vec<NodeId> = Vec::new();
        for (e, w) in terms {
            if w == 1.0 {
                parts.push(e);
            } else if w > 0.0 {
                let root = self.constant_node(w.sqrt(), span);
                parts.push(self.binary(BinaryOp::Mul, root, e, span));
            }
        }
        if !constant.is_finite() {
            return None;
        }
        if constant > 0.0 {
            let c = self.constant_node(constant.sqrt(), span);
            parts.push(c);
        }
        let Some(&first) = parts.first() else {
            // Every term scaled by 0: sqrt(0).
            return Some(self.constant_node(0.0, span));
        };
        if parts.len() == 1 {
            return Some(self.unary(UnaryOp::Abs, first, span));
        }
        let mut acc = first;
        for &t in &parts[1..] {
            acc = self.binary(BinaryOp::Hypot, acc, t, span);
        }
        Some(acc)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn common_subexpressions_are_shared() {
        let mut g = Graph::new();
        let s = Span::default();
        let x = g.input(0, s);
        let y = g.input(1, s);
        let a = g.binary(BinaryOp::Add, x, y, s);
        let b = g.binary(BinaryOp::Add, y, x, s);
        assert_eq!(a, b);
        assert_eq!(g.nodes().len(), 3);
    }

    #[test]
    fn constants_fold() {
        let mut g = Graph::new();
        let s = Span::default();
        let two = g.constant_node(2.0, s);
        let three = g.constant_node(3.0, s);
        let p = g.binary(BinaryOp::Mul, two, three, s);
        assert_eq!(g.constant(p), Some(6.0));
        let r = g.unary(UnaryOp::Sqrt, p, s);
        assert_eq!(g.constant(r), Some(6f64.sqrt()));
    }

    #[test]
    fn sqrt_of_sum_of_squares_becomes_a_norm() {
        let mut g = Graph::new();
        let s = Span::default();
        let x = g.input(0, s);
        let y = g.input(1, s);
        let x2 = g.binary(BinaryOp::Mul, x, x, s);
        let y2 = g.unary(UnaryOp::Square, y, s);
        let sum = g.binary(BinaryOp::Add, x2, y2, s);
        let r = g.unary(UnaryOp::Sqrt, sum, s);
        assert_eq!(g.node(r), Node::Binary(BinaryOp::Hypot, x, y));
    }

    #[test]
    fn sqrt_of_scaled_squares_becomes_a_norm() {
        let mut g = Graph::new();
        let s = Span::default();
        let [x, y] = [0, 1].map(|a| g.input(a, s));
        let [x2, y2] = [x, y].map(|e| g.unary(UnaryOp::Square, e, s));
        let [two, four] = [2.0, 4.0].map(|c| g.constant_node(c, s));
        // sqrt(x^2 + 4 y^2) = hypot(x, 2 y)
        let y2_4 = g.binary(BinaryOp::Mul, four, y2, s);
        let sum = g.binary(BinaryOp::Add, x2, y2_4, s);
        let r = g.unary(UnaryOp::Sqrt, sum, s);
        let y_2 = g.binary(BinaryOp::Mul, two, y, s);
        assert_eq!(g.node(r), Node::Binary(BinaryOp::Hypot, x, y_2));
        // sqrt((x^2 + y^2) / 4) = hypot(x / 2, y / 2), as products by 0.5
        let xy = g.binary(BinaryOp::Add, x2, y2, s);
        let quarter = g.binary(BinaryOp::Div, xy, four, s);
        let r = g.unary(UnaryOp::Sqrt, quarter, s);
        let half = g.constant_node(0.5, s);
        let (hx, hy) = (g.binary(BinaryOp::Mul, half, x, s), g.binary(BinaryOp::Mul, half, y, s));
        assert_eq!(g.node(r), Node::Binary(BinaryOp::Hypot, hx, hy));
        // A negative factor is no norm.
        let minus = g.constant_node(-4.0, s);
        let neg = g.binary(BinaryOp::Mul, minus, y2, s);
        let sum = g.binary(BinaryOp::Add, x2, neg, s);
        let r = g.unary(UnaryOp::Sqrt, sum, s);
        assert_eq!(g.node(r), Node::Unary(UnaryOp::Sqrt, sum));
    }

    #[test]
    fn sqrt_of_other_sums_stays_a_sqrt() {
        let mut g = Graph::new();
        let s = Span::default();
        let x = g.input(0, s);
        let y = g.input(1, s);
        let sum = g.binary(BinaryOp::Add, x, y, s);
        let r = g.unary(UnaryOp::Sqrt, sum, s);
        assert_eq!(g.node(r), Node::Unary(UnaryOp::Sqrt, sum));
    }
}
