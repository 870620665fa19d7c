//! The `.vm` text format of fidget and libfive-style tapes: one node a line,
//! `NAME OPCODE ARGS...`, ARGS naming earlier nodes, `#` comments, the last
//! line the output. It compiles through the same graph as `.imp` files, so
//! such models get constant folding, common subexpressions, the norm rule for
//! `sqrt` of sums of squares, and a Lipschitz bound.

use super::graph::{Graph, NodeId};
use super::schedule;
use super::surface::{Bounds, Surface};
use crate::lang::{Diagnostic, Span};
use crate::tape::{BinaryOp, UnaryOp};
use std::collections::HashMap;

/// Default bounds of a `.vm` model.
pub const VM_BOUNDS: Bounds = Bounds {
    lo: [-1.0; 3],
    hi: [1.0; 3],
};

/// The opcodes of the format taking one argument, and their ops.
const UNARY: &[(&str, UnaryOp)] = &[
    ("neg", UnaryOp::Neg),
    ("abs", UnaryOp::Abs),
    ("sqrt", UnaryOp::Sqrt),
    ("square", UnaryOp::Square),
    ("floor", UnaryOp::Floor),
    ("ceil", UnaryOp::Ceil),
    ("round", UnaryOp::Round),
    ("sin", UnaryOp::Sin),
    ("cos", UnaryOp::Cos),
    ("tan", UnaryOp::Tan),
    ("asin", UnaryOp::Asin),
    ("acos", UnaryOp::Acos),
    ("atan", UnaryOp::Atan),
    ("exp", UnaryOp::Exp),
    ("ln", UnaryOp::Ln),
    ("not", UnaryOp::Not),
];
/// The opcodes of the format taking two arguments, and their ops.
const BINARY: &[(&str, BinaryOp)] = &[
    ("add", BinaryOp::Add),
    ("sub", BinaryOp::Sub),
    ("mul", BinaryOp::Mul),
    ("div", BinaryOp::Div),
    ("min", BinaryOp::Min),
    ("max", BinaryOp::Max),
    ("atan2", BinaryOp::Atan2),
    ("compare", BinaryOp::Compare),
    ("mod", BinaryOp::Mod),
    ("fold", BinaryOp::Fold),
    ("and", BinaryOp::And),
    ("or", BinaryOp::Or),
];

/// The op of `opcode` in `table`.
fn lookup<T: Copy>(table: &[(&str, T)], opcode: &str) -> Option<T> {
    table.iter().find(|(name, _)| *name == opcode).map(|&(_, op)| op)
}

/// Whether `text` (read from stdin, which has no name to tell) is a `.vm`
/// tape: its first line of code is `NAME OPCODE ...`, which no `.imp`
/// statement is (each starts with a keyword and ends with `;`).
pub fn looks_like_vm(text: &str) -> bool {
    let Some(code) = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or(""))
        .find(|c| !c.trim().is_empty())
    else {
        return false;
    };
    let words: Vec<&str> = code.split_whitespace().collect();
    !code.contains(';')
        && words.len() >= 2
        && (["const", "var-x", "var-y", "var-z"].contains(&words[1])
            || lookup(UNARY, words[1]).is_some()
            || lookup(BINARY, words[1]).is_some())
}

