//! Tests of the parser: shapes of the trees, errors and their spans, depth and size limits.

use super::*;
use crate::lang::ast::{AddOp, MulOp};
use proptest::prelude::*;

// ------------------------------------------------------------ helpers

/// A compact s-expression of an expression, to check shapes.
fn sx(e: &Expr) -> String {
    let list = |head: String, items: Vec<String>| format!("({head} {})", items.join(" "));
    match &e.kind {
        ExprKind::Num(v) => format!("{v}"),
        ExprKind::Name(n) => n.clone(),
        ExprKind::Vector(v) => format!("[{} {} {}]", sx(&v[0]), sx(&v[1]), sx(&v[2])),
        ExprKind::Vector2(v) => format!("[{} {}]", sx(&v[0]), sx(&v[1])),
        ExprKind::Sum(first, rest) => {
            let mut items = vec![sx(first)];
            for (op, t) in rest {
                items.push(if *op == AddOp::Add { "+" } else { "-" }.into());
                items.push(sx(t));
            }
            list("sum".into(), items)
        }
        ExprKind::Product(first, rest) => {
            let mut items = vec![sx(first)];
            for (op, t) in rest {
                items.push(if *op == MulOp::Mul { "*" } else { "/" }.into());
                items.push(sx(t));
            }
            list("prod".into(), items)
        }
        ExprKind::Neg { count, operand } => list(format!("neg{count}"), vec![sx(operand)]),
        ExprKind::Pow(base, exps) => list(
            "pow".into(),
            std::iter::once(base.as_ref()).chain(exps).map(sx).collect(),
        ),
        ExprKind::Component(base, names) => list(
            "comp".into(),
            std::iter::once(sx(base))
                .chain(names.iter().map(|n| n.name.clone()))
                .collect(),
        ),
        ExprKind::Call { name, args } => list(format!("call {}", name.name), args.iter().map(sx).collect()),
    }
}

/// Parses `src`, which must be valid.
fn ok(src: &str) -> Program {
    match parse(src) {
        Ok(p) => p,
        Err(e) => panic!("{}", e.locate("t.imp", src)),
    }
}

/// The only statement of `src`.
fn one(src: &str) -> Stmt {
    let mut p = ok(src);
    assert_eq!(p.stmts.len(), 1, "{src}");
    p.stmts.remove(0)
}

/// The expression of `surface <e>;`.
fn surf(e: &str) -> Expr {
    match one(&format!("surface {e};")).kind {
        StmtKind::Surface(e) => e,
        other => panic!("{other:?}"),
    }
}

/// The s-expression of `surface <e>;`.
fn sxs(e: &str) -> String {
    sx(&surf(e))
}

/// The error of `src` (which must be invalid), located in `t.imp`.
fn err(src: &str) -> ast_error::Located {
    match parse(src) {
        Ok(p) => panic!("{src:?} parsed: {p:?}"),
        Err(d) => {
            let located = d.locate("t.imp", src);
            ast_error::Located {
                text: located.to_string(),
                line: located.line,
                column: located.column,
                diag: d,
            }
        }
    }
}

mod ast_error {
    /// A diagnostic with its rendering.
    pub struct Located {
        pub text: String,
        pub line: usize,
        pub column: usize,
        pub diag: super::Diagnostic,
    }
}

/// Asserts that `src` fails at `line:col` with `message`, and that the
/// rendering shows `caret_line` (the `  | ...^` line).
fn fails(src: &str, line: usize, col: usize, message: &str, caret_line: &str) {
    let e = err(src);
    assert_eq!((e.line, e.column), (line, col), "{}", e.text);
    assert_eq!(e.diag.message, message, "{}", e.text);
    assert!(
        e.text.starts_with(&format!("t.imp:{line}:{col}: error: {message}")),
        "{}",
        e.text
    );
    assert!(
        e.text.ends_with(&format!("\n{caret_line}")),
        "{}\nwanted\n{caret_line}",
        e.text
    );
}

fn sp(start: usize, end: usize) -> Span {
    Span::new(start, end)
}

/// Sets every span to the default, to compare trees modulo layout.
fn strip(p: &mut Program) {
    for s in &mut p.stmts {
        s.span = Span::default();
        match &mut s.kind {
            StmtKind::Bounds { lo, hi } => {
                strip_expr(lo);
                strip_expr(hi);
            }
            StmtKind::Let { name, value } => {
                name.span = Span::default();
                strip_expr(value);
            }
            StmtKind::Fn { name, params, body } => {
                name.span = Span::default();
                params.iter_mut().for_each(|p| p.span = Span::default());
                strip_expr(body);
            }
            StmtKind::Blobs { name, kernel, blobs } => {
                name.span = Span::default();
                if let Some(k) = kernel {
                    k.span = Span::default();
                }
                for b in blobs {
                    b.span = Span::default();
                    strip_expr(&mut b.center);
                    strip_expr(&mut b.radius);
                    b.strength.iter_mut().for_each(strip_expr);
                }
            }
            StmtKind::Surface(e) | StmtKind::Lipschitz(e) | StmtKind::Background(e) | StmtKind::Seed(e) => {
                strip_expr(e)
            }
            StmtKind::Color { front, back } => {
                strip_expr(front);
                back.iter_mut().for_each(strip_expr);
            }
            StmtKind::Shadows { spread, .. } | StmtKind::Occlusion(spread) => spread.iter_mut().for_each(strip_expr),
            StmtKind::Part {
                name,
                value,
                front,
                back,
                specular,
            } => {
                name.span = Span::default();
                strip_expr(value);
                [front, back, specular].into_iter().flatten().for_each(strip_expr);
            }
            StmtKind::Camera {
                eye,
                target,
                fov,
                up,
                ortho,
            } => {
                for e in [eye, target, fov, up, ortho].into_iter().flatten() {
                    strip_expr(e);
                }
            }
            StmtKind::Light { position, intensity } => {
                strip_expr(position);
                intensity.iter_mut().for_each(strip_expr);
            }
            StmtKind::Param { name, default, range } => {
                name.span = Span::default();
                strip_expr(default);
                if let Some((lo, hi)) = range {
                    strip_expr(lo);
                    strip_expr(hi);
                }
            }
        }
    }
}

