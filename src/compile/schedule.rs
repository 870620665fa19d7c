//! From graph to tape: dead-node removal, constant operands as immediates,
//! and register allocation (`tape::Registers`).
//!
//! Nodes are emitted in a depth-first post-order from the output: each
//! operand's ops just before the op that first reads it, so a long fold
//! (`min` of 100 000 shapes, or a sum) holds a few values at a time, where
//! the graph's creation order would hold every operand until the fold.

use super::graph::{Bits, Graph, Node, NodeId};
use crate::lang::Diagnostic;
use crate::tape::{Op, Registers, Tables, Tape};

/// Builds the tape computing `output`, which takes the graph's blob sets,
/// boxes, noise functions and params.
pub fn schedule(graph: Graph, output: NodeId) -> Result<Tape, Diagnostic> {
    let n = graph.nodes().len();
    let order = post_order(&graph, output);
    let mut last_use = vec![u32::MAX; n];
    let mut needs_reg = vec![false; n];
    needs_reg[output as usize] = true;
    for &id in &order {
        for input in register_inputs(&graph, graph.nodes()[id as usize]) {
            needs_reg[input as usize] = true;
            last_use[input as usize] = id;
        }
    }
    let mut regs = Registers::new(last_use);
    let mut ops = Vec::new();
    let mut spans = Vec::new();
    for id in order.into_iter().map(|id| id as usize) {
        if !needs_reg[id] {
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
            Node::Param(index) => Op::Param { out, index },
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
        regs.release(id, register_inputs(&graph, graph.nodes()[id]).map(|i| i as usize));
    }
    // The output must be the last op: it is, as the root of the post-order.
    let tables = Tables {
        noises: graph.noises,
        blob_sets: graph.blob_sets,
        boxes: graph.boxes,
        params: graph.params,
    };
    Ok(Tape::new(ops, spans, regs.count(), tables))
}

/// The inputs of `node` that are read from registers (constants of binary
/// ops become immediates instead).
fn register_inputs(graph: &Graph, node: Node) -> impl Iterator<Item = NodeId> + '_ {
    let binary_imm = matches!(node, Node::Binary(..));
    node.inputs()
        .filter(move |&i| !(binary_imm && graph.constant(i).is_some()))
}

/// The nodes the output depends on, each after its inputs, depth first
/// from the output, without recursion. Of a node's inputs the one needing
/// the most registers goes first (Sethi and Ullman's order, with the
/// needs counted as if the graph were a tree): it is done while no other
/// value waits, and the smaller ones while only its value does.
fn post_order(graph: &Graph, output: NodeId) -> Vec<NodeId> {
    let nodes = graph.nodes();
    // Ids are a topological order: inputs come before their users.
    let mut need = vec![0u32; output as usize + 1];
    for id in 0..=output as usize {
        let mut inputs: Vec<u32> = nodes[id].inputs().map(|i| need[i as usize]).collect();
        inputs.sort_unstable_by(|a, b| b.cmp(a));
        need[id] = match nodes[id] {
            // An immediate operand, as a rule.
            Node::Const(_) => 0,
            _ => inputs
                .iter()
                .zip(0..)
                .map(|(&n, i)| n.saturating_add(i))
                .max()
                .unwrap_or(0)
                .max(1),
        };
    }
    let mut seen = vec![false; nodes.len()];
    let mut order = Vec::new();
    // (node, whether its inputs are done).
    let mut stack = vec![(output, false)];
    while let Some((id, inputs_done)) = stack.pop() {
        if inputs_done {
            order.push(id);
            continue;
        }
        if std::mem::replace(&mut seen[id as usize], true) {
            continue;
        }
        stack.push((id, true));
        let mut inputs: Vec<NodeId> = nodes[id as usize].inputs().filter(|&i| !seen[i as usize]).collect();
        // Popped last first: the neediest, then the latest made.
        inputs.sort_unstable_by_key(|&i| (need[i as usize], i));
        stack.extend(inputs.into_iter().map(|i| (i, false)));
    }
    order
}