/// Compiles a `.vm` text.
pub fn compile_vm(source: &str) -> Result<Surface, Diagnostic> {
    let mut g = Graph::new();
    let mut names: HashMap<&str, NodeId> = HashMap::new();
    let mut last = None;
    let mut offset = 0;
    for line in source.split_inclusive('\n') {
        let start = offset;
        offset += line.len();
        let code = line.split('#').next().unwrap_or("");
        let mut words = Vec::new();
        let mut pos = 0;
        for w in code.split(|c: char| c.is_ascii_whitespace()) {
            if !w.is_empty() {
                words.push((w, Span::new(start + pos, start + pos + w.len())));
            }
            pos += w.len() + 1;
        }
        if words.is_empty() {
            continue;
        }
        let (name, name_span) = words[0];
        let Some(&(opcode, op_span)) = words.get(1) else {
            return Err(Diagnostic::new(name_span, "expected an opcode after the node name"));
        };
        let args = &words[2..];
        let arg = |i: usize| -> Result<NodeId, Diagnostic> {
            let (a, sp) = args[i];
            names
                .get(a)
                .copied()
                .ok_or_else(|| Diagnostic::new(sp, format!("unknown node `{a}`")))
        };
        let want = |n: usize| -> Result<(), Diagnostic> {
            if args.len() == n {
                Ok(())
            } else {
                Err(Diagnostic::new(
                    op_span,
                    format!("`{opcode}` takes {n} argument(s), found {}", args.len()),
                ))
            }
        };
        let span = name_span.to(args.last().map_or(op_span, |a| a.1));
        let id = match opcode {
            "const" => {
                want(1)?;
                let (text, sp) = args[0];
                let v: f64 = text
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite())
                    .ok_or_else(|| Diagnostic::new(sp, format!("`{text}` is not a finite number")))?;
                g.constant_node(v, span)
            }
            "var-x" | "var-y" | "var-z" => {
                want(0)?;
                g.input(opcode.as_bytes()[4] - b'x', span)
            }
            opcode => {
                if let Some(op) = lookup(UNARY, opcode) {
                    want(1)?;
                    let a = arg(0)?;
                    g.unary(op, a, span)
                } else if let Some(op) = lookup(BINARY, opcode) {
                    want(2)?;
                    let (a, b) = (arg(0)?, arg(1)?);
                    g.binary(op, a, b, span)
                } else {
                    return Err(Diagnostic::new(op_span, format!("unknown opcode `{opcode}`")));
                }
            }
        };
        names.insert(name, id);
        last = Some(id);
    }
    let Some(out) = last else {
        return Err(Diagnostic::new(
            Span::new(source.len(), source.len()),
            "the .vm file has no nodes",
        ));
    };
    let tape = schedule::schedule(g, out)?;
    Ok(Surface {
        tape,
        bounds: VM_BOUNDS,
        lipschitz: None,
        lipschitz_span: None,
        camera: None,
        lights: Vec::new(),
        color: None,
        background: None,
        parts: Vec::new(),
        shadows: None,
        occlusion: None,
        seed: 0,
        params: Vec::new(),
        uses_time: false,
        range_bound: super::RangeBound::NoRange,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::PointEval;

    #[test]
    fn the_format_example_compiles() {
        let src = "x var-x\ny var-y\nx2 square x\ny2 square y\nr2 add x2 y2\nhalf const 0.5\nout sub r2 half\n";
        let s = compile_vm(src).unwrap();
        let v = PointEval::new(&s.tape).eval([0.5, 0.25, 0.0]);
        assert!((v - (0.25 + 0.0625 - 0.5)).abs() < 1e-15);
    }

    #[test]
    fn unknown_opcodes_name_the_line() {
        let src = "x var-x\nf frob x\n";
        let e = compile_vm(src).unwrap_err().locate("m.vm", src);
        assert_eq!((e.line, e.column), (2, 3));
        assert!(e.message.contains("frob"));
        for c in ["nan", "inf", "1e999", "one"] {
            let src = format!("x var-x\nc const {c}\n");
            let e = compile_vm(&src).unwrap_err().locate("m.vm", &src);
            assert_eq!((e.line, e.column), (2, 9), "{c}");
            assert!(e.message.contains("is not a finite number"), "{c}: {}", e.message);
        }
    }

    #[test]
    fn every_opcode_of_the_format_compiles() {
        for &(op, _) in UNARY {
            let src = format!("x var-x\nf {op} x\n");
            let s = compile_vm(&src).unwrap_or_else(|e| panic!("{op}: {}", e.message));
            assert!(
                s.tape.disassemble().contains(op) || op == "neg" || op == "square",
                "{op}"
            );
        }
        for &(op, _) in BINARY {
            let src = format!("x var-x\ny var-y\nf {op} x y\n");
            let s = compile_vm(&src).unwrap_or_else(|e| panic!("{op}: {}", e.message));
            assert!(s.tape.disassemble().contains(op), "{op}: {}", s.tape.disassemble());
        }
    }

    #[test]
    fn tapes_are_told_from_imp_files_by_their_first_line() {
        assert!(looks_like_vm("# a model\n\n_0 var-x\n_1 square _0\n"));
        let examples = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/examples")).unwrap();
        for file in examples {
            let path = file.unwrap().path();
            assert!(!looks_like_vm(&std::fs::read_to_string(&path).unwrap()), "{path:?}");
        }
        for imp in [
            "surface x;",
            "# c\nlet a = x;\nsurface a;",
            "surface\n  x;",
            "let a =\n 1; surface a;",
            "",
            "# only",
        ] {
            assert!(!looks_like_vm(imp), "{imp:?}");
        }
    }

    #[test]
    fn logarithms_compile() {
        let src = "x var-x\nc const 1.5\ns add x c\nl ln s\n";
        let s = compile_vm(src).unwrap();
        let v = PointEval::new(&s.tape).eval([0.5, 0.0, 0.0]);
        assert!((v - 2.0f64.ln()).abs() < 1e-15);
        assert!(s.tape.disassemble().contains("ln"), "{}", s.tape.disassemble());
    }

    #[test]
    fn sqrt_of_squares_becomes_a_norm() {
        let src = "x var-x\ny var-y\na square x\nb square y\nc add a b\nd sqrt c\n";
        let s = compile_vm(src).unwrap();
        assert!(s.tape.disassemble().contains("hypot"), "{}", s.tape.disassemble());
    }
}