fn strip_expr(e: &mut Expr) {
    e.span = Span::default();
    match &mut e.kind {
        ExprKind::Num(_) | ExprKind::Name(_) => {}
        ExprKind::Vector(v) => v.iter_mut().for_each(strip_expr),
        ExprKind::Vector2(v) => v.iter_mut().for_each(strip_expr),
        ExprKind::Sum(first, rest) => {
            strip_expr(first);
            rest.iter_mut().for_each(|(_, t)| strip_expr(t));
        }
        ExprKind::Product(first, rest) => {
            strip_expr(first);
            rest.iter_mut().for_each(|(_, t)| strip_expr(t));
        }
        ExprKind::Neg { operand, .. } => strip_expr(operand),
        ExprKind::Pow(base, exps) => {
            strip_expr(base);
            exps.iter_mut().for_each(strip_expr);
        }
        ExprKind::Component(base, names) => {
            strip_expr(base);
            names.iter_mut().for_each(|n| n.span = Span::default());
        }
        ExprKind::Call { name, args } => {
            name.span = Span::default();
            args.iter_mut().for_each(strip_expr);
        }
    }
}

// --------------------------------------------------------- statements

#[test]
fn empty_and_comment_only_files_have_no_statements() {
    assert!(ok("").stmts.is_empty());
    assert!(ok("  # nothing here\n\n# nor here").stmts.is_empty());
}

#[test]
fn bounds_statement() {
    let s = one("bounds [-2, -2, -2] .. [2, 2, 2];");
    assert_eq!(s.span, sp(0, 33));
    let StmtKind::Bounds { lo, hi } = s.kind else { panic!() };
    assert_eq!(sx(&lo), "[(neg1 2) (neg1 2) (neg1 2)]");
    assert_eq!(lo.span, sp(7, 19));
    assert_eq!(sx(&hi), "[2 2 2]");
    assert_eq!(hi.span, sp(23, 32));
    // `..` right after a name or a number is not a component or a decimal point.
    let StmtKind::Bounds { lo, hi } = one("bounds lo..hi;").kind else {
        panic!()
    };
    assert_eq!((sx(&lo), sx(&hi)), ("lo".into(), "hi".into()));
    let StmtKind::Bounds { lo, hi } = one("bounds -1..1;").kind else {
        panic!()
    };
    assert_eq!((sx(&lo), sx(&hi)), ("(neg1 1)".into(), "1".into()));
}

#[test]
fn let_statement() {
    let s = one("let phi = (1 + sqrt(5)) / 2;");
    assert_eq!(s.span, sp(0, 28));
    let StmtKind::Let { name, value } = s.kind else {
        panic!()
    };
    assert_eq!((name.name.as_str(), name.span), ("phi", sp(4, 7)));
    assert_eq!(sx(&value), "(prod (sum 1 + (call sqrt 5)) / 2)");
    assert_eq!(value.span, sp(10, 27));
}

#[test]
fn fn_statement() {
    let src = "fn ring(q, R, r) = hypot(hypot(q.x, q.z) - R, q.y) - r;";
    let s = one(src);
    assert_eq!(s.span, sp(0, src.len()));
    let StmtKind::Fn { name, params, body } = s.kind else {
        panic!()
    };
    assert_eq!((name.name.as_str(), name.span), ("ring", sp(3, 7)));
    let names: Vec<_> = params.iter().map(|p| (p.name.as_str(), p.span)).collect();
    assert_eq!(names, [("q", sp(8, 9)), ("R", sp(11, 12)), ("r", sp(14, 15))]);
    assert_eq!(
        sx(&body),
        "(sum (call hypot (sum (call hypot (comp q x) (comp q z)) - R) (comp q y)) - r)"
    );
    // No parameters is fine for the grammar.
    let StmtKind::Fn { params, .. } = one("fn two() = 2;").kind else {
        panic!()
    };
    assert!(params.is_empty());
}

#[test]
fn blobs_statement() {
    let src = "blobs cluster {\n  kernel wyvill;\n  blob [0, 0, 0] radius 1.0 strength 2;\n  blob c radius 0.7;  # strength defaults to 1\n}";
    let s = one(src);
    assert_eq!(s.span, sp(0, src.len()));
    let StmtKind::Blobs { name, kernel, blobs } = s.kind else {
        panic!()
    };
    assert_eq!((name.name.as_str(), name.span), ("cluster", sp(6, 13)));
    let kernel = kernel.unwrap();
    assert_eq!((kernel.name.as_str(), kernel.span), ("wyvill", sp(25, 31)));
    assert_eq!(blobs.len(), 2);
    let first = &src[blobs[0].span.start..blobs[0].span.end];
    assert_eq!(first, "blob [0, 0, 0] radius 1.0 strength 2;");
    assert_eq!(sx(&blobs[0].center), "[0 0 0]");
    assert_eq!(sx(&blobs[0].radius), "1");
    assert_eq!(blobs[0].strength.as_ref().map(sx).as_deref(), Some("2"));
    assert_eq!(sx(&blobs[1].center), "c");
    assert_eq!(blobs[1].strength, None);
    // Kernel optional, any order, empty blocks are the compiler's business.
    let StmtKind::Blobs { kernel, blobs, .. } = one("blobs b { blob p radius 1; kernel blinn; }").kind else {
        panic!()
    };
    assert_eq!(kernel.unwrap().name, "blinn");
    assert_eq!(blobs.len(), 1);
    let StmtKind::Blobs { kernel, blobs, .. } = one("blobs b {}").kind else {
        panic!()
    };
    assert!(kernel.is_none() && blobs.is_empty());
}

