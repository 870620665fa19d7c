//! Compiler tests: one per construct and one per error.

use super::*;
use crate::eval::{GradEval, PointEval};

fn f(src: &str, p: [f64; 3]) -> f64 {
    let s = compile_source(src).unwrap_or_else(|e| panic!("{src}: {}", e.locate("t.imp", src)));
    PointEval::new(&s.tape).eval(p)
}

/// The rendered error of a source that must not compile.
fn err(src: &str) -> String {
    match compile_source(src) {
        Ok(_) => panic!("compiled but should not: {src}"),
        Err(e) => e.locate("t.imp", src).to_string(),
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

#[test]
fn let_values_scalar_and_vector() {
    assert!(close(
        f(
            "let r = 2; let c = [1, 0, 0]; surface length(p - c) - r;",
            [1.0, 3.0, 0.0]
        ),
        1.0
    ));
}

#[test]
fn user_functions_inline_with_vector_and_scalar_parameters() {
    let src = "fn ring(q, R, r) = hypot(hypot(q.x, q.z) - R, q.y) - r;\nsurface ring(p, 1, 0.25);";
    assert!(close(f(src, [1.0, 0.25, 0.0]), 0.0));
}

#[test]
fn functions_see_earlier_lets() {
    assert!(close(
        f("let k = 3; fn g(a) = a * k; surface g(x);", [2.0, 0.0, 0.0]),
        6.0
    ));
}

#[test]
fn blob_sets_sum_their_kernels() {
    let src =
        "blobs b { kernel metaball; blob [0, 0, 0] radius 1; blob [3, 0, 0] radius 1 strength 2; }\nsurface b(p);";
    assert!(close(f(src, [0.0; 3]), 1.0));
    assert!(close(f(src, [3.0, 0.0, 0.0]), 2.0));
}

#[test]
fn components_and_vector_arithmetic() {
    let src = "let v = 2 * [x, y, z] / 4 + [1, 1, 1] - p; surface v.x + v.y * 10 + v.z * 100;";
    // v = p/2 + 1 - p = 1 - p/2
    let p = [2.0, 4.0, 6.0];
    assert!(close(f(src, p), -10.0 - 200.0));
}

#[test]
fn precedence_and_powers() {
    assert!(close(f("surface -x^2;", [3.0, 0.0, 0.0]), -9.0));
    assert!(close(f("surface 2^3^2 + x;", [0.0; 3]), 512.0));
    assert!(close(f("surface 1 - 2 - 3 + x * 2 / 4;", [2.0, 0.0, 0.0]), -3.0));
    assert!(close(f("surface x^0 + y^1 + z^5;", [9.0, 2.0, 2.0]), 1.0 + 2.0 + 32.0));
}

#[test]
fn builtins_follow_the_contract() {
    let p = [0.3, -0.7, 1.1];
    let cases: &[(&str, f64)] = &[
        ("abs(y)", 0.7),
        ("sqrt(z)", 1.1f64.sqrt()),
        ("exp(x)", 0.3f64.exp()),
        ("sin(x) + cos(y)", 0.3f64.sin() + 0.7f64.cos()),
        ("min(x, y, z)", -0.7),
        ("max(x, y, z)", 1.1),
        ("clamp(z, 0, 1)", 1.0),
        ("mix(x, z, 0.5)", 0.7),
        ("hypot(x, y)", 0.3f64.hypot(0.7)),
        ("dot(p, [1, 2, 3])", 0.3 - 1.4 + 3.3),
        ("cross(p, [0, 0, 1]).x", -0.7),
        ("length(p)", (0.09f64 + 0.49 + 1.21).sqrt()),
        ("rotate_z([1, 0, 0], 90).y", 1.0),
        ("rotate_x([0, 1, 0], 90).z", 1.0),
        ("rotate_y([0, 0, 1], 90).x", 1.0),
        ("sphere(p, 1)", (0.09f64 + 0.49 + 1.21).sqrt() - 1.0),
        ("box([2, 0, 0], [1, 1, 1])", 1.0),
        ("box([0, 0, 0], [1, 2, 3])", -1.0),
        ("torus([1, 0, 0], 1, 0.25)", -0.25),
        ("smin(0, 0, 1)", -0.25),
        ("smax(0, 0, 1)", 0.25),
        ("smin(x, 5, 1)", 0.3),
        ("wyvill([0, 0, 0], 2)", 1.0),
        ("metaball([1, 0, 0], 2)", 1.5 * 0.25),
        ("blinn([1, 0, 0], 2)", (-1.0f64).exp()),
        ("pi + tau", 3.0 * std::f64::consts::PI),
        ("abs([x, y, z]).y", 0.7),
        ("p.zxy.x + 10 * p.zxy.z", 1.1 - 7.0),
        ("length(p.xxz - [0.3, 0.3, 1.1])", 0.0),
        (
            "tan(x) + asin(x) + acos(x) + atan(y)",
            0.3f64.tan() + 0.3f64.asin() + 0.3f64.acos() + (-0.7f64).atan(),
        ),
        ("log(z)", 1.1f64.ln()),
        ("pow(z, 1.7)", 1.1f64.powf(1.7)),
        ("floor(y) + 10 * ceil(y) + 100 * round(-2.5)", -1.0 - 300.0),
        ("fract(y)", 0.3),
        ("mod(y, 0.5)", 0.3),
        ("mod(x, -0.2)", -0.1),
        ("sign(y) + 10 * sign(0)", -1.0),
        ("step(0.3, x) + 10 * step(0.31, x)", 1.0),
        ("smoothstep(0, 1, 0.25)", 0.15625),
        ("smoothstep(0, 1, z)", 1.0),
        ("normalize([3, 0, 4]).z", 0.8),
        ("rotate([1, 0, 0], [0, 0, 2], 90).y", 1.0),
        ("rotate([1, 0, 0], [1, 1, 1], 120).y", 1.0),
        ("cylinder([0, 0, 0], 0.5, 1)", -0.5),
        ("cylinder([0, 3, 0], 0.5, 1)", 2.0),
        ("cylinder([3.5, 5, 0], 0.5, 1)", 5.0),
        ("capsule([0, 2, 0], [0, 0, 0], [0, 1, 0], 0.5)", 0.5),
        ("capsule([3, 0.5, 4], [0, 0, 0], [0, 1, 0], 0.5)", 4.5),
        ("plane([1, 2, 3], [0, 0, -2], 1)", -2.0),
        ("round_box([2, 0, 0], [1, 1, 1], 0.25)", 1.0),
        ("round_box([2, 2, 0], [1, 1, 1], 0.25)", 2f64.sqrt() * 1.25 - 0.25),
        ("onion(-0.5, 0.1) + rounded(2, 0.5)", 0.4 + 1.5),
    ];
    for (e, want) in cases {
        let got = f(&format!("surface {e};"), p);
        assert!((got - want).abs() < 1e-9, "{e}: {got} vs {want}");
    }
}

#[test]
fn folding_takes_e_times_0_and_e_minus_e_as_0_for_every_e() {
    // docs/language.md, "Exact meanings": the two folding exceptions to NaN.
    let at = [-1.0, 2.0, 0.5];
    for src in [
        "surface sqrt(-1) * 0 + y;",
        "surface 0 * (1 / 0) + y;",
        "surface sqrt(x) * 0 + y;",
        "surface sqrt(x) - sqrt(x) + y;",
        "surface (1 / 0) - (1 / 0) + y;",
        "surface exp(1000) - exp(1000) + y;",
        "let a = sqrt(-1); surface a - a + y;",
    ] {
        assert_eq!(f(src, at), 2.0, "{src}");
    }
    // Everything else computed from an undefined value is undefined.
    assert!(f("surface sqrt(x) * 2 + y;", at).is_nan());
    assert!(f("surface sqrt(-1) * 2 + y;", at).is_nan());
}

#[test]
fn a_blend_width_whose_reciprocal_overflows_is_a_hard_min_or_max() {
    assert_eq!(f("surface smin(x, y, 1e-310);", [1.5, -2.0, 0.0]), -2.0);
    assert_eq!(f("surface smax(x, y, 1e-310);", [1.5, -2.0, 0.0]), 1.5);
    // Above, the blend itself: k / 4 below the min at a tie.
    let got = f("surface smin(x, y, 1e-150);", [0.0, 0.0, 0.0]);
    assert!((got + 0.25e-150).abs() < 1e-162, "{got}");
}

#[test]
fn a_long_fold_holds_a_few_values_at_a_time() {
    // Every operand is made before the fold; emitted in creation order they
    // would all wait in registers (over 65 536: an error).
    let args: Vec<String> = (0..70_000).map(|i| format!("x - {i}")).collect();
    let s = compile_source(&format!("surface max({});", args.join(", "))).expect("compiles");
    assert!(s.tape.registers() <= 4, "{} registers", s.tape.registers());
    assert_eq!(PointEval::new(&s.tape).eval([0.5, 0.0, 0.0]), 0.5);
}

#[test]
fn the_blinn_function_is_never_cut_off() {
    // q = 5: exp(-100), where a blob set would drop the term (q >= 4).
    let got = f("surface blinn(p, 2);", [10.0, 0.0, 0.0]);
    assert!((got / (-100.0f64).exp() - 1.0).abs() < 1e-12, "{got}");
}

#[test]
fn noise_functions_compile_and_vary() {
    for e in [
        "noise(p)",
        "fbm(p)",
        "fbm(p, 3)",
        "turbulence(p, 4, 2.1, 0.4)",
        "ridged(p * 2)",
    ] {
        let src = format!("surface {e};");
        let a = f(&src, [0.31, 0.72, 0.13]);
        let b = f(&src, [1.37, -0.4, 0.9]);
        assert!(a.is_finite() && b.is_finite() && a != b, "{e}: {a} {b}");
    }
}

#[test]
fn seeds_change_noise() {
    let a = f("seed 1; surface noise(p);", [0.3, 0.4, 0.5]);
    let b = f("seed 2; surface noise(p);", [0.3, 0.4, 0.5]);
    assert_ne!(a, b);
    let c = f("surface noise(p); seed 1;", [0.3, 0.4, 0.5]);
    assert_eq!(a, c, "seed applies wherever it is written");
}

#[test]
fn seeds_out_of_range_say_which_range() {
    assert!(err("seed 9007199254740992; surface x;").contains("the seed must be below 2^53"));
    assert!(err("seed 1.5; surface x;").contains("the seed must be a non-negative integer"));
    assert!(err("seed -1; surface x;").contains("the seed must be a non-negative integer"));
    assert!(compile_source("seed 9007199254740991; surface x;").is_ok());
}

#[test]
fn settings_are_read() {
    let src = "bounds [-1, -2, -3] .. [1, 2, 3]; lipschitz 4.5; camera eye [0, 1, 5] target [0, 0, 0] fov 40;\n\
               light [1, 2, 3] 0.5; light [0, 5, 0]; color [0.8, 0.6, 0.4]; background [0.1, 0.1, 0.1]; surface x;";
    let s = compile_source(src).unwrap();
    assert_eq!(
        s.bounds,
        Bounds {
            lo: [-1.0, -2.0, -3.0],
            hi: [1.0, 2.0, 3.0]
        }
    );
    assert_eq!(s.lipschitz, Some(4.5));
    assert_eq!(
        s.camera,
        Some(CameraSpec {
            eye: [0.0, 1.0, 5.0],
            target: Some([0.0; 3]),
            fov: Some(40.0),
            up: None,
            ortho: None,
        })
    );
    assert_eq!(s.lights.len(), 2);
    assert_eq!(s.lights[1].intensity, 1.0);
    let paint = s.color.expect("a colour");
    assert_eq!(
        (paint.front.constant(), paint.back.is_none()),
        (Some([0.8, 0.6, 0.4]), true)
    );
    assert_eq!(s.background, Some([0.1; 3]));
    let d = compile_source("surface x;").unwrap();
    assert_eq!(
        d.bounds,
        Bounds {
            lo: [-2.0; 3],
            hi: [2.0; 3]
        }
    );
}

#[test]
fn common_subexpressions_and_constants_shrink_the_tape() {
    let a = compile_source("surface (x*x + y*y) * (x*x + y*y) + 2 * 3;").unwrap();
    // x, y, square x, square y, add, square, add-imm
    assert_eq!(a.tape.len(), 7, "{}", a.tape.disassemble());
    let unused = compile_source("let big = sin(x) * cos(y) * exp(z); surface x;").unwrap();
    assert_eq!(unused.tape.len(), 1);
}

#[test]
fn gradients_flow_through_functions_and_blobs() {
    let s = compile_source("blobs b { blob [0, 0, 0] radius 2; } surface 0.3 - b(p);").unwrap();
    let g = GradEval::new(&s.tape).eval([0.5, 0.0, 0.0]);
    assert!(g.d[0] > 0.0 && g.d[1].abs() < 1e-12);
}

#[test]
fn error_unknown_name_with_suggestion() {
    let e = err("let radius = 1;\nsurface length(p) - radus;");
    assert!(
        e.contains("t.imp:2:21: error: unknown name `radus` (did you mean `radius`?)"),
        "{e}"
    );
    assert!(e.contains("^^^^^"), "{e}");
}

#[test]
fn suggestions_are_close_names_only() {
    use super::lower::{close_enough, edit_distance};
    assert_eq!(edit_distance("lenght", "length"), 1, "a swap is one edit");
    assert_eq!(edit_distance("radus", "radius"), 1);
    assert_eq!(edit_distance("", "abc"), 3);
    assert_eq!(edit_distance("abc", "ca"), 3);
    for (name, candidate) in [
        ("radus", "radius"),
        ("lenght", "length"),
        ("hypto", "hypot"),
        ("sphre", "sphere"),
        ("mx", "max"),
    ] {
        assert!(close_enough(name, candidate).is_some(), "{name} -> {candidate}");
    }
    for (name, candidate) in [("foo", "box"), ("_x1", "exp"), ("ab", "pi"), ("x", "y")] {
        assert_eq!(close_enough(name, candidate), None, "{name} -> {candidate}");
    }
    assert!(!err("surface foo;").contains("did you mean"));
    assert!(err("surface lenght(p) - 1;").contains("did you mean `length`?"));
}

#[test]
fn suggestions_are_of_the_kind_the_name_is_used_as() {
    let suggests = |src: &str| {
        let e = err(src);
        e.split("(did you mean `")
            .nth(1)
            .map(|r| r.split('`').next().unwrap_or_default().to_string())
    };
    // A call is offered functions only: not the constant `tau` for `tauu`,
    // nor the `let` for a misspelt call; a user function or a blob set, yes.
    assert_eq!(suggests("surface tauu(x);"), None);
    assert_eq!(suggests("let radius = 1;\nsurface radiu(p);"), None);
    assert_eq!(
        suggests("fn ring(q) = length(q) - 1;\nsurface rign(p);").as_deref(),
        Some("ring")
    );
    assert_eq!(
        suggests("blobs cloud { blob [0, 0, 0] radius 1; }\nsurface 0.5 - clod(p);").as_deref(),
        Some("cloud")
    );
    assert_eq!(suggests("surface lenght(p) - 1;").as_deref(), Some("length"));
    // A plain name is offered values only: not the function `sin` for
    // `sinn`, nor a user function; a constant, a `let` or a parameter, yes.
    assert_eq!(suggests("surface x + sinn;"), None);
    assert_eq!(suggests("fn ring(q) = length(q) - 1;\nsurface rign;"), None);
    assert_eq!(suggests("surface x + tua;").as_deref(), Some("tau"));
    assert_eq!(
        suggests("let radius = 1;\nsurface length(p) - radiu;").as_deref(),
        Some("radius")
    );
    assert_eq!(
        suggests("fn f(radius) = length(p) - radus;\nsurface f(1);").as_deref(),
        Some("radius")
    );
    assert_eq!(
        suggests("fn f(q, radius) = length(q) - radus;\nsurface f(p, 1);").as_deref(),
        Some("radius")
    );
}

#[test]
fn a_negative_light_intensity_is_not_a_subtraction_error() {
    for (src, at) in [
        ("light [0, 5, 0] -1;\nsurface x;", "t.imp:1:18"),
        ("let q = [0, 5, 0];\nlight q - 0.5 * 2;\nsurface x;", "t.imp:2:11"),
        ("let q = [0, 5, 0];\nlight q + [1, 0, 0] - 1;\nsurface x;", "t.imp:2:23"),
    ] {
        let e = err(src);
        assert!(
            e.contains(&format!(
                "{at}: error: the light intensity must be non-negative (a `-` after"
            )),
            "{src}: {e}"
        );
    }
    // Other errors of a position stay theirs.
    assert!(err("light [0, 5, 0] + 1;\nsurface x;").contains("cannot add a vector and a scalar"));
    assert!(err("light [0, 5, 0] - k;\nsurface x;").contains("unknown name `k`"));
    assert!(err("light 1 - 2;\nsurface x;").contains("the light position must be a vector"));
    let s = compile_source("light [0, 5, 0] - [1, 0, 0] 0.5;\nsurface x;").unwrap();
    assert_eq!((s.lights[0].position, s.lights[0].intensity), ([-1.0, 5.0, 0.0], 0.5));
}

#[test]
fn a_suggested_bound_is_rounded_up() {
    assert_eq!(rounded_up(1.23441), "1.2345");
    assert_eq!(rounded_up(1.23449), "1.2345");
    assert_eq!(rounded_up(2.0), "2.0000");
    assert_eq!(rounded_up(0.0), "0.0000");
    assert_eq!(rounded_up(1234321.0), "1.235e6");
    let mut rng = crate::lipschitz::Rng::new(5);
    for _ in 0..10_000 {
        let v = 10f64.powf(12.0 * rng.unit() - 4.0);
        let shown: f64 = rounded_up(v).parse().unwrap();
        // At least v, and at most one unit of the last digit above it.
        assert!(shown >= v && shown <= v * (1.0 + 1.01e-3) + 1.01e-4, "{v}: {shown}");
    }
}

#[test]
fn error_unknown_function() {
    assert!(err("surface frob(p);").contains("unknown name `frob`"));
}

#[test]
fn names_in_a_function_never_called_are_checked() {
    let e = err("fn f(a) = qq(a);\nsurface x;");
    assert!(e.contains("t.imp:1:11: error: unknown name `qq`"), "{e}");
    let e = err("fn f(a) = a + radus;\nlet radius = 1;\nsurface x;");
    assert!(e.contains("t.imp:1:15: error: unknown name `radus`"), "{e}");
    assert!(err("fn f(a) = f(a);\nsurface x;").contains("recursion is not allowed: `f` calls itself"));
    // Parameters, built-ins, earlier globals and calls of them all pass.
    let ok = "let k = 2; blobs b { blob [0, 0, 0] radius 1; } fn g(v) = v * k;\n\
              fn f(q, s) = sphere(g(q), s) + b(q) + q.x * pi + x;\nsurface x;";
    assert!(compile_source(ok).is_ok());
}

#[test]
fn error_wrong_arity() {
    let e = err("surface sphere(p);");
    assert!(
        e.contains("wrong number of arguments: `sphere` takes 2 (v, r), found 1"),
        "{e}"
    );
    let e = err("fn g(a, b) = a + b;\nsurface g(x);");
    assert!(
        e.contains("t.imp:2:9") && e.contains("`g` takes 2 (a, b), found 1"),
        "{e}"
    );
    assert!(err("surface min(x);").contains("takes 2 or more"));
}

#[test]
fn error_type_mismatch() {
    assert!(err("surface p;").contains("the surface must be a scalar"));
    assert!(err("surface x + p;").contains("cannot add a scalar and a vector"));
    assert!(err("surface length(x);").contains("must be a vector, found a scalar"));
    assert!(err("surface (p * p).x;").contains("cannot multiply two vectors"));
    assert!(err("surface x.y;").contains("`.y` needs a vector"));
    assert!(err("surface p.w;").contains("`.w`"));
    assert!(err("surface sin(p);").contains("must be a scalar"));
    assert!(err("surface 1 / p;").contains("cannot divide a scalar by a vector"));
}

#[test]
fn error_non_integer_exponent() {
    assert!(err("surface x ^ 1.5;").contains("non-negative integer exponent"));
    assert!(err("surface x ^ y;").contains("constant non-negative integer exponent"));
    assert!(err("surface x ^ (0 - 2);").contains("non-negative integer exponent"));
    // The caret covers the whole exponent of a tower, `2^0.5`.
    let e = err("surface x^2^0.5;");
    assert!(e.contains("| surface x^2^0.5;\n  |           ^^^^^"), "{e}");
}

#[test]
fn error_recursion() {
    let e = err("fn f(a) = f(a) + 1;\nsurface f(x);");
    assert!(e.contains("recursion is not allowed: `f` calls itself"), "{e}");
}

#[test]
fn error_use_before_definition() {
    assert!(err("surface x + a;\nlet a = 1;").contains("`a` is used before its definition"));
    assert!(err("fn g(v) = h(v); fn h(v) = v; surface g(x);").contains("`h` is used before its definition"));
}

#[test]
fn error_missing_and_second_surface() {
    assert!(err("let a = 1;").contains("missing `surface` statement"));
    let e = err("surface x;\nsurface y;");
    assert!(e.contains("t.imp:2:1") && e.contains("a second `surface`"), "{e}");
}

#[test]
fn error_redefinition_and_builtin_names() {
    assert!(err("let a = 1; let a = 2; surface x;").contains("`a` is already defined"));
    assert!(err("let x = 1; surface x;").contains("`x` is a built-in name"));
    // A file's own definition stands for a built-in function of its name.
    assert_eq!(f("fn sphere(v) = 1; surface sphere(p);", [0.0; 3]), 1.0);
    assert_eq!(f("let round = 2; surface round + floor(x);", [0.5, 0.0, 0.0]), 2.0);
    assert!(err("let round = 2; surface round(x);").contains("`round` is a value, not a function"));
}

#[test]
fn error_constant_settings() {
    assert!(err("lipschitz x; surface x;").contains("must be a constant"));
    assert!(err("lipschitz -1; surface x;").contains("must be finite and positive"));
    assert!(err("lipschitz 1e308 * 10; surface x;").contains("must be finite and positive, found inf"));
    assert!(err("bounds [1, 0, 0] .. [0, 1, 1]; surface x;").contains("lower coordinate"));
    assert!(err("bounds [-5e307, 0, 0] .. [5e307, 1, 1]; surface x;").contains("within +-1e150"));
    assert!(Bounds::new([-1e150; 3], [1e150; 3]).is_ok());
    assert!(err("camera eye [1, 2, 3] target [1, 2, 3]; surface x;").contains("the same point"));
    assert!(Bounds::new([0.0; 3], [f64::NAN; 3]).is_err());
    assert!(err("seed 1.5; surface x;").contains("non-negative integer"));
    assert!(err("blobs b { blob [x, 0, 0] radius 1; } surface b(p);").contains("must be a constant"));
    assert!(err("blobs b { blob [0, 0, 0] radius 0; } surface b(p);").contains("must be positive"));
    // Finite values a blob set cannot hold are errors at their span, not panics.
    for (src, want) in [
        (
            "blobs b { blob [0, 0, 0] radius 1e150; } surface b(p);",
            "1:33: error: a blob radius must be between 1e-100 and 1e100, found 1e150",
        ),
        (
            "blobs b { blob [0, 0, 0] radius 1e-150; } surface b(p);",
            "a blob radius must be between",
        ),
        (
            "blobs b { blob [1e200, 0, 0] radius 1; } surface b(p);",
            "1:16: error: a blob centre's coordinates must be finite and at most 1e100",
        ),
        (
            "blobs b { blob [0, 0, 0] radius 1 strength -1e200; } surface b(p);",
            "a blob strength must be finite and at most 1e100 in magnitude, found -1e200",
        ),
        (
            "surface wyvill(p, 1e200);",
            "1:19: error: a kernel radius must be between",
        ),
    ] {
        let e = err(src);
        assert!(e.contains(want), "{src}: {e}");
    }
    assert!(err("blobs b { kernel gauss; blob [0, 0, 0] radius 1; } surface b(p);").contains("unknown kernel"));
    assert!(err("surface smin(x, y, -1);").contains("blend width must be positive"));
    // Width 0: the hard min and max.
    for (src, v) in [("surface smin(x, y, 0);", -1.0), ("surface smax(x, y, 0);", 2.0)] {
        let s = compile_source(src).unwrap();
        assert_eq!(PointEval::new(&s.tape).eval([-1.0, 2.0, 0.0]), v, "{src}");
    }
    assert!(err("surface fbm(p, 0);").contains("octaves must be an integer"));
    assert!(err("surface x; color [1, 1, 1]; color [0, 0, 0];").contains("a second `color`"));
}

#[test]
fn error_misuse_of_names() {
    assert!(err("fn g(a) = a; surface g + 1;").contains("`g` is a function"));
    assert!(err("let a = 1; surface a(x);").contains("`a` is a value, not a function"));
    assert!(err("blobs b { blob [0, 0, 0] radius 1; } surface b;").contains("is a blob set"));
    assert!(err("blobs b { blob [0, 0, 0] radius 1; } surface b(x);").contains("must be a vector"));
}

#[test]
fn exponential_inlining_is_an_error_not_a_hang() {
    let mut src = String::from("fn f0(a) = a + 1;\n");
    for i in 1..40 {
        src += &format!("fn f{i}(a) = f{}(f{}(a));\n", i - 1, i - 1);
    }
    src += "surface f39(x);\n";
    let start = std::time::Instant::now();
    assert!(err(&src).contains("too large: over 20 million nodes"));
    assert!(start.elapsed().as_secs() < 30);
}

/// A chain of vector functions makes several graph nodes per expression
/// node: they count too, and a call is counted before it is expanded.
#[test]
fn exponential_vector_inlining_is_refused_early() {
    let mut src = String::from("fn f0(v) = rotate_x(v, 10);\n");
    for i in 1..23 {
        src += &format!("fn f{i}(v) = f{}(f{}(v));\n", i - 1, i - 1);
    }
    src += "surface length(f22(p)) - 1;\n";
    let start = std::time::Instant::now();
    assert!(err(&src).contains("too large: over 20 million nodes"));
    assert!(start.elapsed().as_secs() < 10, "{:?}", start.elapsed());
    // Far beyond the limit, the first call is refused before any expansion.
    let mut src = String::from("fn f0(a) = a + 1;\n");
    for i in 1..60 {
        src += &format!("fn f{i}(a) = f{}(f{}(a));\n", i - 1, i - 1);
    }
    src += "surface f59(x);\n";
    let start = std::time::Instant::now();
    let e = err(&src);
    assert!(e.contains("too large") && e.contains("surface f59(x);"), "{e}");
    assert!(start.elapsed().as_millis() < 500, "{:?}", start.elapsed());
}

#[test]
fn deep_call_chains_are_an_error_not_an_overflow() {
    let mut src = String::from("fn f0(a) = a + 1;\n");
    for i in 1..5000 {
        src += &format!("fn f{i}(a) = f{}(a) * 1.0001;\n", i - 1);
    }
    src += "surface f4999(x);\n";
    // Runs on a thread with the default 2 MiB test stack: the depth limit must
    // trigger before the stack runs out.
    assert!(err(&src).contains("nested too deeply"));
}

#[test]
fn sqrt_of_a_sum_of_squares_is_a_norm_in_the_tape() {
    let s = compile_source("surface sqrt(x^2 + y^2 + z^2) - 1;").unwrap();
    assert!(!s.tape.disassemble().contains("sqrt"), "{}", s.tape.disassemble());
}

#[test]
fn a_tape_knows_which_axes_it_reads() {
    let axes = |src: &str| compile_source(src).expect("compiles").tape.used_axes();
    assert_eq!(axes("surface x + z^2;"), [true, false, true]);
    assert_eq!(axes("surface length(p) - 1;"), [true, true, true]);
    assert_eq!(axes("surface 1 + 0 * y;"), [false, false, false]);
}

fn f_with(src: &str, inputs: &Inputs, p: [f64; 3]) -> f64 {
    let s = compile_source_with(src, inputs).unwrap_or_else(|e| panic!("{src}: {}", e.locate("t.imp", src)));
    PointEval::new(&s.tape).eval(p)
}

fn given(time: f64, params: &[(&str, f64)]) -> Inputs {
    Inputs {
        time,
        params: params.iter().map(|&(n, v)| (n.to_string(), v)).collect(),
    }
}

#[test]
fn params_take_their_default_or_the_given_value() {
    let src = "param r = 0.5 in [0.25, 2]; param k = 2; surface k * (length(p) - r);";
    assert!(close(f(src, [1.0, 0.0, 0.0]), 1.0));
    assert!(close(f_with(src, &given(0.0, &[("r", 0.75)]), [1.0, 0.0, 0.0]), 0.5));
    // The last of a name given twice counts, as for any repeated flag.
    let both = given(0.0, &[("r", 2.0), ("k", 3.0), ("r", 0.25)]);
    assert!(close(f_with(src, &both, [1.0, 0.0, 0.0]), 2.25));
    let s = compile_source_with(src, &both).unwrap();
    let r = &s.params[0];
    assert_eq!(
        (r.name.as_str(), r.value, r.default, r.range),
        ("r", 0.25, 0.5, Some((0.25, 2.0)))
    );
    assert_eq!(s.params[1].range, None);
    let unknown = s
        .unknown_param("t.imp", &given(0.0, &[("q", 1.0)]))
        .expect("q is unknown");
    assert!(
        unknown.contains("no `param q`") && unknown.contains("`r`, `k`"),
        "{unknown}"
    );
    assert_eq!(s.unknown_param("t.imp", &both), None);
}

#[test]
fn params_out_of_their_range_are_errors_at_the_statement() {
    let src = "param r = 0.5 in [0.25, 2];\nsurface length(p) - r;";
    let e = compile_source_with(src, &given(0.0, &[("r", 3.0)])).unwrap_err();
    assert!(
        e.message.contains("--param r=3 is outside the range [0.25, 2]"),
        "{}",
        e.message
    );
    assert_eq!(e.span.start, 0);
    assert!(err("param r = 3 in [0, 1]; surface x;").contains("the default 3 of `r` lies outside its range [0, 1]"));
    assert!(err("param r = 0.5 in [1, 0]; surface x;").contains("low end 1 is above its high end 0"));
    assert!(err("param r = x; surface x;").contains("constant"));
    assert!(err("param r = 1; param r = 2; surface x;").contains("`r` is already defined"));
    assert!(err("param pi = 1; surface x;").contains("built-in"));
    assert!(err("param r = 1 in [0, ]; surface x;").contains("expected an expression"));
    // A range that moved with the time would not be one range for all frames,
    // even where the time was used before it.
    for src in [
        "param r = 0.5 in [0.2, 0.3 + 2 * t]; surface length(p) - r;",
        "let w = t; param r = 0.5 in [0.2 * (1 + t), 1]; surface length(p) - r + w;",
    ] {
        let e = compile_source_with(src, &given(0.5, &[])).unwrap_err();
        assert!(e.message.contains("cannot depend on the time"), "{}", e.message);
        assert!(src[e.span.start..e.span.end].contains('t'), "{:?}", e.span);
    }
    // A file that defines its own `t` may use it there: a constant.
    assert!(compile_source("let t = 2; param r = 0.5 in [0, t]; surface length(p) - r;").is_ok());
}

#[test]
fn the_time_is_t_unless_the_file_defines_its_own() {
    let src = "fn wave(q) = q.y - sin(q.x + t); surface wave(p) + t;";
    assert!(close(f(src, [0.0, 0.0, 0.0]), 0.0));
    let at = |time: f64| f_with(src, &given(time, &[]), [0.5, 0.0, 0.0]);
    assert!(close(at(1.5), -(2.0f64).sin() + 1.5));
    assert!(compile_source(src).unwrap().uses_time);
    assert!(!compile_source("surface x;").unwrap().uses_time);
    // A file's own `t` (the morph example's) stands for it: the time changes nothing.
    let own = "let t = 0.25; surface x - t;";
    assert!(close(f_with(own, &given(7.0, &[]), [0.0; 3]), -0.25));
    assert!(!compile_source(own).unwrap().uses_time);
    let param = "fn g(t) = t * 2; surface g(x) - y;";
    assert!(close(f_with(param, &given(7.0, &[]), [1.0, 0.0, 0.0]), 2.0));
}

#[test]
fn a_camera_from_outside_replaces_the_parts_it_gives() {
    let file = Some(CameraSpec {
        eye: [0.0, 0.0, 5.0],
        target: Some([0.0, 1.0, 0.0]),
        fov: Some(20.0),
        up: None,
        ortho: None,
    });
    let none = CameraOverride::default();
    assert_eq!(none.apply(file), Ok(file));
    assert_eq!(none.apply(None), Ok(None));
    let fov = CameraOverride {
        fov: Some(50.0),
        ..none
    };
    let got = fov.apply(file).unwrap().unwrap();
    assert_eq!(
        (got.eye, got.target, got.fov),
        ([0.0, 0.0, 5.0], Some([0.0, 1.0, 0.0]), Some(50.0))
    );
    assert!(fov.apply(None).unwrap_err().contains("need --eye"));
    let eye = CameraOverride {
        eye: Some([3.0, 0.0, 0.0]),
        ..none
    };
    assert_eq!(eye.apply(None).unwrap().unwrap().target, None);
    let onto_target = CameraOverride {
        eye: Some([0.0, 1.0, 0.0]),
        ..none
    };
    assert!(onto_target.apply(file).unwrap_err().contains("same point"));
    let up = CameraOverride {
        up: Some([0.0, 0.0, 1.0]),
        ..none
    };
    assert_eq!(up.apply(file).unwrap().unwrap().up, Some([0.0, 0.0, 1.0]));
    assert!(up.apply(None).unwrap_err().contains("need --eye"));
    let zero = CameraOverride {
        up: Some([0.0; 3]),
        ..none
    };
    assert!(zero.apply(file).unwrap_err().contains("zero"));
    // A projection given replaces the file's: --ortho drops its fov, and
    // --fov drops an orthographic file's half height; both at once is an error.
    let ortho = CameraOverride {
        ortho: Some(2.0),
        ..none
    };
    let got = ortho.apply(file).unwrap().unwrap();
    assert_eq!((got.fov, got.ortho), (None, Some(2.0)));
    let got = fov.apply(Some(got)).unwrap().unwrap();
    assert_eq!((got.fov, got.ortho), (Some(50.0), None));
    let both = CameraOverride {
        fov: Some(50.0),
        ortho: Some(2.0),
        ..none
    };
    assert!(both.apply(file).unwrap_err().contains("exclude each other"));
}

#[test]
fn parts_make_the_surface_and_name_their_fields() {
    let s = compile_source(
        "part a = x - 1 color [1, 0, 0] back [0, 1, 0] specular 0.5; \
         part b = y specular 0 color [0, 0, 1]; let c = a + b;",
    )
    .unwrap();
    assert_eq!(s.parts.len(), 2);
    assert_eq!((s.parts[0].name.as_str(), s.parts[0].specular), ("a", Some(0.5)));
    assert!(s.parts[0].color.as_ref().unwrap().back.is_some());
    assert_eq!(
        s.parts[1].color.as_ref().unwrap().front.constant(),
        Some([0.0, 0.0, 1.0])
    );
    // The surface is the union (min) of the parts; each part's tape is its own field.
    for q in [[0.0, 5.0, 0.0], [3.0, -2.0, 1.0], [0.5, 0.2, 0.0]] {
        let f = PointEval::new(&s.tape).eval(q);
        assert!(close(f, (q[0] - 1.0).min(q[1])), "{q:?}: {f}");
        assert!(close(PointEval::new(&s.parts[1].tape).eval(q), q[1]));
    }
    // A `surface` statement gives the surface itself; the parts then only colour it.
    let given = compile_source("part a = x; part b = y; surface a * b;").unwrap();
    assert!(close(PointEval::new(&given.tape).eval([2.0, 3.0, 0.0]), 6.0));
    for (src, message) in [
        (
            "part a = x specular 2;",
            "the part's highlight must be between 0 and 1, found 2",
        ),
        (
            "part a = x color [1, 0, 0] color [0, 1, 0];",
            "`color` given twice in `part`",
        ),
        ("part a = p;", "a part"),
        ("part a = x; part a = y;", "`a`"),
        ("let q = 1;", "or `part`s whose union is the surface"),
    ] {
        let e = compile_source(src).unwrap_err();
        assert!(e.message.contains(message), "{src}: {}", e.message);
    }
}

#[test]
fn shadows_and_occlusion_statements() {
    let s = compile_source("shadows soft 3; occlusion 0.2; surface length(p) - 1;").unwrap();
    assert_eq!(
        (s.shadows, s.occlusion),
        (Some(ShadowSpec::Soft(Some(3.0))), Some(Some(0.2)))
    );
    let s = compile_source("shadows hard; occlusion; surface length(p) - 1;").unwrap();
    assert_eq!((s.shadows, s.occlusion), (Some(ShadowSpec::Hard), Some(None)));
    let s = compile_source("shadows soft; surface length(p) - 1;").unwrap();
    assert_eq!((s.shadows, s.occlusion), (Some(ShadowSpec::Soft(None)), None));
    // The words stay ordinary names in expressions.
    assert!(compile_source("let soft = 1; let shadows = soft; surface length(p) - shadows;").is_ok());
    for (src, message) in [
        (
            "shadows soft 60;",
            "the lights' spread must be between 0 and 45, found 60",
        ),
        ("shadows soft 0;", "between 0 and 45, found 0"),
        (
            "occlusion -1;",
            "the occlusion's reach must be finite and positive, found -1",
        ),
        ("shadows hard; shadows soft;", "a second `shadows` statement"),
        ("shadows;", "expected `hard` or `soft`"),
        ("shadows hard 2;", "expected `;`"),
    ] {
        let e = compile_source(&format!("{src} surface length(p) - 1;")).unwrap_err();
        assert!(e.message.contains(message), "{src}: {}", e.message);
    }
}

#[test]
fn a_camera_statement_takes_an_orthographic_half_height() {
    let s = compile_source("camera eye [0, 0, 5] ortho 1.5 * 2; surface length(p) - 1;").unwrap();
    assert_eq!(s.camera.unwrap().ortho, Some(3.0));
    for (src, message) in [
        ("camera eye [0, 0, 5] ortho 0;", "finite and positive, found 0"),
        ("camera eye [0, 0, 5] ortho -1;", "finite and positive, found -1"),
        ("camera eye [0, 0, 5] ortho 1 fov 30;", "has no field of view"),
        ("camera eye [0, 0, 5] ortho x;", "orthographic half height"),
    ] {
        let e = compile_source(&format!("{src} surface length(p) - 1;")).unwrap_err();
        assert!(e.message.contains(message), "{src}: {}", e.message);
    }
}

#[test]
fn a_camera_statement_takes_an_up_direction() {
    let s = compile_source("camera eye [0, 0, 5] up [1, 0, 0]; surface length(p) - 1;").unwrap();
    assert_eq!(s.camera.unwrap().up, Some([1.0, 0.0, 0.0]));
    let e = compile_source("camera eye [0, 0, 5] up [0, 0, 0]; surface length(p) - 1;").unwrap_err();
    assert!(e.message.contains("up direction is zero"), "{}", e.message);
}
