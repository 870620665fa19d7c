//! The `imp` command's contract: subcommands, flags, JSON keys, exit codes.

use std::io::{Read, Write};
use std::process::{Command, Output, Stdio};

fn imp(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_imp"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("imp runs");
    let mut input = child.stdin.take().expect("stdin");
    let text = stdin.to_string();
    let writer = std::thread::spawn(move || {
        let _ = input.write_all(text.as_bytes());
    });
    let out = child.wait_with_output().expect("imp finishes");
    writer.join().expect("stdin written");
    out
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A temporary file with `text`, removed on drop.
struct TempFile(std::path::PathBuf);

impl TempFile {
    fn new(name: &str, text: &str) -> TempFile {
        let dir = std::env::temp_dir().join(format!("imp-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        TempFile(path)
    }
    fn path(&self) -> &str {
        self.0.to_str().unwrap()
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The number after `"key": ` in a JSON text (enough for flat numeric keys).
fn json_number(json: &str, key: &str) -> Option<f64> {
    let at = json.find(&format!("\"{key}\": "))? + key.len() + 4;
    let rest = &json[at..];
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    rest[..end].trim().parse().ok()
}

/// Renders `file` at `size` with `extra` flags into a PNG and a stats file
/// beside it (named by `tag`), checks that it exits 0, and returns the
/// stats JSON.
fn render_stats(file: &str, tag: &str, size: &str, extra: &[&str]) -> String {
    let dir = std::path::Path::new(file).parent().unwrap();
    let (png, stats) = (dir.join(format!("{tag}.png")), dir.join(format!("{tag}.json")));
    let mut args = vec!["render", file, "-o", png.to_str().unwrap(), "--size", size];
    args.extend_from_slice(extra);
    args.extend(["--stats", stats.to_str().unwrap()]);
    let o = imp(&args, "");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = std::fs::read_to_string(&stats).unwrap();
    let _ = std::fs::remove_file(&stats);
    let _ = std::fs::remove_file(&png);
    j
}

#[test]
fn check_json_reports_a_sound_bound() {
    let f = TempFile::new("sphere.imp", "surface x^2 + y^2 + z^2 - 1;\n");
    let o = imp(&["check", f.path(), "--json", "--samples", "2000"], "");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = stdout(&o);
    for key in [
        "lipschitz",
        "lipschitz_declared",
        "empirical_max_gradient",
        "ratio",
        "sound",
        "tape_ops",
        "registers",
        "bounds",
    ] {
        assert!(j.contains(&format!("\"{key}\": ")), "missing {key} in {j}");
    }
    let l = json_number(&j, "lipschitz").unwrap();
    let e = json_number(&j, "empirical_max_gradient").unwrap();
    // sup |grad| of x^2+y^2+z^2 over [-2,2]^3 is 2*sqrt(12) = 6.93.
    assert!(l >= 2.0 * 12f64.sqrt() && l <= 1.05 * 2.0 * 12f64.sqrt(), "{j}");
    assert!(e <= l && e > 6.0, "{j}");
    assert!(
        j.contains("\"sound\": true") && j.contains("\"lipschitz_declared\": null"),
        "{j}"
    );
}

#[test]
fn check_text_output_and_bounds_override() {
    let f = TempFile::new("plane.imp", "surface 3 * x;\n");
    let o = imp(&["check", f.path(), "--bounds", "-1,-1,-1,1,1,1", "--json"], "");
    assert_eq!(o.status.code(), Some(0));
    assert!(
        stdout(&o).contains("\"bounds\": {\"lo\": [-1, -1, -1], \"hi\": [1, 1, 1]}"),
        "{}",
        stdout(&o)
    );
    let t = imp(&["check", f.path()], "");
    assert!(stdout(&t).contains("sound       yes"), "{}", stdout(&t));
}

#[test]
fn check_json_reports_errors_as_json_too() {
    let f = TempFile::new("bad_json.imp", "let a = 1;\nsurface x +;\n");
    let o = imp(&["check", f.path(), "--json"], "");
    assert_eq!(o.status.code(), Some(2));
    let j = stdout(&o);
    assert!(
        j.contains("{\"error\": {\"message\": \"expected an expression, found `;`\"")
            && j.contains("\"line\": 2, \"column\": 12, \"line_text\": \"surface x +;\"}}"),
        "{j}"
    );
    assert!(stderr(&o).contains("bad_json.imp:2:12: error"), "{}", stderr(&o));
    let o = imp(&["check", "/no/such/file.imp", "--json"], "");
    assert_eq!(o.status.code(), Some(2));
    assert!(stdout(&o).starts_with("{\"error\": {\"message\": "), "{}", stdout(&o));
    // Without --json, errors go to stderr only.
    assert!(stdout(&imp(&["check", f.path()], "")).is_empty());
}

#[test]
fn check_unbounded_names_the_culprit() {
    let f = TempFile::new("root.imp", "let a = x + 2;\nsurface sqrt(a) - 1;\n");
    let o = imp(&["check", f.path(), "--json"], "");
    assert_eq!(o.status.code(), Some(1));
    let j = stdout(&o);
    assert!(
        j.contains("\"lipschitz\": null") && j.contains("\"unbounded\": true"),
        "{j}"
    );
    assert!(
        j.contains(
            "\"unbounded_at\": {\"line\": 2, \"column\": 9, \"end_line\": 2, \"end_column\": 16, \
             \"text\": \"sqrt(a)\", \"line_text\": \"surface sqrt(a) - 1;\"}"
        ),
        "{j}"
    );
    let t = imp(&["check", f.path()], "");
    let text = stdout(&t);
    assert!(
        text.contains("automatic   unbounded") && text.contains("root.imp:2:9"),
        "{text}"
    );
}

#[test]
fn check_declared_bound_too_low_exits_1() {
    let f = TempFile::new("low.imp", "lipschitz 0.5;\nsurface 3 * x - y;\n");
    let o = imp(&["check", f.path(), "--json"], "");
    assert_eq!(o.status.code(), Some(1));
    let j = stdout(&o);
    assert!(
        j.contains("\"sound\": false") && json_number(&j, "lipschitz_declared") == Some(0.5),
        "{j}"
    );
    let ok = TempFile::new("high.imp", "lipschitz 4;\nsurface 3 * x - y;\n");
    assert_eq!(imp(&["check", ok.path()], "").status.code(), Some(0));
}

#[test]
fn syntax_errors_point_at_the_culprit() {
    let f = TempFile::new("bad.imp", "let a = 1;\nsurface a + * 2;\n");
    let o = imp(&["check", f.path()], "");
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("bad.imp:2:13: error:"), "{e}");
    assert!(e.contains("  | surface a + * 2;\n  |             ^"), "{e}");
}

#[test]
fn a_negative_light_intensity_is_named_as_such() {
    // The intensity follows the position, so `-1` reads as a subtraction
    // from it: the error says what was meant, at the intensity.
    let f = TempFile::new("light.imp", "surface length(p) - 1;\nlight [0, 5, 0] -1;\n");
    let png = std::env::temp_dir().join(format!("imp-cli-light-{}.png", std::process::id()));
    for args in [
        vec!["check", f.path()],
        vec!["render", f.path(), "-o", png.to_str().unwrap(), "--size", "16x12"],
    ] {
        let o = imp(&args, "");
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = stderr(&o);
        assert!(
            e.contains("light.imp:2:18: error: the light intensity must be non-negative"),
            "{e}"
        );
        assert!(e.contains("  | light [0, 5, 0] -1;\n  |                  ^\n"), "{e}");
        assert!(!e.contains("subtract a vector"), "{e}");
    }
    assert!(!png.exists());
    // Written as a second expression, it is the same rule's error; a
    // difference of two vectors is a position.
    let paren = TempFile::new("paren.imp", "surface length(p) - 1;\nlight [0, 5, 0] (-1);\n");
    let e = stderr(&imp(&["check", paren.path()], ""));
    assert!(
        e.contains("paren.imp:2:17: error: the light intensity must be non-negative, found -1"),
        "{e}"
    );
    let diff = TempFile::new("diff.imp", "surface length(p) - 1;\nlight [0, 5, 0] - [1, 0, 0];\n");
    assert_eq!(imp(&["check", diff.path()], "").status.code(), Some(0));
}

#[test]
fn missing_files_are_clear_errors() {
    let o = imp(&["check", "/nonexistent/x.imp"], "");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/x.imp"), "{}", stderr(&o));
}

#[test]
fn deep_nesting_is_an_error_not_a_crash() {
    let src = format!("surface {}x{};\n", "(".repeat(100_000), ")".repeat(100_000));
    let f = TempFile::new("deep.imp", &src);
    let o = imp(&["check", f.path()], "");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("nesting"), "{}", stderr(&o));
}

#[test]
fn a_ten_megabyte_file_compiles_or_fails_cleanly() {
    let mut src = String::with_capacity(10 << 20);
    src.push_str("surface x");
    while src.len() < 10 << 20 {
        src.push_str(" + 0.001 * y");
    }
    src.push_str(";\n");
    let f = TempFile::new("big.imp", &src);
    let o = imp(&["tape", f.path()], "");
    assert!(
        o.status.code() == Some(0) || o.status.code() == Some(2),
        "{}",
        stderr(&o)
    );
}

/// Runs imp with its stdout (or stderr) closed by the reader at once; its
/// exit code and what it wrote on the other stream.
fn with_closed(args: &[&str], close_stdout: bool) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_imp"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("imp runs");
    let (closed, mut open): (Box<dyn std::io::Read>, Box<dyn std::io::Read>) = if close_stdout {
        (
            Box::new(child.stdout.take().unwrap()),
            Box::new(child.stderr.take().unwrap()),
        )
    } else {
        (
            Box::new(child.stderr.take().unwrap()),
            Box::new(child.stdout.take().unwrap()),
        )
    };
    drop(closed);
    let mut other = String::new();
    open.read_to_string(&mut other).unwrap();
    (child.wait().expect("imp finishes").code(), other)
}

#[test]
fn a_closed_pipe_ends_the_output_quietly() {
    // A tape whose listing is far beyond a pipe's buffer.
    let terms: Vec<String> = (0..3000).map(|i| format!("sin(x + {i})")).collect();
    let long = TempFile::new("closed_long.imp", &format!("surface {};", terms.join(" + ")));
    let bad = TempFile::new("closed_bad.imp", "surface x +;");
    let unbounded = TempFile::new("closed_unbounded.imp", "surface 1 / x;");
    for (args, close_stdout, code) in [
        (vec!["tape", long.path()], true, 0),
        (vec!["check", unbounded.path(), "--samples", "100"], true, 1),
        (vec!["check", bad.path()], false, 2),
        (vec!["check", unbounded.path(), "--samples", "100"], false, 1),
    ] {
        let (got, other) = with_closed(&args, close_stdout);
        assert_eq!(got, Some(code), "{args:?}: {other}");
        assert!(!other.contains("panicked"), "{args:?}: {other}");
    }
}

#[test]
fn huge_numbers_in_flags_are_no_limit_or_clear_errors() {
    let f = TempFile::new("huge.imp", "surface length(p) - 1;");
    let png = TempFile::new("huge.png", "");
    // Beyond what a duration holds: no time limit.
    let o = imp(
        &[
            "render",
            f.path(),
            "-o",
            png.path(),
            "--size",
            "8x6",
            "--time-limit",
            "1e300",
        ],
        "",
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = imp(&["bench", f.path(), "--points", "99999999999999"], "");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--points must be from 1 to"), "{}", stderr(&o));
    let o = imp(&["check", f.path(), "--samples", "18446744073709551615"], "");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--samples must be at most"), "{}", stderr(&o));
}

#[test]
fn eval_prints_values_and_gradients() {
    let f = TempFile::new("e.imp", "surface x^2 + 2 * y - z;\n");
    let o = imp(&["eval", f.path()], "1 2 3\n\n0.5 0 0\n");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(stdout(&o), "2\n0.25\n");
    let g = imp(&["eval", f.path(), "--grad"], "1 2 3\n");
    assert_eq!(stdout(&g), "2 2 2 -1\n");
    // Where f is undefined, so is its gradient; and check samples none there.
    let nan = TempFile::new("nan.imp", "surface sqrt(x) + y;\n");
    let g = imp(&["eval", nan.path(), "--grad"], "-1 0 0\n");
    assert_eq!(stdout(&g), "NaN NaN NaN NaN\n");
    let everywhere = TempFile::new("nan_all.imp", "surface sqrt(-1 - x^2) + y;\n");
    let c = imp(&["check", everywhere.path(), "--json"], "");
    assert_eq!(
        json_number(&stdout(&c), "empirical_max_gradient"),
        Some(0.0),
        "{}",
        stdout(&c)
    );
}

#[test]
fn eval_prints_full_precision() {
    let f = TempFile::new("p.imp", "surface x / 3;\n");
    let o = imp(&["eval", f.path()], "1 0 0\n");
    assert_eq!(stdout(&o).trim().parse::<f64>().unwrap(), 1.0 / 3.0);
}

#[test]
fn eval_reads_the_surface_from_stdin() {
    let o = imp(&["eval", "-"], "surface x + y;\n1 2 0\n3 4 0\n");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(stdout(&o), "3\n7\n");
    // Points named as stdin too: the same one stream.
    let o = imp(&["eval", "-", "--points", "-"], "surface x + y;\n1 2 0\n3 4 0\n");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(stdout(&o), "3\n7\n");
}

#[test]
fn eval_rejects_malformed_points() {
    let f = TempFile::new("m.imp", "surface x;\n");
    let o = imp(&["eval", f.path()], "1 2\n");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("point line 1"), "{}", stderr(&o));
}

#[test]
fn vm_files_are_accepted_everywhere() {
    let vm = "# circle\nx var-x\ny var-y\nx2 square x\ny2 square y\nr2 add x2 y2\nr sqrt r2\nhalf const 0.5\nout sub r half\n";
    let f = TempFile::new("c.vm", vm);
    let o = imp(&["eval", f.path()], "0.5 0 0\n");
    assert_eq!(stdout(&o), "0\n");
    let c = imp(&["check", f.path(), "--json"], "");
    assert_eq!(c.status.code(), Some(0), "{}", stderr(&c));
    let j = stdout(&c);
    assert!(
        j.contains("\"bounds\": {\"lo\": [-1, -1, -1], \"hi\": [1, 1, 1]}"),
        "{j}"
    );
    let l = json_number(&j, "lipschitz").unwrap();
    assert!((1.0..1.01).contains(&l), "a norm is 1-Lipschitz: {j}");
    let bad = TempFile::new("bad.vm", "x var-x\nf frob x\n");
    let b = imp(&["check", bad.path()], "");
    assert_eq!(b.status.code(), Some(2));
    assert!(
        stderr(&b).contains("bad.vm:2:3") && stderr(&b).contains("frob"),
        "{}",
        stderr(&b)
    );
}

#[test]
fn tape_prints_a_disassembly_with_counts() {
    let f = TempFile::new("t.imp", "surface min(x, y) + 1;\n");
    let o = imp(&["tape", f.path()], "");
    let t = stdout(&o);
    assert!(
        t.contains("min r") && t.contains("# 4 ops,") && t.contains("registers"),
        "{t}"
    );
}

#[test]
fn bench_json_reports_costs() {
    let f = TempFile::new("b.imp", "surface x * y - z;\n");
    let o = imp(&["bench", f.path(), "--points", "4096", "--threads", "1", "--json"], "");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = stdout(&o);
    for key in ["ns_per_op_point", "points_per_s", "tape_ops"] {
        assert!(json_number(&j, key).is_some_and(|v| v > 0.0), "{key} in {j}");
    }
    assert_eq!(json_number(&j, "points"), Some(4096.0), "{j}");
    // A long tape gets fewer points by default: 2^30 op evaluations a run
    // (here 2^30 / 65 536 = 16 384 points along x), not 2^20 points.
    let long = TempFile::new("long.imp", &format!("surface {};\n", vec!["x"; 65_536].join(" + ")));
    let o = imp(&["bench", long.path(), "--json"], "");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = stdout(&o);
    assert_eq!(json_number(&j, "tape_ops"), Some(65_536.0), "{j}");
    assert_eq!(json_number(&j, "points"), Some(16_384.0), "{j}");
}

/// A constant f has the automatic bound 0 (exact), which no tracer can
/// step by: the render takes a positive one and draws what there is.
#[test]
fn constant_surfaces_render() {
    for (name, value, hits) in [("none", "0.5", false), ("all", "0", true)] {
        let f = TempFile::new(
            &format!("constant_{name}.imp"),
            &format!("bounds [-1, -1, -1] .. [1, 1, 1];\nsurface {value};\n"),
        );
        let j = render_stats(f.path(), &format!("constant_{name}"), "32x24", &[]);
        let hit = json_number(&j, "hit_pixels").expect("hit_pixels");
        assert_eq!(hit > 0.0, hits, "{j}");
        let o = imp(&["check", f.path(), "--json"], "");
        assert!(stdout(&o).contains("\"lipschitz\": 0"), "{}", stdout(&o));
    }
}

/// Renders `file` at 16x12 into a PNG beside it (removed), checks that it
/// exits 0, and returns its standard error.
fn render_stderr(file: &str) -> String {
    let png = std::path::Path::new(file).with_extension("png");
    let r = imp(&["render", file, "-o", png.to_str().unwrap(), "--size", "16x12"], "");
    let _ = std::fs::remove_file(&png);
    assert_eq!(r.status.code(), Some(0), "{}", stderr(&r));
    stderr(&r)
}

#[test]
fn a_surface_undefined_everywhere_is_named_by_check_and_render() {
    const WARNING: &str = "f is undefined (NaN) at every sampled point";
    let nan = TempFile::new("nan.imp", "surface sqrt(-1 - x * x) + length(p) - 1;\nlipschitz 2;\n");
    let o = imp(&["check", nan.path(), "--json"], "");
    let j = stdout(&o);
    assert!(j.contains("\"defined_samples\": 0,"), "{j}");
    assert!(stderr(&o).contains(WARNING), "{}", stderr(&o));
    let e = render_stderr(nan.path());
    assert!(e.contains(WARNING), "{e}");
    // Defined on half the box: counted, no warning; an empty render of a
    // defined f has none either.
    let half = TempFile::new("half.imp", "surface sqrt(x) - 10;\nlipschitz 1;\n");
    let o = imp(&["check", half.path()], "");
    assert!(stdout(&o).contains("defined     at "), "{}", stdout(&o));
    assert!(!stderr(&o).contains("undefined"), "{}", stderr(&o));
    let empty = TempFile::new("empty.imp", "surface 0.5 + x * x;\n");
    let e = render_stderr(empty.path());
    assert!(!e.contains("undefined"), "{e}");
}

#[test]
fn a_render_that_hits_nothing_says_why() {
    const BLANK: &str = "warning: the render hit nothing: ";
    let outside = TempFile::new(
        "outside.imp",
        "bounds [-1, -1, -1] .. [1, 1, 1];\nsurface length(p - [5, 0, 0]) - 1;\n",
    );
    let e = render_stderr(outside.path());
    assert!(e.contains(BLANK) && e.contains("f > 0 all over the bounds box"), "{e}");
    let inside = TempFile::new(
        "inside.imp",
        "bounds [-1, -1, -1] .. [1, 1, 1];\nsurface length(p) - 9;\n",
    );
    let e = render_stderr(inside.path());
    assert!(e.contains(BLANK) && e.contains("f < 0 all over"), "{e}");
    // Looking away from the box.
    let png = std::env::temp_dir().join(format!("imp-away-{}.png", std::process::id()));
    let away = &["--eye", "0,0,10", "--target", "0,0,20", "--size", "32x24", "-o"];
    let o = imp(
        &[&["render", "examples/sphere.imp"], &away[..], &[png.to_str().unwrap()]].concat(),
        "",
    );
    let _ = std::fs::remove_file(&png);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("behind the camera or outside its view"),
        "{}",
        stderr(&o)
    );
    // A render that hits says nothing where stderr is no terminal.
    let sphere = TempFile::new("hits.imp", "surface length(p) - 1;\n");
    let e = render_stderr(sphere.path());
    assert!(e.is_empty(), "{e}");
}

#[test]
fn render_bound_flag_and_stats() {
    let f = TempFile::new(
        "torus4.imp",
        "bounds [-1.6, -1.6, -1.6] .. [1.6, 1.6, 1.6];\nsurface (x^2 + y^2 + z^2 + 0.84)^2 - 4 * (x^2 + z^2);\n",
    );
    let dir = std::path::Path::new(f.path()).parent().unwrap();
    let png = dir.join("torus4.png");
    let mut evals = Vec::new();
    for bound in ["global", "local"] {
        let j = render_stats(f.path(), &format!("torus4_{bound}"), "64x48", &["--bound", bound]);
        assert!(j.contains(&format!("\"bound\": \"{bound}\"")), "{j}");
        let build = json_number(&j, "bound_build_s").expect("bound_build_s");
        assert!(if bound == "local" { build > 0.0 } else { build == 0.0 }, "{j}");
        assert_eq!(json_number(&j, "capped_rays"), Some(0.0), "{j}");
        let cells = json_number(&j, "local_cells").expect("local_cells");
        assert!(if bound == "local" { cells >= 4.0 } else { cells == 0.0 }, "{j}");
        evals.push(json_number(&j, "evaluations").unwrap());
    }
    assert!(evals[1] < 0.5 * evals[0], "{evals:?}");
    let o = imp(
        &["render", f.path(), "-o", png.to_str().unwrap(), "--bound", "tight"],
        "",
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("global or local"), "{}", stderr(&o));
    // --local-cells sets the grid (the stats say which), within 1..=256.
    let j = render_stats(
        f.path(),
        "torus4_cells",
        "64x48",
        &["--local-cells", "8", "--local-refine", "2"],
    );
    assert_eq!(json_number(&j, "local_cells"), Some(8.0), "{j}");
    // --local-refine splits the cells the surface may cross (the stats say how many).
    assert_eq!(json_number(&j, "local_refine"), Some(2.0), "{j}");
    assert!(json_number(&j, "refined_cells").is_some_and(|n| n > 0.0), "{j}");
    for bad in [["--local-cells", "0"], ["--local-refine", "0"], ["--local-refine", "9"]] {
        let o = imp(&["render", f.path(), "-o", png.to_str().unwrap(), bad[0], bad[1]], "");
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
    }
    let _ = std::fs::remove_file(&png);
}

#[test]
fn the_bound_a_render_suggests_is_what_check_finds() {
    // Unbounded by the rules (the L4 norm's roots at the origin), with a
    // steep bump (|grad| up to about 39) too small for random points to
    // find: the first 4 096 points of the sampler come no nearer than 0.3
    // to it, its 5 638th lands in it and the climb from there finds the top.
    let f = TempFile::new(
        "bump.imp",
        "surface sqrt(sqrt(x^4 + y^4 + z^4)) - 1 + exp(-2000 * ((x - 0.81)^2 + (y + 0.37)^2 + (z + 1.25)^2));\n",
    );
    let checked = |samples: &str| {
        let o = imp(&["check", f.path(), "--json", "--samples", samples], "");
        json_number(&stdout(&o), "empirical_max_gradient").unwrap_or_else(|| panic!("{}", stdout(&o)))
    };
    let (check, few) = (checked("10000"), checked("4096"));
    assert!(
        check > 35.0 && few < 2.0,
        "the sampler is not tested: {check} and {few}"
    );
    let png = std::env::temp_dir().join(format!("imp-cli-bump-{}.png", std::process::id()));
    let suggested = |threads: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_imp"))
            .args(["render", f.path(), "--size", "16x12", "-o"])
            .arg(&png)
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .expect("imp runs");
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        let hint: f64 = e
            .split("|grad f| reaches ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no suggested bound in {e}"));
        hint
    };
    let hint = suggested("1");
    assert!(hint >= check, "render suggests {hint}, check finds {check}");
    assert!(hint <= check + 1e-4, "{hint} is {check} rounded up");
    for threads in ["2", "3"] {
        assert_eq!(suggested(threads), hint, "{threads} threads");
    }
    assert!(!png.exists());
}