#[test]
fn surface_lipschitz_color_background_seed_statements() {
    let p = ok("surface x - 1; lipschitz 4.5; color [0.8, 0.6, 0.4]; background [0.1, 0.1, 0.12]; seed 7;");
    let kinds: Vec<String> = p
        .stmts
        .iter()
        .map(|s| match &s.kind {
            StmtKind::Surface(e) => format!("surface {}", sx(e)),
            StmtKind::Lipschitz(e) => format!("lipschitz {}", sx(e)),
            StmtKind::Color { front, back: None } => format!("color {}", sx(front)),
            StmtKind::Color { front, back: Some(b) } => format!("color {} back {}", sx(front), sx(b)),
            StmtKind::Background(e) => format!("background {}", sx(e)),
            StmtKind::Seed(e) => format!("seed {}", sx(e)),
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(
        kinds,
        [
            "surface (sum x - 1)",
            "lipschitz 4.5",
            "color [0.8 0.6 0.4]",
            "background [0.1 0.1 0.12]",
            "seed 7"
        ]
    );
    let spans: Vec<Span> = p.stmts.iter().map(|s| s.span).collect();
    assert_eq!(spans, [sp(0, 14), sp(15, 29), sp(30, 52), sp(53, 81), sp(82, 89)]);
}

#[test]
fn camera_statement_parts_in_any_order() {
    let s = one("camera eye [0, 1.5, 5] target [0, 0, 0] fov 35;");
    let StmtKind::Camera {
        eye,
        target,
        fov,
        up,
        ortho,
    } = s.kind
    else {
        panic!()
    };
    assert!(up.is_none() && ortho.is_none());
    assert_eq!(eye.map(|e| sx(&e)).as_deref(), Some("[0 1.5 5]"));
    assert_eq!(target.map(|e| sx(&e)).as_deref(), Some("[0 0 0]"));
    assert_eq!(fov.map(|e| (sx(&e), e.span)), Some(("35".into(), sp(44, 46))));
    let StmtKind::Camera { eye, target, fov, .. } = one("camera fov 20 eye e;").kind else {
        panic!()
    };
    assert_eq!(eye.map(|e| sx(&e)).as_deref(), Some("e"));
    assert!(target.is_none());
    assert_eq!(fov.map(|e| sx(&e)).as_deref(), Some("20"));
    // `eye`, `target` and `fov` are ordinary names elsewhere.
    let StmtKind::Camera { eye, target, .. } = one("camera target eye eye target;").kind else {
        panic!()
    };
    assert_eq!(eye.map(|e| sx(&e)).as_deref(), Some("target"));
    assert_eq!(target.map(|e| sx(&e)).as_deref(), Some("eye"));
    // `up`, too: a part of `camera`, a name elsewhere.
    let StmtKind::Camera { eye, up, .. } = one("camera up [0, 0, 1] eye up;").kind else {
        panic!()
    };
    assert_eq!(eye.map(|e| sx(&e)).as_deref(), Some("up"));
    assert_eq!(up.map(|e| sx(&e)).as_deref(), Some("[0 0 1]"));
}

#[test]
fn camera_part_twice_is_an_error_at_the_second() {
    fails(
        "camera eye [0, 0, 5] fov 30\n       fov 40;",
        2,
        8,
        "`fov` given twice in `camera`",
        "  |        fov 40;\n  |        ^^^",
    );
}

#[test]
fn camera_without_eye_is_an_error() {
    fails(
        "camera target [0, 0, 0];",
        1,
        1,
        "`camera` needs an `eye` position, e.g. `camera eye [0, 1, 5];`",
        "  | camera target [0, 0, 0];\n  | ^^^^^^",
    );
    fails(
        "camera;",
        1,
        7,
        "expected `eye`, `target`, `fov`, `up` or `ortho`, found `;`",
        "  | camera;\n  |       ^",
    );
}

#[test]
fn light_statement() {
    let s = one("light [4, 6, 5] 0.9;");
    let StmtKind::Light { position, intensity } = s.kind else {
        panic!()
    };
    assert_eq!(sx(&position), "[4 6 5]");
    assert_eq!(intensity.map(|e| (sx(&e), e.span)), Some(("0.9".into(), sp(16, 19))));
    let StmtKind::Light { intensity, .. } = one("light [4, 6, 5];").kind else {
        panic!()
    };
    assert!(intensity.is_none());
    // Two names side by side: position and intensity.
    let StmtKind::Light { position, intensity } = one("light pos k;").kind else {
        panic!()
    };
    assert_eq!(
        (sx(&position), intensity.map(|e| sx(&e))),
        ("pos".into(), Some("k".into()))
    );
    // Documented pitfalls of juxtaposition: a leading `-` subtracts and a
    // parenthesis after a name calls.
    let StmtKind::Light { position, intensity } = one("light [1, 2, 3] -1;").kind else {
        panic!()
    };
    assert_eq!((sx(&position), intensity), ("(sum [1 2 3] - 1)".into(), None));
    let StmtKind::Light { position, intensity } = one("light pos (0.5);").kind else {
        panic!()
    };
    assert_eq!((sx(&position), intensity), ("(call pos 0.5)".into(), None));
}

#[test]
fn statements_keep_source_order_and_may_repeat() {
    let p = ok("light [1,1,1]; let a = 1; light [2,2,2] 0.5; surface a; surface x;");
    assert_eq!(p.stmts.len(), 5);
    assert!(matches!(p.stmts[0].kind, StmtKind::Light { .. }));
    assert!(matches!(p.stmts[4].kind, StmtKind::Surface(_)));
}

#[test]
fn keywords_need_a_word_boundary() {
    // `letter`, `surfaces` and `fnord` are names, not keywords.
    let StmtKind::Let { name, value } = one("let letter = surfaces + fnord;").kind else {
        panic!()
    };
    assert_eq!(name.name, "letter");
    assert_eq!(sx(&value), "(sum surfaces + fnord)");
    fails(
        "letx = 1;",
        1,
        1,
        "expected a statement, found `letx`",
        "  | letx = 1;\n  | ^^^^",
    );
}

#[test]
fn statement_keywords_are_reserved() {
    fails(
        "let surface = 1;",
        1,
        5,
        "expected a name, found keyword `surface`",
        "  | let surface = 1;\n  |     ^^^^^^^",
    );
    fails(
        "fn f(a, blob) = a;",
        1,
        9,
        "expected a name, found keyword `blob`",
        "  | fn f(a, blob) = a;\n  |         ^^^^",
    );
    // Part words are contextual: ordinary names everywhere else.
    let StmtKind::Fn { params, .. } = one("fn ball(q, radius) = length(q) - radius;").kind else {
        panic!()
    };
    assert_eq!(params[1].name, "radius");
    let StmtKind::Blobs { blobs, .. } = one("blobs b { blob radius radius radius strength strength; }").kind else {
        panic!()
    };
    assert_eq!(sx(&blobs[0].center), "radius");
    assert_eq!(sx(&blobs[0].radius), "radius");
    assert_eq!(blobs[0].strength.as_ref().map(sx).as_deref(), Some("strength"));
}

#[test]
fn vertical_tab_and_form_feed_are_whitespace() {
    assert_eq!(sxs("a\x0b-\x0cb"), "(sum a - b)");
    fails(
        "surface x\x0c\n",
        1,
        10,
        "expected `;`, found end of file",
        "  | surface x\x0c\n  |          ^",
    );
}

#[test]
fn comments_and_whitespace_are_free() {
    let src = "# header\nsurface#c\n  x # tail ( [ \n\t+\r\n1 ;# end";
    let s = one(src);
    let StmtKind::Surface(e) = s.kind else { panic!() };
    assert_eq!(sx(&e), "(sum x + 1)");
    assert_eq!(&src[s.span.start..s.span.end], "surface#c\n  x # tail ( [ \n\t+\r\n1 ;");
}

#[test]
fn expression_spans_exclude_trailing_layout() {
    let src = "surface x + 1  # c ( \n ;\nlight p  # q\n 2 # r\n;";
    let p = ok(src);
    let StmtKind::Surface(e) = &p.stmts[0].kind else {
        panic!()
    };
    assert_eq!(&src[e.span.start..e.span.end], "x + 1");
    let StmtKind::Light { position, intensity } = &p.stmts[1].kind else {
        panic!()
    };
    assert_eq!(&src[position.span.start..position.span.end], "p");
    let i = intensity.as_ref().unwrap();
    assert_eq!(&src[i.span.start..i.span.end], "2");
    check_spans(src, &p);
}

// -------------------------------------------------------- expressions

#[test]
fn number_literals() {
    for (text, value) in [
        ("1", 1.0),
        ("1.5", 1.5),
        (".5", 0.5),
        ("2e-3", 2e-3),
        ("2E+3", 2e3),
        ("1.25e2", 125.0),
        ("007", 7.0),
    ] {
        let e = surf(text);
        assert_eq!(e.kind, ExprKind::Num(value), "{text}");
        assert_eq!(e.span, sp(8, 8 + text.len()));
    }
}

#[test]
fn too_large_number_is_an_error() {
    fails(
        "surface 1e999;",
        1,
        9,
        "number `1e999` is too large",
        "  | surface 1e999;\n  |         ^^^^^",
    );
    assert_eq!(surf("1e-999").kind, ExprKind::Num(0.0));
}

#[test]
fn names() {
    for n in ["x", "p", "pi", "tau", "_a1", "Radius_2", "eye", "kernels"] {
        let e = surf(n);
        assert_eq!((e.kind, e.span), (ExprKind::Name(n.into()), sp(8, 8 + n.len())));
    }
}

#[test]
fn vector_literal() {
    let e = surf("[1, x, -2]");
    assert_eq!(sx(&e), "[1 x (neg1 2)]");
    assert_eq!(e.span, sp(8, 18));
    let ExprKind::Vector(v) = &e.kind else { panic!() };
    assert_eq!(v[2].span, sp(15, 17));
    assert_eq!(sxs("[[1,2,3],p,[0,0,0]]"), "[[1 2 3] p [0 0 0]]");
}

#[test]
fn vector_needs_two_or_three_components() {
    fails(
        "surface [1];",
        1,
        9,
        "a vector has 2 or 3 components, this one has 1",
        "  | surface [1];\n  |         ^^^",
    );
    fails(
        "surface [1, 2, 3, 4];",
        1,
        9,
        "a vector has 2 or 3 components, this one has 4",
        "  | surface [1, 2, 3, 4];\n  |         ^^^^^^^^^^^^",
    );
    fails(
        "surface [];",
        1,
        10,
        "expected an expression, found `]`",
        "  | surface [];\n  |          ^",
    );
}

#[test]
fn found_tokens_are_shown_as_typed_but_control_characters() {
    for (src, found) in [
        ("surface \"x\";", "found `\"`"),
        ("surface \\;", "found `\\`"),
        ("surface '1;", "found `'`"),
        ("surface \u{7};", "found `\\u{7}`"),
    ] {
        let e = err(src).diag.message;
        assert!(e.ends_with(found), "{src:?}: {e}");
    }
}

#[test]
fn calls() {
    let e = surf("max(a, b, 1)");
    assert_eq!(sx(&e), "(call max a b 1)");
    assert_eq!(e.span, sp(8, 20));
    let ExprKind::Call { name, args } = &e.kind else {
        panic!()
    };
    assert_eq!((name.name.as_str(), name.span), ("max", sp(8, 11)));
    assert_eq!(args[2].span, sp(18, 19));
    assert_eq!(sxs("noise()"), "(call noise )");
    assert_eq!(sxs("sin (x)"), "(call sin x)");
    assert_eq!(sxs("f(g(h(x)))"), "(call f (call g (call h x)))");
}

#[test]
fn components() {
    let e = surf("p.x");
    assert_eq!(sx(&e), "(comp p x)");
    assert_eq!(e.span, sp(8, 11));
    let ExprKind::Component(_, names) = &e.kind else {
        panic!()
    };
    assert_eq!(names[0].span, sp(10, 11));
    // Chained components stay flat (a type error for the compiler).
    assert_eq!(sxs("v.x.y.z"), "(comp v x y z)");
    assert_eq!(sxs("f(p).z"), "(comp (call f p) z)");
    assert_eq!(sxs("[1,2,3].y"), "(comp [1 2 3] y)");
    assert_eq!(sxs("(p + q).x"), "(comp (sum p + q) x)");
    assert_eq!(sxs("p .y"), "(comp p y)");
    assert_eq!(sxs("p.zxy.x"), "(comp p zxy x)");
    assert_eq!(sxs("p.xz.y"), "(comp p xz y)");
    assert_eq!(sxs("[1, x]"), "[1 x]");
}

#[test]
fn only_x_y_z_are_components() {
    fails(
        "surface v.w;",
        1,
        10,
        "expected `.x`, `.y`, `.z` or two or three of them (`.xz`, `.zxy`), found `.w`",
        "  | surface v.w;\n  |          ^^",
    );
    fails(
        "surface p.xyzx;",
        1,
        10,
        "expected `.x`, `.y`, `.z` or two or three of them (`.xz`, `.zxy`), found `.xyzx`",
        "  | surface p.xyzx;\n  |          ^^^^^",
    );
    fails(
        "surface 1 .5;",
        1,
        11,
        "expected `;`, found `.5`",
        "  | surface 1 .5;\n  |           ^^",
    );
}

#[test]
fn parentheses_are_kept_in_the_span_only() {
    let e = surf("(x)");
    assert_eq!((e.kind, e.span), (ExprKind::Name("x".into()), sp(8, 11)));
    let e = surf("((a + b)) * c");
    assert_eq!(sx(&e), "(prod (sum a + b) * c)");
    assert_eq!(e.span, sp(8, 21));
    let ExprKind::Product(first, _) = &e.kind else { panic!() };
    assert_eq!(first.span, sp(8, 17));
}

#[test]
fn sum_and_product_chains_are_flat_and_left_to_right() {
    let e = surf("a - b - c + d");
    assert_eq!(sx(&e), "(sum a - b - c + d)");
    assert_eq!(e.span, sp(8, 21));
    assert_eq!(sxs("a / b * c / d"), "(prod a / b * c / d)");
    assert_eq!(sxs("1 + 2 * 3 - 4 / 5"), "(sum 1 + (prod 2 * 3) - (prod 4 / 5))");
    assert_eq!(sxs("(1 + 2) * 3"), "(prod (sum 1 + 2) * 3)");
}

#[test]
fn unary_minus_binds_tighter_than_products_and_looser_than_powers() {
    assert_eq!(sxs("-x^2"), "(neg1 (pow x 2))");
    assert_eq!(sxs("-a * b"), "(prod (neg1 a) * b)");
    assert_eq!(sxs("a * -b"), "(prod a * (neg1 b))");
    assert_eq!(sxs("a - -b"), "(sum a - (neg1 b))");
    assert_eq!(sxs("--x"), "(neg2 x)");
    assert_eq!(sxs("- - -p.x"), "(neg3 (comp p x))");
    assert_eq!(sxs("-p.x ^ 2"), "(neg1 (pow (comp p x) 2))");
    let e = surf("- -x");
    assert_eq!(e.span, sp(8, 12));
}

#[test]
fn power_is_right_associative_and_flat() {
    let e = surf("2^3^2");
    assert_eq!(sx(&e), "(pow 2 3 2)");
    assert_eq!(e.span, sp(8, 13));
    assert_eq!(sxs("x^2 * y^3"), "(prod (pow x 2) * (pow y 3))");
    assert_eq!(sxs("p.x^2"), "(pow (comp p x) 2)");
    assert_eq!(sxs("(x^2)^3"), "(pow (pow x 2) 3)");
    // An exponent may carry its own minus signs: 2^(-(3))^2.
    assert_eq!(sxs("2^-3^2"), "(pow 2 (neg1 3) 2)");
    assert_eq!(sxs("x^--2"), "(pow x (neg2 2))");
    let ExprKind::Pow(_, exps) = surf("x ^ -2").kind else {
        panic!()
    };
    assert_eq!(exps[0].span, sp(12, 14));
}

#[test]
fn operators_are_found_across_comments() {
    assert_eq!(sxs("a # + * / ^ \n - b # -\n * c"), "(sum a - (prod b * c))");
    assert_eq!(sxs("a#\n^#^\n2"), "(pow a 2)");
}

#[test]
fn mixed_precedence() {
    assert_eq!(
        sxs("4*(phi^2*x^2 - y^2) - (1 + 2*phi)*(x^2 + y^2 - 1)^2"),
        "(sum (prod 4 * (sum (prod (pow phi 2) * (pow x 2)) - (pow y 2))) - (prod (sum 1 + (prod 2 * phi)) * (pow (sum (pow x 2) + (pow y 2) - 1) 2)))"
    );
    assert_eq!(
        sxs("-1 + -2 * -3 ^ -4"),
        "(sum (neg1 1) + (prod (neg1 2) * (neg1 (pow 3 (neg1 4)))))"
    );
}

// ------------------------------------------------------------- errors

#[test]
fn missing_semicolon_at_end_of_file() {
    fails(
        "surface x",
        1,
        10,
        "expected `;`, found end of file",
        "  | surface x\n  |          ^",
    );
    // Trailing comments and blank lines: still just after the `x`.
    fails(
        "surface x # no semicolon\n\n  \n",
        1,
        10,
        "expected `;`, found end of file",
        "  | surface x # no semicolon\n  |          ^",
    );
}

#[test]
fn missing_semicolon_before_the_next_line() {
    fails(
        "let a = 1;\nsurface sphere(p, 1)\nlight [1, 2, 3];\n",
        2,
        21,
        "expected `;`, found keyword `light`",
        "  | surface sphere(p, 1)\n  |                     ^",
    );
}

#[test]
fn missing_semicolon_before_the_end_of_a_block() {
    fails(
        "blobs b { blob [0, 0, 0] radius 1 strength 2 }\nsurface b(p) - 0.5;",
        1,
        45,
        "expected `;`, found `}`",
        "  | blobs b { blob [0, 0, 0] radius 1 strength 2 }\n  |                                             ^",
    );
}

#[test]
fn junk_after_an_expression_on_the_same_line() {
    fails(
        "surface x y;",
        1,
        11,
        "expected `;`, found `y`",
        "  | surface x y;\n  |           ^",
    );
    fails(
        "surface x $ 1;",
        1,
        11,
        "expected `;`, found `$`",
        "  | surface x $ 1;\n  |           ^",
    );
    fails(
        "surface 2 é;",
        1,
        11,
        "expected `;`, found `é`",
        "  | surface 2 é;\n  |           ^",
    );
}

#[test]
fn missing_expression() {
    fails(
        "surface ;",
        1,
        9,
        "expected an expression, found `;`",
        "  | surface ;\n  |         ^",
    );
    fails(
        "let a = 1 +\n  * 2;",
        2,
        3,
        "expected an expression, found `*`",
        "  |   * 2;\n  |   ^",
    );
    fails(
        "surface 2^;",
        1,
        11,
        "expected an expression, found `;`",
        "  | surface 2^;\n  |           ^",
    );
}

#[test]
fn unclosed_brackets() {
    fails(
        "surface sin(x;",
        1,
        14,
        "expected `,` or `)`, found `;`",
        "  | surface sin(x;\n  |              ^",
    );
    fails(
        "surface (x + 1;",
        1,
        15,
        "expected `)`, found `;`",
        "  | surface (x + 1;\n  |               ^",
    );
    fails(
        "bounds [1, 2, 3 .. [4, 5, 6];",
        1,
        17,
        "expected `,` or `]`, found `.`",
        "  | bounds [1, 2, 3 .. [4, 5, 6];\n  |                 ^",
    );
    fails(
        "surface f(x\n",
        1,
        12,
        "expected `,` or `)`, found end of file",
        "  | surface f(x\n  |            ^",
    );
}

#[test]
fn unknown_statement() {
    fails(
        "surface x;\n  render now;",
        2,
        3,
        "expected a statement, found `render`",
        "  |   render now;\n  |   ^^^^^^",
    );
    fails(
        "surface x; )",
        1,
        12,
        "expected a statement, found `)`",
        "  | surface x; )\n  |            ^",
    );
    fails("42;", 1, 1, "expected a statement, found `42`", "  | 42;\n  | ^^");
}

#[test]
fn statement_punctuation_errors() {
    fails("let a 1;", 1, 7, "expected `=`, found `1`", "  | let a 1;\n  |       ^");
    fails(
        "let 1 = 2;",
        1,
        5,
        "expected a name, found `1`",
        "  | let 1 = 2;\n  |     ^",
    );
    fails(
        "fn f(a b) = a;",
        1,
        8,
        "expected `,` or `)`, found `b`",
        "  | fn f(a b) = a;\n  |        ^",
    );
    fails(
        "fn f = 1;",
        1,
        6,
        "expected `(`, found `=`",
        "  | fn f = 1;\n  |      ^",
    );
    fails(
        "bounds [0,0,0] [1,1,1];",
        1,
        16,
        "expected `..`, found `[`",
        "  | bounds [0,0,0] [1,1,1];\n  |                ^",
    );
}

#[test]
fn blobs_block_errors() {
    fails(
        "blobs b\n  blob [0,0,0] radius 1;\n}",
        2,
        3,
        "expected `{`, found keyword `blob`",
        "  |   blob [0,0,0] radius 1;\n  |   ^^^^",
    );
    fails(
        "blobs b {\n  blob [0,0,0] 1;\n}",
        2,
        16,
        "expected `radius`, found `1`",
        "  |   blob [0,0,0] 1;\n  |                ^",
    );
    fails(
        "blobs b {\n  blob [0,0,0] radius 1;\n",
        2,
        25,
        "expected `kernel`, `blob` or `}`, found end of file",
        "  |   blob [0,0,0] radius 1;\n  |                         ^",
    );
    fails(
        "blobs b {\n  sphere [0,0,0] radius 1;\n}",
        2,
        3,
        "expected `kernel`, `blob` or `}`, found `sphere`",
        "  |   sphere [0,0,0] radius 1;\n  |   ^^^^^^",
    );
    fails(
        "blobs b { kernel blinn;\n  kernel wyvill; }",
        2,
        3,
        "second `kernel` line in `blobs b`",
        "  |   kernel wyvill; }\n  |   ^^^^^^^^^^^^^^",
    );
}

// ------------------------------------------------------------ nesting

/// `n` nested parentheses around `x`.
fn nested(n: usize) -> String {
    format!("surface {}x{};", "(".repeat(n), ")".repeat(n))
}

#[test]
fn nesting_up_to_the_limit_is_accepted() {
    let e = surf(&nested(ast::MAX_NESTING)[8..8 + 2 * ast::MAX_NESTING + 1]);
    assert_eq!(e.kind, ExprKind::Name("x".into()));
    // Calls, vectors and parentheses all count, mixed.
    let mut s = String::new();
    for i in 0..ast::MAX_NESTING {
        s.push_str(["f(", "[0, 0, ", "("][i % 3]);
    }
    s.push('x');
    for i in (0..ast::MAX_NESTING).rev() {
        s.push_str([")", "]", ")"][i % 3]);
    }
    assert!(parse(&format!("surface {s};")).is_ok());
}

#[test]
fn nesting_beyond_the_limit_is_an_error_at_the_culprit() {
    let src = nested(ast::MAX_NESTING + 1);
    let e = err(&src);
    assert_eq!(e.diag.message, "nesting deeper than 256 brackets");
    assert_eq!(e.diag.span, sp(8 + 256, 8 + 257));
    assert_eq!((e.line, e.column), (1, 8 + 257));
    let src = format!("surface f({}1{});", "[".repeat(256), "]".repeat(256));
    assert_eq!(err(&src).diag.span.start, 8 + 2 + 255);
}

#[test]
fn brackets_in_comments_do_not_count() {
    let src = format!("# {}\nsurface x;", "(".repeat(10_000));
    assert!(parse(&src).is_ok());
}

#[test]
fn hundred_thousand_nested_parentheses_give_an_error() {
    for open in ["(", "[", "f("] {
        let src = format!("surface {}x{};", open.repeat(100_000), ")".repeat(100_000));
        let e = err(&src);
        assert_eq!(e.diag.message, "nesting deeper than 256 brackets");
        assert!(e.text.contains("^"), "{}", e.text);
        // Unclosed ones too.
        assert!(parse(&open.repeat(100_000)).is_err());
    }
}

// --------------------------------------------------------- big inputs

/// About 4.5 s with the project's `[profile.test] opt-level = 2` on a
/// busy 2-core machine, 1.6 GB peak... see the report for numbers; at
/// opt-level 0 pest alone takes about 35 s.
#[test]
fn ten_megabytes_of_sums_parse_flat() {
    let terms = 5_000_000;
    let mut src = String::with_capacity(2 * terms + 16);
    src.push_str("surface ");
    for _ in 0..terms {
        src.push_str("1+");
    }
    src.push_str("1;");
    assert!(src.len() > 10_000_000);
    let start = std::time::Instant::now();
    let p = ok(&src);
    eprintln!("10 MB sum parsed in {:?}", start.elapsed());
    let StmtKind::Surface(e) = &p.stmts[0].kind else {
        panic!()
    };
    let ExprKind::Sum(_, rest) = &e.kind else { panic!() };
    assert_eq!(rest.len(), terms);
    assert_eq!(e.span, sp(8, src.len() - 1));
}

#[test]
fn long_flat_chains_of_every_operator() {
    let n = 200_000;
    let cases = [
        (format!("x{}", "*x".repeat(n)), "prod"),
        (format!("{}x", "-".repeat(n)), "neg"),
        (format!("x{}", "^2".repeat(n)), "pow"),
        (format!("p{}", ".x".repeat(n)), "comp"),
        (format!("x{}", "-x".repeat(n)), "sum"),
    ];
    for (e, what) in cases {
        let e = surf(&e);
        let len = match &e.kind {
            ExprKind::Product(_, rest) => rest.len(),
            ExprKind::Neg { count, .. } => *count,
            ExprKind::Pow(_, exps) => exps.len(),
            ExprKind::Component(_, names) => names.len(),
            ExprKind::Sum(_, rest) => rest.len(),
            _ => 0,
        };
        assert_eq!(len, n, "{what}");
    }
    let mut many = String::new();
    for i in 0..50_000 {
        many.push_str(&format!("let a{i} = [{i}, -{i}, {i}.5];\n"));
    }
    assert_eq!(ok(&many).stmts.len(), 50_000);
}

#[test]
fn long_broken_input_fails_cleanly() {
    let mut src = "surface ".to_string() + &"1+".repeat(1_000_000);
    src.push(';');
    let e = err(&src);
    assert_eq!(e.diag.message, "expected an expression, found `;`");
    assert_eq!(e.diag.span.start, src.len() - 1);
    assert!(e.text.contains("  | ...1+1+1+"), "{}", e.text);
    assert!(
        e.text
            .ends_with("1+1+;\n  |                                                                ^"),
        "{}",
        e.text
    );
}

// ----------------------------------------------------------- examples

#[test]
fn every_example_file_parses() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "imp") {
            let src = std::fs::read_to_string(&path).unwrap();
            if let Err(e) = parse(&src) {
                panic!("{}", e.locate(&path.display().to_string(), &src));
            }
            count += 1;
        }
    }
    assert!(count >= 10, "only {count} examples in {}", dir.display());
}

