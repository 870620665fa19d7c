//! `imp mesh` as a user runs it: the files it writes are closed manifold
//! meshes in their formats, its statistics and messages, its refusals.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn imp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_imp"))
        .args(args)
        .output()
        .expect("imp runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A fresh directory for one test's files.
fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("imp-mesh-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

fn example(name: &str) -> String {
    format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Triangles as vertex numbers.
type Triangles = Vec<[usize; 3]>;

/// The triangles of a binary STL, its corners welded by their exact
/// coordinates (the mesh's shared vertices are written identically).
fn read_stl(path: &Path) -> Triangles {
    let bytes = std::fs::read(path).unwrap();
    let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
    assert_eq!(bytes.len(), 84 + 50 * n, "binary STL size");
    let mut ids: HashMap<[u32; 3], usize> = HashMap::new();
    (0..n)
        .map(|t| {
            let at = 84 + 50 * t + 12;
            std::array::from_fn(|k| {
                let p: [u32; 3] = std::array::from_fn(|c| {
                    let o = at + 12 * k + 4 * c;
                    u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap())
                });
                let next = ids.len();
                *ids.entry(p).or_insert(next)
            })
        })
        .collect()
}

/// The vertices and triangles of an OBJ.
fn read_obj(path: &Path) -> (Vec<[f64; 3]>, Triangles) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut v = Vec::new();
    let mut f = Vec::new();
    for line in text.lines() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => v.push(std::array::from_fn(|_| w.next().unwrap().parse().unwrap())),
            Some("f") => f.push(std::array::from_fn(|_| {
                let i: usize = w.next().unwrap().split("//").next().unwrap().parse().unwrap();
                i - 1
            })),
            _ => {}
        }
    }
    (v, f)
}

