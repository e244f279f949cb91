//! The crate's module graph is layered: each module uses only modules below it in
//! [`LAYERS`], and the files of each folder module form no cycle among themselves. A new
//! `crate::` path that reaches up a layer fails here, naming the file and the module.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The crate's top-level modules, lowest first: geometry, numbers and files as outputs
/// write them, the robots' motion, the
/// controllers (plain data in and out), sensing, the checked world, line of sight, metrics
/// of a frame,
/// rapier's world, the run (the step and its schedules), the observers (navigation
/// metrics, the summary, the recorder), the evaluation, and the bench at the top (the CLI,
/// `main.rs`, is above them all).
const LAYERS: &[&str] = &[
    "geom",
    "text",
    "files",
    "kinematics",
    "controller",
    "sensing",
    "world",
    "sight",
    "metrics",
    "physics",
    "sim",
    "navigation",
    "summary",
    "record",
    "eval",
    "bench",
];

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The file's code without its comments (line comments, doc comments included: a doc
/// link to a higher module is no import) and without its unit tests (from its
/// `#[cfg(test)]` on: a test may use what it checks against).
fn code(text: &str) -> String {
    text.lines()
        .take_while(|l| *l != "#[cfg(test)]")
        .map(|l| match l.find("//") {
            // A `//` inside a string literal (a URL) is rare here; a quote before it keeps
            // the line whole.
            Some(k) if !l[..k].contains('"') => &l[..k],
            _ => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The identifiers that follow `prefix` in `code` (`crate::` -> `sim`, `world`, ...),
/// braces expanded (`crate::{a, b::c}` -> `a`, `b`).
fn paths_after(code: &str, prefix: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(k) = rest.find(prefix) {
        // Not the tail of a longer path (`super::super::` is one reference).
        let before = rest[..k].chars().last();
        rest = &rest[k + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        if let Some(inner) = rest.strip_prefix('{') {
            let end = inner.find('}').unwrap_or(inner.len());
            for part in inner[..end].split(',') {
                let name = part.trim().split("::").next().unwrap_or("").trim();
                if !name.is_empty() {
                    out.insert(name.to_owned());
                }
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.insert(name);
            }
        }
    }
    out
}

#[test]
fn every_module_uses_only_the_layers_below_it() {
    let src = common::root().join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    files.sort();
    let layer = |m: &str| LAYERS.iter().position(|l| *l == m);
    let mut wrong = Vec::new();
    let mut tops = BTreeSet::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_owned();
        if top == "main" || top == "lib" {
            continue;
        }
        tops.insert(top.clone());
        let at = layer(&top).unwrap_or_else(|| {
            panic!(
                "src/{}: module {top} is in no layer of tests/layers.rs",
                rel.display()
            )
        });
        let text = std::fs::read_to_string(f).unwrap();
        for used in paths_after(&code(&text), "crate::") {
            if used == top || used == "self" {
                continue;
            }
            match layer(&used) {
                Some(u) if u < at => {}
                _ => wrong.push(format!(
                    "src/{}: {top} uses crate::{used}, which is not below it",
                    rel.display()
                )),
            }
        }
    }
    assert!(wrong.is_empty(), "upward imports:\n{}", wrong.join("\n"));
    // Every layer is a module, so the list stays the crate's.
    for l in LAYERS {
        assert!(tops.contains(*l), "layer {l} is no module of src/");
    }
}

#[test]
fn the_files_of_each_folder_module_form_no_cycle() {
    let src = common::root().join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    // Folder module -> file module -> sibling file modules it uses.
    let mut graphs: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let parts: Vec<String> = rel
            .components()
            .map(|c| {
                c.as_os_str()
                    .to_string_lossy()
                    .trim_end_matches(".rs")
                    .to_owned()
            })
            .collect();
        if parts.len() != 2 {
            continue;
        }
        let (folder, file) = (&parts[0], &parts[1]);
        let text = code(&std::fs::read_to_string(f).unwrap());
        let mut uses = paths_after(&text, &format!("crate::{folder}::"));
        if file != "mod" {
            uses.extend(paths_after(&text, "super::"));
        }
        let g = graphs.entry(folder.clone()).or_default();
        g.entry(file.clone()).or_default().extend(uses);
    }
    for (folder, g) in &graphs {
        let files: BTreeSet<&String> = g.keys().collect();
        // Only sibling files count (items of mod.rs itself are the folder's interface).
        let edges = |m: &String| -> Vec<&String> {
            g[m].iter()
                .filter(|u| *u != m && *u != "mod" && files.contains(u))
                .collect()
        };
        // Depth-first search for a cycle among the non-mod files.
        fn visit<'a>(
            m: &'a String,
            edges: &dyn Fn(&String) -> Vec<&'a String>,
            state: &mut BTreeMap<&'a String, u8>,
            path: &mut Vec<&'a String>,
        ) -> Option<Vec<String>> {
            match state.get(m) {
                Some(2) => return None,
                Some(1) => {
                    let from = path.iter().position(|p| *p == m).unwrap();
                    return Some(path[from..].iter().map(|s| s.to_string()).collect());
                }
                _ => {}
            }
            state.insert(m, 1);
            path.push(m);
            for u in edges(m) {
                if let Some(c) = visit(u, edges, state, path) {
                    return Some(c);
                }
            }
            path.pop();
            state.insert(m, 2);
            None
        }
        let mut state = BTreeMap::new();
        for m in g.keys().filter(|m| *m != "mod") {
            let mut path = Vec::new();
            if let Some(cycle) = visit(m, &edges, &mut state, &mut path) {
                panic!(
                    "src/{folder}/: the files {} use each other in a cycle",
                    cycle.join(" -> ")
                );
            }
        }
    }
}

#[test]
fn the_checks_see_an_upward_import() {
    // The parser finds what an upward import looks like, so the test above can fail.
    let found = paths_after(
        &code(
            "use crate::{sim::Frame, world};\n// crate::eval in a comment\nlet x = crate::eval::fmt_num(1.0);",
        ),
        "crate::",
    );
    assert_eq!(
        found,
        ["eval", "sim", "world"]
            .map(str::to_owned)
            .into_iter()
            .collect()
    );
}

/// Files by concern: no source file of the crate reaches 800 lines (split a module that
/// grows past it by what its parts do, as `controller/game/` is).
#[test]
fn no_source_file_reaches_800_lines() {
    let mut files = Vec::new();
    sources(&common::root().join("src"), &mut files);
    assert!(files.len() > 20, "found only {} source files", files.len());
    let long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let lines = std::fs::read_to_string(f).unwrap().lines().count();
            (lines >= 800).then(|| format!("{} ({lines} lines)", f.display()))
        })
        .collect();
    assert!(long.is_empty(), "files of 800 lines or more: {long:?}");
}