// ---------------------------------------------------------- proptests

/// An expression as tokens, from a small random grammar.
fn expr_tokens() -> impl Strategy<Value = Vec<String>> {
    let leaf = prop_oneof![
        (0u32..1000).prop_map(|n| vec![n.to_string()]),
        prop::sample::select(vec![".5", "1.25", "2e-3", "3E+2"]).prop_map(|s| vec![s.to_string()]),
        prop::sample::select(vec!["x", "y", "z", "p", "pi", "tau", "radius", "eye", "q_1"])
            .prop_map(|s| vec![s.to_string()]),
    ];
    leaf.prop_recursive(5, 48, 4, |inner| {
        let ops = prop::sample::select(vec!["+", "-", "*", "/", "^"]);
        prop_oneof![
            (inner.clone(), ops, inner.clone()).prop_map(|(a, op, b)| {
                let mut v = a;
                v.push(op.to_string());
                v.extend(b);
                v
            }),
            inner.clone().prop_map(|a| {
                let mut v = vec!["-".to_string()];
                v.extend(a);
                v
            }),
            (
                inner.clone(),
                prop::sample::select(vec![None, Some(".x"), Some(".y"), Some(".z")])
            )
                .prop_map(|(a, c)| {
                    let mut v = vec!["(".to_string()];
                    v.extend(a);
                    v.push(")".into());
                    v.extend(c.map(String::from));
                    v
                }),
            (
                prop::sample::select(vec!["f", "max", "noise"]),
                prop::collection::vec(inner.clone(), 0..4)
            )
                .prop_map(|(f, args)| {
                    let mut v = vec![f.to_string(), "(".into()];
                    for (i, a) in args.into_iter().enumerate() {
                        if i > 0 {
                            v.push(",".into());
                        }
                        v.extend(a);
                    }
                    v.push(")".into());
                    v
                }),
            (inner.clone(), inner.clone(), inner).prop_map(|(a, b, c)| {
                let mut v = vec!["[".to_string()];
                v.extend(a);
                v.push(",".into());
                v.extend(b);
                v.push(",".into());
                v.extend(c);
                v.push("]".into());
                v
            }),
        ]
    })
}

