//! From graph to tape: dead-node removal, constant operands as immediates,
//! and register allocation (`tape::Registers`).
//!
//! Nodes are emitted in graph order (a topological order).

use super::graph::{Bits, Graph, Node, NodeId};
use crate::blobs::BlobSet;
use crate::lang::Diagnostic;
use crate::noise::Noise;
use crate::tape::{Op, Registers, Tape};

/// Builds the tape computing `output`.
pub fn schedule(
    graph: &Graph,
    output: NodeId,
    noises: Vec<Noise>,
    blob_sets: Vec<BlobSet>,
    boxes: Vec<[f64; 3]>,
) -> Result<Tape, Diagnostic> {
    let n = graph.nodes().len();
    let live = liveness(graph, output);
    let mut last_use = vec![u32::MAX; n];
    let mut needs_reg = vec![false; n];
    needs_reg[output as usize] = true;
    for id in (0..n).filter(|&i| live[i]) {
        let node = graph.nodes()[id];
        for input in register_inputs(graph, node) {
            needs_reg[input as usize] = true;
            last_use[input as usize] = id as u32;
        }
    }
    let mut regs = Registers::new(last_use);
    let mut ops = Vec::new();
    let mut spans = Vec::new();
    for id in 0..n {
        if !live[id] || !needs_reg[id] {
            continue;
        }
        let Some(out) = regs.take(id) else {
            return Err(Diagnostic::new(
                graph.span(id as NodeId),
                "the surface needs more than 65 536 registers",
            ));
        };
        let r = |i: NodeId| regs.of(i as usize);
        let op = match graph.nodes()[id] {
            Node::Const(Bits(value)) => Op::Const { out, value },
            Node::Input(axis) => Op::Input { out, axis },
            Node::Unary(op, a) => Op::Unary { op, out, a: r(a) },
            Node::Binary(op, a, b) => match (graph.constant(a), graph.constant(b)) {
                (Some(imm), None) => Op::BinaryImm {
                    op,
                    imm_left: true,
                    out,
                    a: r(b),
                    imm,
                },
                (None, Some(imm)) => Op::BinaryImm {
                    op,
                    imm_left: false,
                    out,
                    a: r(a),
                    imm,
                },
                _ => Op::Binary {
                    op,
                    out,
                    a: r(a),
                    b: r(b),
                },
            },
            Node::Blend(op, a, b, Bits(k)) => Op::Blend {
                op,
                out,
                a: r(a),
                b: r(b),
                k,
            },
            Node::Noise(x, y, z, index) => Op::Noise {
                out,
                x: r(x),
                y: r(y),
                z: r(z),
                index,
            },
            Node::Box(x, y, z, index) => Op::Box {
                out,
                x: r(x),
                y: r(y),
                z: r(z),
                index,
            },
            Node::Blobs(x, y, z, index) => Op::Blobs {
                out,
                x: r(x),
                y: r(y),
                z: r(z),
                index,
            },
        };
        ops.push(op);
        spans.push(graph.span(id as NodeId));
        regs.release(id, register_inputs(graph, graph.nodes()[id]).map(|i| i as usize));
    }
    // The output must be the last op: it is, since it is the highest live id.
    Ok(Tape::new(ops, spans, regs.count(), noises, blob_sets, boxes))
}

/// The inputs of `node` that are read from registers (constants of binary
/// ops become immediates instead).
fn register_inputs(graph: &Graph, node: Node) -> impl Iterator<Item = NodeId> + '_ {
    let binary_imm = matches!(node, Node::Binary(..));
    node.inputs()
        .filter(move |&i| !(binary_imm && graph.constant(i).is_some()))
}

/// Which nodes the output depends on.
fn liveness(graph: &Graph, output: NodeId) -> Vec<bool> {
    let mut live = vec![false; graph.nodes().len()];
    live[output as usize] = true;
    for id in (0..=output as usize).rev() {
        if live[id] {
            for i in graph.nodes()[id].inputs() {
                live[i as usize] = true;
            }
        }
    }
    live
}
