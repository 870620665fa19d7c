//! The documentation against the binary: docs/cli.md names every flag that
//! `--help` lists and every JSON key the commands print, README.md's set-up
//! commands and tutorial run as written, and the docs' relative links lead
//! somewhere.
//!
//! The tutorial's steps are marked in README.md by HTML comments, which a
//! reader of the rendered page does not see:
//! - `<!-- tutorial: file NAME -->` before a fenced block: the block is the
//!   file NAME;
//! - `<!-- tutorial: edit NAME: FROM => TO -->`: the edit the text asks for;
//! - `<!-- tutorial: exit N -->` before a `sh` block: its commands exit N
//!   (else 0).
//!
//! Every other `sh` block under the tutorial's heading is a list of `imp`
//! commands, and a `text` block right after one is what its last command
//! prints (stdout, then stderr).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const IMP: &str = env!("CARGO_BIN_EXE_imp");

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn read(relative: &str) -> String {
    std::fs::read_to_string(root().join(relative)).unwrap_or_else(|e| panic!("{relative}: {e}"))
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn imp_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(IMP)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("imp runs")
}

/// A temporary directory, removed on drop (also when a test fails).
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("imp-docs-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The subcommands that `imp help` lists (without `help` itself).
fn subcommands() -> Vec<String> {
    let o = imp_in(root(), &["help"]);
    assert_eq!(o.status.code(), Some(0), "imp help: {}", text(&o.stderr));
    let help = text(&o.stdout);
    let commands: Vec<String> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect();
    assert!(commands.len() >= 6, "imp help lists too few commands:\n{help}");
    commands
}

/// The long flags (`--name`) of the option lines of `imp ARGS --help`.
fn long_flags(args: &[&str]) -> BTreeSet<String> {
    let mut all = args.to_vec();
    all.push("--help");
    let o = imp_in(root(), &all);
    assert_eq!(o.status.code(), Some(0), "imp {all:?}: {}", text(&o.stderr));
    let help = text(&o.stdout);
    let flags: BTreeSet<String> = help
        .lines()
        .map(str::trim_start)
        .filter(|l| l.starts_with('-'))
        .filter_map(|l| {
            l.split(|c: char| c.is_whitespace() || c == ',')
                .find(|w| w.starts_with("--") && w.len() > 2)
        })
        .map(str::to_string)
        .collect();
    assert!(flags.contains("--help"), "no flags found in:\n{help}");
    flags
}

/// The `--name` words of `doc`.
fn flags_in(doc: &str) -> BTreeSet<String> {
    let bytes = doc.as_bytes();
    let mut found = BTreeSet::new();
    let mut i = 0;
    while let Some(at) = doc[i..].find("--") {
        let start = i + at;
        let mut end = start + 2;
        while end < bytes.len()
            && (bytes[end].is_ascii_lowercase() || bytes[end].is_ascii_digit() || bytes[end] == b'-')
        {
            end += 1;
        }
        let before_ok = start == 0 || !(bytes[start - 1].is_ascii_alphanumeric() || bytes[start - 1] == b'-');
        if before_ok && end > start + 2 && bytes[start + 2].is_ascii_lowercase() {
            found.insert(doc[start..end].to_string());
        }
        i = end.max(start + 2);
    }
    found
}

/// Whether `word` occurs in `doc` with no letter, digit or `_` on either side.
fn has_word(doc: &str, word: &str) -> bool {
    let word_char = |c: char| c.is_ascii_alphanumeric() || c == '_';
    doc.match_indices(word).any(|(at, _)| {
        let before = doc[..at].chars().next_back();
        let after = doc[at + word.len()..].chars().next();
        !before.is_some_and(word_char) && !after.is_some_and(word_char)
    })
}

#[test]
fn cli_md_lists_every_command_and_every_flag_of_the_binary() {
    let doc = read("docs/cli.md");
    let documented = flags_in(&doc);
    let mut missing = Vec::new();
    let mut known = long_flags(&[]);
    for flag in &known {
        if !documented.contains(flag) {
            missing.push(format!("imp {flag}"));
        }
    }
    for command in subcommands() {
        if !doc.contains(&format!("## `imp {command}`")) {
            missing.push(format!("the section ## `imp {command}`"));
        }
        let section = doc.split(&format!("## `imp {command}`")).nth(1).unwrap_or("");
        let section = section.split("\n## ").next().unwrap_or("");
        for flag in long_flags(&[&command]) {
            // Each command's own flags in its own section; --help is general.
            if flag != "--help" && !flags_in(section).contains(&flag) {
                missing.push(format!("imp {command} {flag}"));
            }
            known.insert(flag);
        }
    }
    assert!(
        missing.is_empty(),
        "docs/cli.md does not mention: {}",
        missing.join(", ")
    );
    let unknown: Vec<&String> = documented.difference(&known).collect();
    assert!(
        unknown.is_empty(),
        "docs/cli.md names flags that no command has: {unknown:?}"
    );
}

/// The keys of a JSON text (every string followed by `:`, nested objects'
/// included).
fn json_keys(json: &str) -> BTreeSet<String> {
    let mut keys = BTreeSet::new();
    let mut chars = json.chars().peekable();
    while let Some(c) = chars.next() {
        if c != '"' {
            continue;
        }
        let mut s = String::new();
        while let Some(c) = chars.next() {
            match c {
                '\\' => {
                    chars.next();
                }
                '"' => break,
                c => s.push(c),
            }
        }
        while chars.next_if(|c| c.is_whitespace()).is_some() {}
        if chars.peek() == Some(&':') {
            keys.insert(s);
        }
    }
    keys
}

#[test]
fn cli_md_names_every_json_key_of_check_bench_and_render() {
    let doc = read("docs/cli.md");
    let dir = TempDir::new("json");
    let (png, stats) = (dir.0.join("out.png"), dir.0.join("stats.json"));
    // Words of a command line, with EXAMPLE/ for the examples' directory.
    let words = |line: &str| -> Vec<String> {
        line.split_whitespace()
            .map(|w| match w.strip_prefix("EXAMPLE/") {
                Some(name) => root().join("examples").join(name).to_string_lossy().into_owned(),
                None => w.to_string(),
            })
            .collect()
    };
    let mut render = words("render EXAMPLE/sphere.imp --size 32x24 -o");
    render.push(png.to_string_lossy().into_owned());
    render.push("--stats".into());
    render.push(stats.to_string_lossy().into_owned());
    let mut mesh = words("mesh EXAMPLE/sphere.imp --resolution 8 -o");
    mesh.push(dir.0.join("out.stl").to_string_lossy().into_owned());
    mesh.push("--stats".into());
    mesh.push(stats.to_string_lossy().into_owned());
    let runs: Vec<(Vec<String>, Option<&Path>)> = vec![
        (words("check --json --samples 100 EXAMPLE/sphere.imp"), None),
        // An unbounded bound names its culprit: `unbounded_at`'s keys.
        (words("check --json --samples 100 EXAMPLE/lipschitz.imp"), None),
        (words("check --json no-such-file.imp"), None),
        (words("bench --json --points 64 EXAMPLE/sphere.imp"), None),
        (render, Some(&stats)),
        (mesh, Some(&stats)),
    ];
    let mut missing = BTreeSet::new();
    for (args, file) in &runs {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = imp_in(&dir.0, &args);
        let json = match file {
            Some(f) => std::fs::read_to_string(f).unwrap_or_else(|e| panic!("imp {args:?}: {e}: {}", text(&o.stderr))),
            None => text(&o.stdout),
        };
        let keys = json_keys(&json);
        assert!(keys.len() >= 2, "imp {args:?} printed no JSON object: {json}");
        for key in keys {
            if !has_word(&doc, &key) {
                missing.insert(key);
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs/cli.md does not name the JSON keys {missing:?}"
    );
}

/// The lines of README.md's section whose heading starts with `heading`.
fn readme_section(readme: &str, heading: &str) -> Vec<String> {
    let lines: Vec<String> = readme
        .lines()
        .skip_while(|l| !l.starts_with(heading))
        .skip(1)
        .take_while(|l| !l.starts_with("## "))
        .map(str::to_string)
        .collect();
    assert!(!lines.is_empty(), "README.md has no section `{heading}`");
    lines
}

/// The fenced blocks of `lines`: (tag, body), in order.
fn fenced(lines: &[String]) -> Vec<(String, String)> {
    let mut blocks = Vec::new();
    let mut open: Option<(String, String)> = None;
    for l in lines {
        match (&mut open, l.strip_prefix("```")) {
            (None, Some(tag)) => open = Some((tag.trim().to_string(), String::new())),
            (Some(_), Some(_)) => blocks.push(open.take().unwrap()),
            (Some((_, body)), None) => {
                body.push_str(l);
                body.push('\n');
            }
            (None, None) => {}
        }
    }
    assert!(open.is_none(), "a fenced block is not closed");
    blocks
}

#[test]
fn the_readme_set_up_commands_are_what_ci_runs_and_render_an_example() {
    let readme = read("README.md");
    let install = readme_section(&readme, "## Install");
    let commands: Vec<String> = fenced(&install)
        .into_iter()
        .filter(|(tag, _)| tag == "sh")
        .flat_map(|(_, body)| {
            body.lines()
                .map(|l| l.split(" #").next().unwrap().trim().to_string())
                .collect::<Vec<_>>()
        })
        .collect();
    let render = "cargo run --release -- render examples/barth_sextic.imp -o barth.png";
    let test = "cargo test --release --lib --tests";
    for c in [render, test, "cargo install --path ."] {
        assert!(
            commands.iter().any(|l| l == c),
            "README.md's Install section lacks `{c}`: {commands:?}"
        );
    }
    let ci = read(".ci/run");
    assert!(ci.lines().any(|l| l.trim() == test), ".ci/run does not run `{test}`");
    // The render, as `cargo run --release --` runs it, from a copy of the
    // repository's layout (so that barth.png is not written into it).
    let dir = TempDir::new("setup");
    std::os::unix::fs::symlink(root().join("examples"), dir.0.join("examples")).unwrap();
    let args: Vec<&str> = render.split_whitespace().skip(4).collect();
    let o = imp_in(&dir.0, &args);
    assert_eq!(o.status.code(), Some(0), "imp {args:?}: {}", text(&o.stderr));
    let png = std::fs::read(dir.0.join("barth.png")).expect("barth.png written");
    assert!(png.starts_with(b"\x89PNG"), "barth.png is a PNG");
}

/// One step of the tutorial.
#[derive(Debug)]
enum Step {
    Write {
        name: String,
        body: String,
    },
    Edit {
        name: String,
        from: String,
        to: String,
    },
    Run {
        commands: Vec<String>,
        exit: i32,
        prints: Option<String>,
    },
}

/// The tutorial's steps, in order.
fn tutorial_steps(lines: &[String]) -> Vec<Step> {
    let mut steps = Vec::new();
    let (mut file, mut exit) = (None::<String>, 0);
    let mut i = 0;
    while i < lines.len() {
        let l = lines[i].trim();
        if let Some(d) = l.strip_prefix("<!-- tutorial:").and_then(|d| d.strip_suffix("-->")) {
            let d = d.trim();
            if let Some(name) = d.strip_prefix("file ") {
                file = Some(name.trim().to_string());
            } else if let Some(n) = d.strip_prefix("exit ") {
                exit = n.trim().parse().expect("an exit code");
            } else if let Some(edit) = d.strip_prefix("edit ") {
                let (name, change) = edit.split_once(": ").expect("edit NAME: FROM => TO");
                let (from, to) = change.split_once(" => ").expect("edit NAME: FROM => TO");
                steps.push(Step::Edit {
                    name: name.trim().to_string(),
                    from: from.to_string(),
                    to: to.to_string(),
                });
            } else {
                panic!("unknown tutorial directive: {l}");
            }
            i += 1;
            continue;
        }
        if let Some(tag) = l.strip_prefix("```") {
            let end = (i + 1..lines.len())
                .find(|&j| lines[j].trim_start().starts_with("```"))
                .expect("a closed block");
            let body: String = lines[i + 1..end].iter().map(|b| format!("{b}\n")).collect();
            match (file.take(), tag.trim()) {
                (Some(name), _) => steps.push(Step::Write { name, body }),
                (None, "sh") => {
                    let commands = body
                        .lines()
                        .map(str::trim)
                        .filter(|c| !c.is_empty() && !c.starts_with('#'))
                        .map(str::to_string)
                        .collect();
                    steps.push(Step::Run {
                        commands,
                        exit,
                        prints: None,
                    });
                    exit = 0;
                }
                (None, "text") => match steps.last_mut() {
                    Some(Step::Run { prints: p @ None, .. }) => *p = Some(body),
                    _ => panic!("a text block in the tutorial follows no command: {body}"),
                },
                (None, other) => panic!("a `{other}` block in the tutorial is neither a file nor commands"),
            }
            i = end + 1;
            continue;
        }
        i += 1;
    }
    steps
}

#[test]
fn the_readme_tutorial_runs_as_written() {
    let readme = read("README.md");
    let steps = tutorial_steps(&readme_section(&readme, "## Tutorial"));
    let dir = TempDir::new("tutorial");
    let display = std::env::var_os("DISPLAY").is_some_and(|d| !d.is_empty());
    let mut ran = BTreeSet::new();
    for step in &steps {
        match step {
            Step::Write { name, body } => std::fs::write(dir.0.join(name), body).unwrap(),
            Step::Edit { name, from, to } => {
                let path = dir.0.join(name);
                let old = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("edit of {name}: {e}"));
                assert_eq!(
                    old.matches(from.as_str()).count(),
                    1,
                    "`{from}` is not once in {name}:\n{old}"
                );
                std::fs::write(&path, old.replace(from.as_str(), to)).unwrap();
            }
            Step::Run { commands, exit, prints } => {
                let mut last = None;
                for command in commands {
                    let words: Vec<&str> = command.split_whitespace().collect();
                    assert_eq!(words[0], "imp", "the tutorial runs only imp: `{command}`");
                    assert!(
                        !command.contains(['"', '\'', '|', '>', '<', '$']),
                        "a plain command: `{command}`"
                    );
                    let mut args = words[1..].to_vec();
                    if args[0] == "view" {
                        if !display {
                            eprintln!("note: DISPLAY is not set; `{command}` skipped");
                            ran.insert(format!("{}:{exit}", args[0]));
                            continue;
                        }
                        args.extend(["--quit-after", "1"]);
                    }
                    let o = imp_in(&dir.0, &args);
                    assert_eq!(
                        o.status.code(),
                        Some(*exit),
                        "`{command}` exits {:?}, the tutorial says {exit}:\n{}{}",
                        o.status.code(),
                        text(&o.stdout),
                        text(&o.stderr)
                    );
                    if let Some(out) = args.iter().position(|a| *a == "-o").map(|k| args[k + 1]) {
                        // `imp animate` writes into a directory.
                        let out = match args[0] {
                            "animate" => format!("{out}/animation.png"),
                            _ => out.to_string(),
                        };
                        let png = std::fs::read(dir.0.join(&out)).unwrap_or_else(|e| panic!("`{command}`: {out}: {e}"));
                        assert!(png.starts_with(b"\x89PNG"), "`{command}` wrote a PNG");
                    }
                    ran.insert(format!("{}:{exit}", args[0]));
                    last = Some(o);
                }
                if let (Some(expected), Some(o)) = (prints, &last) {
                    let printed = format!("{}{}", text(&o.stdout), text(&o.stderr));
                    assert_eq!(
                        printed.trim_end(),
                        expected.trim_end(),
                        "`{}` prints another text than README.md shows",
                        commands.last().unwrap()
                    );
                }
            }
        }
    }
    // The tutorial keeps its five steps: a file, check, render, view, and a mistake.
    assert!(
        matches!(steps.first(), Some(Step::Write { .. })),
        "the tutorial starts by writing a file"
    );
    for want in ["check:0", "render:0", "view:0", "check:2"] {
        assert!(
            ran.contains(want),
            "the tutorial has no `imp {want}` step (command:exit): {ran:?}"
        );
    }
}

/// GitHub's anchor of a heading: lower case, punctuation dropped, spaces as `-`.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

fn anchors(doc: &str) -> BTreeSet<String> {
    let mut fenced = false;
    doc.lines()
        .filter(|l| {
            if l.starts_with("```") {
                fenced = !fenced;
            }
            !fenced && l.starts_with('#')
        })
        .map(|l| anchor(l.trim_start_matches('#')))
        .collect()
}

#[test]
fn the_docs_relative_links_and_images_exist() {
    let mut broken = Vec::new();
    for doc in [
        "README.md",
        "BENCHMARKS.md",
        "docs/cli.md",
        "docs/rendering.md",
        "docs/language.md",
        "docs/farms.md",
    ] {
        let text = read(doc);
        let base = root().join(doc).parent().unwrap().to_path_buf();
        for (at, _) in text.match_indices("](") {
            let rest = &text[at + 2..];
            let Some(end) = rest.find(')') else { continue };
            let target = &rest[..end];
            if target.contains("://") || target.is_empty() {
                continue;
            }
            let (path, fragment) = target.split_once('#').unwrap_or((target, ""));
            let file = if path.is_empty() {
                root().join(doc)
            } else {
                base.join(path)
            };
            if !file.exists() {
                broken.push(format!("{doc}: {target}"));
            } else if !fragment.is_empty() && !anchors(&std::fs::read_to_string(&file).unwrap()).contains(fragment) {
                broken.push(format!("{doc}: {target} (no such heading)"));
            }
        }
    }
    assert!(broken.is_empty(), "broken links: {broken:?}");
}