/// A program as tokens: one of each statement form around random expressions.
fn program_tokens() -> impl Strategy<Value = Vec<String>> {
    (expr_tokens(), expr_tokens(), expr_tokens()).prop_map(|(a, b, c)| {
        let mut v: Vec<String> = Vec::new();
        let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
        push("bounds [ -1 , -1 , -1 ] .. [ 1 , 1 , 1 ] ;");
        push("let k =");
        v.extend(a.clone());
        let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
        push("; fn f ( q , r ) =");
        v.extend(b.clone());
        let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
        push("; blobs b { kernel blinn ; blob [ 0 , 0 , 0 ] radius 1 strength 2 ; blob p radius");
        v.extend(c.clone());
        let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
        push("; } surface");
        v.extend(a);
        let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
        push("; camera fov 30 eye");
        v.extend(b);
        let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
        push("; light [ 1 , 2 , 3 ] 0.5 ; light");
        v.extend(c);
        let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
        push("; lipschitz 3 ; color [ 1 , 0 , 0 ] ; background [ 0 , 0 , 0 ] ; seed 7 ;");
        v
    })
}

/// Whitespace and comments that may stand between two tokens.
fn separator() -> impl Strategy<Value = String> {
    prop::sample::select(vec![
        " ",
        "  ",
        "\n",
        "\t",
        "\r\n",
        " # comment ( [ ^ - \n",
        "#\n",
        "\n\n  # x\n  ",
        "# ##\n\t",
    ])
    .prop_map(String::from)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn layout_does_not_change_the_tree(
        tokens in program_tokens(),
        seps in prop::collection::vec(separator(), 400),
    ) {
        let plain = tokens.join(" ");
        let mut spaced = String::new();
        for (i, t) in tokens.iter().enumerate() {
            spaced.push_str(&seps[i % seps.len()]);
            spaced.push_str(t);
        }
        spaced.push_str(&seps[tokens.len() % seps.len()]);
        let mut a = parse(&plain).map_err(|e| e.locate("plain", &plain).to_string()).unwrap();
        let mut b = parse(&spaced).map_err(|e| e.locate("spaced", &spaced).to_string()).unwrap();
        check_spans(&plain, &a);
        check_spans(&spaced, &b);
        strip(&mut a);
        strip(&mut b);
        prop_assert_eq!(a, b);
    }

    #[test]
    fn random_token_soup_never_panics(
        parts in prop::collection::vec(
            prop::sample::select(vec![
                "surface", "let", "fn", "blobs", "blob", "kernel", "radius", "strength",
                "camera", "eye", "target", "fov", "light", "color", "background", "seed",
                "bounds", "lipschitz", "x", "p", "f", "1", ".5", "2e-3", "1e", "(", ")",
                "[", "]", "{", "}", ",", ";", "..", ".", ".x", "+", "-", "*", "/", "^", "=",
                "#", "\n", " ", "é", "\u{0}", "$",
            ]),
            0..60,
        ),
    ) {
        let src: String = parts.concat();
        check_no_panic(&src);
    }

    #[test]
    fn arbitrary_text_never_panics(src in "\\PC{0,200}") {
        check_no_panic(&src);
    }

    #[test]
    fn mutated_programs_never_panic(
        tokens in program_tokens(),
        cuts in prop::collection::vec((any::<prop::sample::Index>(), 0u8..4, any::<char>()), 1..6),
    ) {
        let mut src = tokens.join(" ");
        for (at, how, c) in cuts {
            let mut i = at.index(src.len() + 1);
            while !src.is_char_boundary(i) {
                i -= 1;
            }
            match how {
                0 => { src.insert(i, c); }
                1 => { if i < src.len() { src.remove(i); } }
                2 => src.truncate(i),
                _ => { src.insert_str(i, "(["); }
            }
        }
        check_no_panic(&src);
    }
}