/// Every edge in exactly two triangles, run in opposite directions;
/// returns the Euler characteristic.
fn closed_euler(t: &Triangles) -> i64 {
    let mut edges: HashMap<(usize, usize), i32> = HashMap::new();
    let mut count: HashMap<(usize, usize), u32> = HashMap::new();
    for tri in t {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
            *count.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    assert!(!t.is_empty(), "no triangles");
    for (e, c) in &count {
        assert_eq!(*c, 2, "edge {e:?} in {c} triangles");
        assert_eq!(edges[e], 0, "edge {e:?} run the same way twice");
    }
    let mut used: Vec<usize> = t.iter().flatten().copied().collect();
    used.sort_unstable();
    used.dedup();
    used.len() as i64 - count.len() as i64 + t.len() as i64
}

fn json_number(json: &str, key: &str) -> f64 {
    let at = json
        .find(&format!("\"{key}\": "))
        .unwrap_or_else(|| panic!("{key} in {json}"))
        + key.len()
        + 4;
    let rest = &json[at..];
    let end = rest.find([',', '}']).unwrap();
    rest[..end].trim().parse().unwrap()
}

#[test]
fn a_sphere_in_each_format_is_closed_with_its_summary_and_stats() {
    let d = dir("formats");
    let stats = d.join("s.json");
    for ext in ["stl", "obj", "ply"] {
        let out = d.join(format!("sphere.{ext}"));
        let o = imp(&[
            "mesh",
            &example("sphere.imp"),
            "-o",
            out.to_str().unwrap(),
            "--resolution",
            "24",
            "--stats",
            stats.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let j = std::fs::read_to_string(&stats).unwrap();
        let triangles = json_number(&j, "triangles") as usize;
        let summary = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(summary.contains(&format!("{triangles} triangles")), "{summary}");
        assert!(j.contains("\"closed_manifold\": true"), "{j}");
        assert_eq!(json_number(&j, "euler"), 2.0);
        for key in [
            "vertices",
            "cell",
            "surface_cells",
            "interval_skips",
            "lipschitz",
            "mesh_s",
            "total_s",
            "volume",
        ] {
            json_number(&j, key);
        }
        match ext {
            "stl" => {
                let t = read_stl(&out);
                assert_eq!(t.len(), triangles);
                assert_eq!(closed_euler(&t), 2);
            }
            "obj" => {
                let (v, t) = read_obj(&out);
                assert_eq!(t.len(), triangles);
                assert_eq!(closed_euler(&t), 2);
                // On the unit sphere within a cell's diagonal.
                let h = json_number(&j, "cell");
                assert!(v
                    .iter()
                    .all(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs() < h * 1.8));
            }
            _ => {
                let bytes = std::fs::read(&out).unwrap();
                let end = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
                let header = String::from_utf8_lossy(&bytes[..end]).into_owned();
                let vertices = json_number(&j, "vertices") as usize;
                assert!(header.contains(&format!("element vertex {vertices}\n")), "{header}");
                assert!(
                    header.contains(&format!("element face {triangles}\n")) && header.contains("property float nx")
                );
                assert_eq!(bytes.len() - end, vertices * 24 + triangles * 13);
            }
        }
    }
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 4, "no temporary files left: {names:?}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_torus_the_csg_example_and_blobs_are_closed_manifolds() {
    let d = dir("shapes");
    let torus = write(
        &d,
        "torus.imp",
        "bounds [-1.5, -0.5, -1.5] .. [1.5, 0.5, 1.5];\nsurface torus(p, 1, 0.3);\n",
    );
    for (file, euler) in [
        (torus, Some(0)),
        (example("csg.imp"), None),
        (example("blobs_few.imp"), Some(2)),
    ] {
        let out = d.join("m.obj");
        let o = imp(&["mesh", &file, "-o", out.to_str().unwrap(), "--resolution", "40"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let (_, t) = read_obj(&out);
        let e = closed_euler(&t);
        if let Some(want) = euler {
            assert_eq!(e, want, "{file}");
        }
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn the_cell_flag_sets_the_cell_and_caps_close_a_cut_solid() {
    let d = dir("cell");
    let f = write(
        &d,
        "big.imp",
        "bounds [-1, -1, -1] .. [1, 1, 1];\nsurface length(p) - 1.2;\n",
    );
    let (out, stats) = (d.join("m.stl"), d.join("s.json"));
    let o = imp(&[
        "mesh",
        &f,
        "-o",
        out.to_str().unwrap(),
        "--cell",
        "0.1",
        "--stats",
        stats.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j = std::fs::read_to_string(&stats).unwrap();
    assert_eq!(json_number(&j, "cell"), 0.1);
    assert_eq!(closed_euler(&read_stl(&out)), 2);
    // The ball cut by the cube: between the two volumes.
    let v = json_number(&j, "volume");
    assert!(v > 4.0 / 3.0 * std::f64::consts::PI && v < 8.0, "{v}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn no_surface_gives_an_empty_mesh_and_a_warning() {
    let d = dir("empty");
    for (name, src, warning) in [
        ("none.imp", "surface length(p) + 1;\n", "no surface"),
        ("nan.imp", "surface sqrt(-1 - x * x);\n", "undefined"),
    ] {
        let f = write(&d, name, src);
        let out = d.join("m.stl");
        let o = imp(&["mesh", &f, "-o", out.to_str().unwrap(), "--resolution", "16"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert!(stderr(&o).contains(warning), "{}", stderr(&o));
        assert_eq!(std::fs::read(&out).unwrap().len(), 84, "an STL of no triangles");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bad_input_is_refused_with_a_message_and_exit_2() {
    let d = dir("bad");
    let f = write(&d, "s.imp", "surface length(p) - 1;\n");
    let out = d.join("m.stl");
    let o_ = out.to_str().unwrap();
    let missing = d.join("no/such/dir/m.stl");
    let stats_missing = d.join("no/s.json");
    // A source file named like a mesh: writing there would destroy it.
    let named_obj = write(&d, "in.obj", "surface length(p) - 1;\n");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["mesh", &f, "-o", "m.png"], ".stl, .obj or .ply"),
        (vec!["mesh", &f, "-o", "-"], ".stl, .obj or .ply"),
        (vec!["mesh", &f, "-o", o_, "--cell", "-1"], "--cell must be"),
        (vec!["mesh", &f, "-o", o_, "--cell", "1e-9"], "cells along an axis"),
        (vec!["mesh", &f, "-o", o_, "--resolution", "0"], "resolution"),
        (
            vec!["mesh", &f, "-o", o_, "--resolution", "8", "--cell", "0.1"],
            "cannot be used with",
        ),
        (vec!["mesh", &f, "-o", o_, "--lipschitz", "0"], "--lipschitz must be"),
        (vec!["mesh", &f, "-o", missing.to_str().unwrap()], "does not exist"),
        (
            vec!["mesh", &f, "-o", o_, "--stats", stats_missing.to_str().unwrap()],
            "does not exist",
        ),
        (vec!["mesh", &f, "-o", o_, "--stats", o_], "same file"),
        (vec!["mesh", &named_obj, "-o", &named_obj], "input file"),
        (vec!["mesh", "no-such-file.imp", "-o", o_], "no-such-file.imp"),
        (vec!["mesh", &f, "-o", o_, "--bounds", "1,1,1,0,0,0"], "bounds"),
    ];
    for (args, message) in cases {
        let o = imp(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(message), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    }
    assert!(!out.exists(), "nothing written");
    std::fs::remove_dir_all(&d).unwrap();
}