#[test]
fn a_render_is_the_same_on_any_number_of_threads() {
    // Clebsch's cubic: its bound search ends by its budget, not by
    // converging, and a search that ended by time (0.1 s) got further on
    // three threads than on one (bounds 162 and 142). The bound, the grid,
    // the evaluations and the image must depend on neither.
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/clebsch_cubic.imp");
    let dir = std::env::temp_dir().join(format!("imp-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let render = |threads: &str| {
        let (png, stats) = (
            dir.join(format!("threads{threads}.png")),
            dir.join(format!("threads{threads}.json")),
        );
        let o = Command::new(env!("CARGO_BIN_EXE_imp"))
            .args(["render", file, "--size", "96x72", "-o"])
            .arg(&png)
            .arg("--stats")
            .arg(&stats)
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .expect("imp runs");
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let (image, json) = (std::fs::read(&png).unwrap(), std::fs::read_to_string(&stats).unwrap());
        let _ = (std::fs::remove_file(&png), std::fs::remove_file(&stats));
        assert!(json.contains("\"bound_search_timed_out\": false"), "{json}");
        let keys = ["lipschitz", "evaluations", "local_cells", "segment_jets"];
        (image, keys.map(|k| json_number(&json, k).expect(k)))
    };
    let one = render("1");
    assert!(one.1[1] > 0.0, "it evaluated f");
    // And with a CPU hog beside it: a loaded machine gives the same render.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let hogs: Vec<_> = (0..3)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 1u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        })
        .collect();
    for threads in ["1", "2", "3"] {
        let other = render(threads);
        assert_eq!(other.1, one.1, "{threads} threads: {:?} against {:?}", other.1, one.1);
        assert!(other.0 == one.0, "{threads} threads drew another image");
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    hogs.into_iter().for_each(|h| h.join().unwrap());
}

/// `imp check --json` of `file` with `extra` arguments: exit 0, its stdout.
fn check_json(file: &str, extra: &[&str]) -> String {
    let mut args = vec!["check", file, "--json"];
    args.extend_from_slice(extra);
    let o = imp(&args, "");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    stdout(&o)
}

#[test]
fn params_and_time_change_the_surface_and_its_bound() {
    let file = TempFile::new(
        "params.imp",
        "param k = 1 in [0.5, 4];\nsurface k * (length(p) - 0.5 - 0.25 * sin(3 * t));\n",
    );
    // Without a range, the value is a constant of the tape, and so of its bound.
    let fixed = TempFile::new(
        "fixed.imp",
        "param k = 1;\nsurface k * (length(p) - 0.5 - 0.25 * sin(3 * t));\n",
    );
    let check = |extra: &[&str]| check_json(file.path(), extra);
    let lipschitz = |json: &str| json_number(json, "lipschitz").unwrap();
    let l1 = lipschitz(&check_json(fixed.path(), &[]));
    let l3 = lipschitz(&check_json(fixed.path(), &["--param", "k=3"]));
    assert!((l3 / l1 - 3.0).abs() < 0.05, "k = 3 triples the bound: {l1} -> {l3}");
    // With one, the bound holds over the whole range: that at its top, 4.
    let base = check(&[]);
    let steeper = check(&["--param", "k=3"]);
    assert_eq!(lipschitz(&base), lipschitz(&steeper), "one bound for every value");
    assert!(
        (lipschitz(&base) / l1 - 4.0).abs() < 0.05,
        "{} against {l1}",
        lipschitz(&base)
    );
    assert!(steeper.contains("\"params\": {\"k\": 3}"), "{steeper}");
    assert!(steeper.contains("\"bound_params\": [\"k\"]"), "{steeper}");
    assert!(check_json(fixed.path(), &[]).contains("\"bound_params\": []"));
    let eval = |extra: &[&str]| {
        let mut args = vec!["eval", file.path()];
        args.extend_from_slice(extra);
        let o = imp(&args, "0 0 0\n");
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        stdout(&o).split_whitespace().next().unwrap().parse::<f64>().unwrap()
    };
    assert!((eval(&[]) + 0.5).abs() < 1e-12);
    let t = 0.5f64;
    let want = 2.0 * (-0.5 - 0.25 * (3.0 * t).sin());
    assert!((eval(&["--time", "0.5", "--param", "k=2"]) - want).abs() < 1e-12);
    // Out of its range, unknown or malformed: clear errors, exit 2.
    for (args, says) in [
        (vec!["--param", "k=5"], "outside the range [0.5, 4]"),
        (vec!["--param", "q=1"], "has no `param q`"),
        (vec!["--param", "k"], "NAME=VALUE"),
        (vec!["--time", "nan"], "finite number"),
    ] {
        let mut all = vec!["check", file.path()];
        all.extend(args);
        let o = imp(&all, "");
        assert_eq!(o.status.code(), Some(2), "{all:?}");
        assert!(stderr(&o).contains(says), "{all:?}: {}", stderr(&o));
    }
}

#[test]
fn renders_at_values_of_a_range_step_by_one_bound() {
    let file = TempFile::new(
        "twist.imp",
        "param w = 1 in [0.5, 1.5];\nbounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5];\nsurface box(twist(p, w), [0.8, 1, 0.4]);\n",
    );
    let dir = test_dir("ranged");
    let stats_at = |w: &str| {
        let (png, stats) = (dir.join(format!("{w}.png")), dir.join(format!("{w}.json")));
        run_ok(&[
            "render",
            file.path(),
            "--param",
            &format!("w={w}"),
            "--size",
            "48x36",
            "--bound",
            "global",
            "-o",
            png.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ]);
        std::fs::read_to_string(stats).unwrap()
    };
    let (low, high) = (stats_at("0.5"), stats_at("1.5"));
    let global = |s: &str| json_number(s, "lipschitz").unwrap();
    assert_eq!(global(&low), global(&high), "{low}\n{high}");
    assert!(low.contains("\"bound_params\": [\"w\"]"), "{low}");
    // A ranged param needed as a constant: the bound is the value's, and says so.
    let polar = TempFile::new(
        "polar.imp",
        "param n = 5 in [3, 8];\nsurface length(polar(p, n)) - 1;\n",
    );
    let o = imp(&["check", polar.path(), "--json"], "");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("\"bound_params\": []"), "{}", stdout(&o));
    assert!(
        stderr(&o).contains("holds at the given param values only") && stderr(&o).contains("polar.imp:2:"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A fresh directory for one test's files.
fn test_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("imp-cli-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run_ok(args: &[&str]) {
    let o = imp(args, "");
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
}

#[test]
fn merged_tiles_are_the_whole_render_bit_for_bit() {
    let dir = test_dir("tiles");
    let at = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/examples");
    // 5 tiles (5x1) of a size that 16 divides in neither direction; AA and
    // shadows, whose pixels look at their neighbours and at the lights, and
    // occlusion, whose tapes are pruned per run of hits.
    for (file, method, shadows) in [
        ("csg.imp", "progressive", "--shadows"),
        ("blobs_few.imp", "progressive", "--soft-shadows"),
        ("csg.imp", "raycast", "--shadows"),
    ] {
        let file = format!("{examples}/{file}");
        let common = ["--size", "150x107", "--method", method, "--aa", "2", shadows, "--ao"];
        let whole = at("whole.png");
        run_ok(&[&["render", &file, "-o", &whole][..], &common].concat());
        let mut tiles = Vec::new();
        for i in 1..=5 {
            let (tile, spec) = (at(&format!("tile{i}.png")), format!("{i}/5"));
            run_ok(&[&["render", &file, "-o", &tile, "--tile", &spec][..], &common].concat());
            let side = std::fs::read_to_string(dir.join(format!("tile{i}.tile.json"))).unwrap();
            assert_eq!(json_number(&side, "index"), Some(f64::from(i)), "{side}");
            tiles.push(tile);
        }
        let merged = at("merged.png");
        // In any order.
        tiles.reverse();
        run_ok(
            &[
                &["merge", &merged][..],
                &tiles.iter().map(String::as_str).collect::<Vec<_>>(),
            ]
            .concat(),
        );
        let (a, b) = (std::fs::read(&whole).unwrap(), std::fs::read(&merged).unwrap());
        assert!(a == b, "{file} {method}: the merged tiles differ from the whole render");
    }
    // A missing, a repeated or a foreign tile is an error, not a partial image.
    let (t1, t2) = (at("tile1.png"), at("tile2.png"));
    for (tiles, says) in [(vec![&t1, &t2], "are missing"), (vec![&t1, &t1], "given twice")] {
        let o = imp(
            &[
                &["merge", &at("bad.png")][..],
                &tiles.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            ]
            .concat(),
            "",
        );
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
    }
    assert!(!dir.join("bad.png").exists(), "nothing written");
    std::fs::write(
        dir.join("tile2.tile.json"),
        "{\"format\": \"imp-tile-1\", \"index\": 2}",
    )
    .unwrap();
    let o = imp(&["merge", &at("bad.png"), &t1, &t2], "");
    assert!(stderr(&o).contains("is not a whole number"), "{}", stderr(&o));
    let o = imp(&["render", "x.imp", "-o", "-", "--tile", "1/2"], "");
    assert!(stderr(&o).contains("a tile needs a file name"), "{}", stderr(&o));
    let o = imp(&["render", "x.imp", "-o", "a.png", "--tile", "3/2"], "");
    assert!(stderr(&o).contains("I/N"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cached_bound_and_grid_give_the_same_image_and_stats() {
    let dir = test_dir("cache");
    let at = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let cache = at("cache");
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/examples");
    // What must not depend on the cache: the image and every count.
    let counts = [
        "evaluations",
        "prunes",
        "local_cells",
        "local_refine",
        "refined_cells",
        "mean_tape_len",
    ];
    let render = |file: &str, png: &str, extra: &[&str]| -> String {
        let stats = at("stats.json");
        let args = [
            &["render", file, "-o", png, "--size", "150x107", "--stats", &stats][..],
            extra,
        ]
        .concat();
        let o = imp(&args, "");
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        std::fs::read_to_string(&stats).unwrap()
    };
    for (file, tile) in [("csg.imp", None), ("blobs_few.imp", None), ("csg.imp", Some("2/3"))] {
        let file = format!("{examples}/{file}");
        let tile = tile.map_or(vec![], |t| vec!["--tile", t]);
        let plain = render(&file, &at("plain.png"), &tile);
        assert!(plain.contains("\"grid_cache\": \"off\""), "{plain}");
        let with = [&tile[..], &["--cache", &cache]].concat();
        let _ = std::fs::remove_dir_all(&cache);
        for (png, says) in [("stored.png", "stored"), ("loaded.png", "loaded")] {
            let j = render(&file, &at(png), &with);
            assert!(j.contains(&format!("\"grid_cache\": \"{says}\"")), "{file}: {j}");
            assert!(j.contains(&format!("\"bound_cache\": \"{says}\"")), "{file}: {j}");
            assert_eq!(
                json_number(&j, "lipschitz"),
                json_number(&plain, "lipschitz"),
                "{file} {says}"
            );
            for key in counts {
                assert_eq!(json_number(&j, key), json_number(&plain, key), "{file} {says}: {key}");
            }
            let (a, b) = (std::fs::read(at("plain.png")).unwrap(), std::fs::read(at(png)).unwrap());
            assert!(a == b, "{file}: the image with a {says} grid differs");
        }
    }
    // Another surface in the same cache computes its own.
    let j = render(
        &format!("{examples}/sphere.imp"),
        &at("sphere.png"),
        &["--cache", &cache],
    );
    assert!(j.contains("\"grid_cache\": \"stored\""), "{j}");
    assert!(j.contains("\"bound_cache\": \"stored\""), "{j}");
    // A cache that cannot be written is a warning; the render goes on.
    std::fs::write(at("file"), "").unwrap();
    let blocked = format!("{}/cache", at("file"));
    let args = [
        "render",
        &format!("{examples}/csg.imp"),
        "-o",
        &at("x.png"),
        "--size",
        "64x48",
        "--cache",
        &blocked,
    ];
    let o = imp(&args, "");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("grid of local bounds was not stored in"),
        "{}",
        stderr(&o)
    );
    assert!(
        stderr(&o).contains("automatic bound was not stored in"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_animation_frame_is_the_render_at_its_time_and_a_rerun_resumes() {
    let dir = test_dir("animate");
    let file = dir.join("wave.imp");
    std::fs::write(
        &file,
        "param r = 0.6 in [0.3, 0.9];\nsurface length(p) - r - 0.15 * sin(4 * x + 6.2832 * t) * sin(4 * y);\n",
    )
    .unwrap();
    let (file, frames) = (file.to_str().unwrap(), dir.join("frames"));
    let frames_dir = frames.to_str().unwrap();
    let anim = [
        "animate",
        file,
        "-o",
        frames_dir,
        "--frames",
        "5",
        "--time-range",
        "0,1",
        "--size",
        "64x48",
    ];
    let anim: Vec<&str> = [&anim[..], &["--param", "r=0.5"]].concat();
    // Frame 4 alone (as a farm's task would), then the whole run: it is not redone.
    run_ok(&[&anim[..], &["--frame", "4"]].concat());
    let frame4 = frames.join("frame_00004.png");
    let first = std::fs::metadata(&frame4).unwrap().modified().unwrap();
    assert!(!frames.join("frame_00001.png").exists() && !frames.join("animation.png").exists());
    let o = imp(&anim, "");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("(4 rendered, 1 already there)"), "{}", stderr(&o));
    assert_eq!(
        std::fs::metadata(&frame4).unwrap().modified().unwrap(),
        first,
        "frame 4 was redone"
    );
    let apng = std::fs::read(frames.join("animation.png")).unwrap();
    assert!(apng.windows(4).any(|w| w == b"acTL"), "an animated PNG");
    // Frame 4 is at t = 0.75: the same image as a render at that time.
    let still = dir.join("still.png");
    run_ok(&[
        "render",
        file,
        "-o",
        still.to_str().unwrap(),
        "--size",
        "64x48",
        "--time",
        "0.75",
        "--param",
        "r=0.5",
    ]);
    assert!(
        std::fs::read(&still).unwrap() == std::fs::read(&frame4).unwrap(),
        "frame 4 differs from t = 0.75"
    );
    let other = std::fs::read(frames.join("frame_00002.png")).unwrap();
    assert!(other != std::fs::read(&frame4).unwrap(), "the time moved nothing");
    // Another animation in the same directory is refused, not mixed in.
    let o = imp(&["animate", file, "-o", frames_dir, "--frames", "6"], "");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("another animation"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_turntable_frame_is_the_same_rendered_alone() {
    // The frames of a turntable share their bound and grid in memory: each
    // is still the image it is rendered alone.
    let dir = test_dir("turntable");
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/examples");
    let file = format!("{examples}/csg.imp");
    let (all, alone) = (dir.join("all"), dir.join("alone"));
    let anim = |out: &std::path::Path, extra: &[&str]| {
        let base = [
            "animate",
            &file,
            "-o",
            out.to_str().unwrap(),
            "--frames",
            "4",
            "--turntable",
            "90",
            "--size",
            "80x60",
        ];
        run_ok(&[&base[..], extra].concat());
    };
    anim(&all, &[]);
    let cache = dir.join("cache");
    anim(&alone, &["--frame", "3", "--cache", cache.to_str().unwrap()]);
    let frame = |d: &std::path::Path| std::fs::read(d.join("frame_00003.png")).unwrap();
    assert!(frame(&all) == frame(&alone), "frame 3 differs when rendered alone");
    // The cache changes no frame, so a run without it goes on in the same directory.
    anim(&alone, &[]);
    for k in 1..=4 {
        let name = format!("frame_0000{k}.png");
        assert!(
            std::fs::read(all.join(&name)).unwrap() == std::fs::read(alone.join(&name)).unwrap(),
            "{name}"
        );
    }
    assert!(
        std::fs::read(all.join("frame_00001.png")).unwrap() != frame(&all),
        "the turn moved nothing"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_camera_flags_frame_a_vm_model() {
    let dir = test_dir("camera");
    let model = dir.join("ball.vm");
    std::fs::write(&model, "# a ball\n_x var-x\n_y var-y\n_z var-z\nxx square _x\nyy square _y\nzz square _z\ns1 add xx yy\ns2 add s1 zz\nr sqrt s2\nhalf const 0.5\nf sub r half\n").unwrap();
    let model = model.to_str().unwrap();
    let hits = |extra: &[&str]| {
        let json = render_stats(model, "cam", "64x48", extra);
        json_number(&json, "hit_pixels").unwrap()
    };
    // The default view frames the ball, not the box: a disc most of the
    // image high. The flags move the camera.
    let framed = hits(&[]);
    let near = hits(&["--eye", "0,0,3", "--target", "0,0,0", "--fov", "15"]);
    let far = hits(&["--eye", "0,0,12"]);
    assert!(
        framed > 0.35 * 64.0 * 48.0 && near > framed && framed > 4.0 * far && far > 0.0,
        "{near} {framed} {far}"
    );
    // Orthographic, 2 * 0.5 high: the ball of radius 0.5 is a disc the
    // image's height across (24 pixels of radius) from any distance.
    for eye in ["0,0,3", "0,0,30"] {
        let disc = hits(&["--eye", eye, "--ortho", "0.5"]);
        assert!(
            (disc / (std::f64::consts::PI * 24.0 * 24.0) - 1.0).abs() < 0.03,
            "{eye}: {disc}"
        );
    }
    for (args, says) in [
        (vec!["--fov", "40"], "need --eye"),
        (vec!["--ortho", "1"], "need --eye"),
        (vec!["--ortho", "0", "--eye", "0,0,3"], "finite positive"),
        (
            vec!["--ortho", "1", "--fov", "30", "--eye", "0,0,3"],
            "exclude each other",
        ),
        (vec!["--eye", "1,2"], "three finite numbers"),
        (vec!["--eye", "0,0,3", "--target", "0,0,3"], "same point"),
        (vec!["--fov", "180", "--eye", "0,0,3"], "between 0 and 180"),
    ] {
        let out = dir.join("bad.png");
        let mut all = vec!["render", model, "-o", out.to_str().unwrap()];
        all.extend(args);
        let o = imp(&all, "");
        assert_eq!(o.status.code(), Some(2), "{all:?}");
        assert!(stderr(&o).contains(says), "{all:?}: {}", stderr(&o));
    }
    let _ = std::fs::remove_dir_all(&dir);
}