/// Checks that every span of the tree covers exactly its construct:
/// names and numbers spell themselves, nothing starts or ends with
/// layout, children lie inside their parents.
fn check_spans(src: &str, p: &Program) {
    fn text(src: &str, span: Span) -> &str {
        let t = &src[span.start..span.end];
        assert!(!t.is_empty(), "empty span {span:?}");
        assert_eq!(t, t.trim(), "layout at the edge of {span:?}");
        assert!(!t.ends_with('#'), "{t:?}");
        t
    }
    fn expr(src: &str, e: &Expr, parent: Span) {
        assert!(
            parent.start <= e.span.start && e.span.end <= parent.end,
            "{e:?} outside {parent:?}"
        );
        let t = text(src, e.span);
        let ident = |i: &Ident| assert_eq!(text(src, i.span), i.name);
        match &e.kind {
            // A parenthesised operand spans its parentheses.
            ExprKind::Num(_) | ExprKind::Name(_) if t.starts_with('(') => {
                assert!(t.ends_with(')'), "{t}")
            }
            ExprKind::Num(v) => assert_eq!(t.parse::<f64>().ok(), Some(*v), "{t}"),
            ExprKind::Name(n) => assert_eq!(t, n),
            ExprKind::Vector(v) => v.iter().for_each(|c| expr(src, c, e.span)),
            ExprKind::Vector2(v) => v.iter().for_each(|c| expr(src, c, e.span)),
            ExprKind::Sum(first, rest) => {
                expr(src, first, e.span);
                rest.iter().for_each(|(_, t)| expr(src, t, e.span));
            }
            ExprKind::Product(first, rest) => {
                expr(src, first, e.span);
                rest.iter().for_each(|(_, t)| expr(src, t, e.span));
            }
            ExprKind::Neg { operand, .. } => expr(src, operand, e.span),
            ExprKind::Pow(base, exps) => {
                expr(src, base, e.span);
                exps.iter().for_each(|x| expr(src, x, e.span));
            }
            ExprKind::Component(base, names) => {
                expr(src, base, e.span);
                names.iter().for_each(ident);
            }
            ExprKind::Call { name, args } => {
                ident(name);
                args.iter().for_each(|a| expr(src, a, e.span));
            }
        }
    }
    for s in &p.stmts {
        let t = text(src, s.span);
        assert!(t.ends_with(';') || t.ends_with('}'), "{t}");
        let mut exprs: Vec<&Expr> = Vec::new();
        match &s.kind {
            StmtKind::Bounds { lo, hi } => exprs.extend([lo, hi]),
            StmtKind::Let { name, value } => {
                assert_eq!(text(src, name.span), name.name);
                exprs.push(value);
            }
            StmtKind::Fn { name, params, body } => {
                assert_eq!(text(src, name.span), name.name);
                params.iter().for_each(|p| assert_eq!(text(src, p.span), p.name));
                exprs.push(body);
            }
            StmtKind::Blobs { blobs, .. } => {
                for b in blobs {
                    assert!(text(src, b.span).starts_with("blob"));
                    exprs.extend([&b.center, &b.radius]);
                    exprs.extend(b.strength.as_ref());
                }
            }
            StmtKind::Surface(e) | StmtKind::Lipschitz(e) | StmtKind::Background(e) | StmtKind::Seed(e) => {
                exprs.push(e)
            }
            StmtKind::Color { front, back } => exprs.extend(std::iter::once(front).chain(back.as_ref())),
            StmtKind::Shadows { spread, .. } | StmtKind::Occlusion(spread) => exprs.extend(spread.as_ref()),
            StmtKind::Part {
                name,
                value,
                front,
                back,
                specular,
            } => {
                assert_eq!(text(src, name.span), name.name);
                exprs.push(value);
                exprs.extend([front, back, specular].into_iter().flatten());
            }
            StmtKind::Camera {
                eye,
                target,
                fov,
                up,
                ortho,
            } => exprs.extend([eye, target, fov, up, ortho].into_iter().flatten()),
            StmtKind::Light { position, intensity } => {
                exprs.push(position);
                exprs.extend(intensity.as_ref());
            }
            StmtKind::Param { name, default, range } => {
                assert_eq!(text(src, name.span), name.name);
                exprs.push(default);
                exprs.extend(range.iter().flat_map(|(lo, hi)| [lo, hi]));
            }
        }
        exprs.into_iter().for_each(|e| expr(src, e, s.span));
    }
}

/// Parses and renders any error, which must point inside the source.
fn check_no_panic(src: &str) {
    if let Err(d) = parse(src) {
        assert!(d.span.start <= d.span.end && d.span.end <= src.len(), "{d:?}");
        assert!(!d.message.contains("internal"), "{src:?}: {d:?}");
        let _ = d.locate("t.imp", src).to_string();
    }
}
