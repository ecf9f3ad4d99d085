//! The engine's files import one another without a cycle, and its folders
//! form layers: each imports only from itself and the layers before it
//! (the order `lib.rs` describes). Read from the source text: every
//! `crate::` and `super::` path outside comments and test modules.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, lowest first; a file at the crate root is its own layer.
const LAYERS: [&str; 12] = [
    "base", "kernels", "gp", "hyper", "transfer", "mixture", "learning", "metrics", "export",
    "route", "planning", "advice",
];

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Every source file, as its path under `src/`, with its code: comments
/// and the `#[cfg(test)]` tail (the test module, last in every file) cut.
fn files() -> BTreeMap<String, String> {
    fn walk(dir: &Path, root: &Path, out: &mut BTreeMap<String, String>) {
        for entry in std::fs::read_dir(dir).expect("src is readable") {
            let path = entry.expect("a directory entry").path();
            if path.is_dir() {
                walk(&path, root, out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let rel = path
                    .strip_prefix(root)
                    .expect("under src")
                    .to_string_lossy()
                    .replace('\\', "/");
                // A file that only holds tests is no part of the layering.
                if rel.ends_with("/tests.rs") {
                    continue;
                }
                let text = std::fs::read_to_string(&path).expect("a readable file");
                let code = match text.find("#[cfg(test)]\nmod tests") {
                    Some(at) => &text[..at],
                    None => &text[..],
                };
                let code: String = code
                    .lines()
                    .filter(|l| !l.trim_start().starts_with("//"))
                    .collect::<Vec<_>>()
                    .join("\n");
                out.insert(rel, code);
            }
        }
    }
    let mut out = BTreeMap::new();
    let root = src();
    walk(&root, &root, &mut out);
    out
}

/// The module path of a file: `gp/exact.rs` is `["gp", "exact"]`,
/// `route/mod.rs` is `["route"]`, `lib.rs` is `[]`.
fn module_of(file: &str) -> Vec<String> {
    let trimmed = file.trim_end_matches(".rs");
    let mut parts: Vec<String> = trimmed.split('/').map(String::from).collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    parts
}

/// The file that defines the module path `segments` names, or its
/// longest prefix that is a file: `["gp", "exact", "GpModel"]` is
/// `gp/exact.rs`.
fn file_of(segments: &[String], files: &BTreeMap<String, String>) -> Option<String> {
    for len in (1..=segments.len()).rev() {
        let stem = segments[..len].join("/");
        for candidate in [format!("{stem}.rs"), format!("{stem}/mod.rs")] {
            if files.contains_key(&candidate) {
                return Some(candidate);
            }
        }
    }
    None
}

/// The files `code` (of the file at module path `here`) imports.
fn imports(here: &[String], code: &str, files: &BTreeMap<String, String>) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let bytes = code.as_bytes();
    for (start, prefix) in code
        .match_indices("crate::")
        .map(|(i, _)| (i, "crate::"))
        .chain(code.match_indices("super::").map(|(i, _)| (i, "super::")))
    {
        // `super::` inside a longer word (or after `crate::`) is not a root.
        if start > 0
            && (bytes[start - 1].is_ascii_alphanumeric()
                || bytes[start - 1] == b'_'
                || bytes[start - 1] == b':')
        {
            continue;
        }
        let mut base: Vec<String> = if prefix == "crate::" {
            Vec::new()
        } else {
            // `super` of `gp/exact.rs` is `gp`; of `route/mod.rs`, the root.
            let mut b = here.to_vec();
            b.pop();
            b
        };
        let rest = &code[start + prefix.len()..];
        let path: String = rest
            .chars()
            .take_while(|c| {
                c.is_alphanumeric()
                    || *c == '_'
                    || *c == ':'
                    || *c == '{'
                    || *c == '}'
                    || *c == ','
                    || *c == ' '
                    || *c == '\n'
            })
            .collect();
        // `a::b::{c, d::e}` names `a::b::c` and `a::b::d::e`.
        let (head, group) = match path.find('{') {
            Some(open) => {
                let close = path[open..].find('}').map_or(path.len(), |c| open + c);
                (&path[..open], Some(&path[open + 1..close]))
            }
            None => (path.split([' ', ',', '\n', '}']).next().unwrap_or(""), None),
        };
        base.extend(head.split("::").filter(|s| !s.is_empty()).map(String::from));
        let targets: Vec<Vec<String>> = match group {
            Some(items) => items
                .split(',')
                .map(|item| {
                    let mut t = base.clone();
                    t.extend(
                        item.trim()
                            .split("::")
                            .filter(|s| !s.is_empty() && *s != "self")
                            .map(String::from),
                    );
                    t
                })
                .collect(),
            None => vec![base],
        };
        for t in targets {
            if let Some(f) = file_of(&t, files) {
                out.insert(f);
            }
        }
    }
    out
}

/// Every file's imports of other files (a `mod.rs`'s own declarations of
/// its children are no import).
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let files = files();
    files
        .iter()
        .map(|(file, code)| {
            let here = module_of(file);
            let mut deps = imports(&here, code, &files);
            deps.remove(file);
            (file.clone(), deps)
        })
        .collect()
}

/// One cycle of `graph`, if it has any.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        Open,
        Done,
    }
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        marks: &mut BTreeMap<String, Mark>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        match marks.get(node) {
            Some(Mark::Done) => return None,
            Some(Mark::Open) => {
                let at = stack.iter().position(|s| s == node).unwrap_or(0);
                let mut cycle = stack[at..].to_vec();
                cycle.push(node.to_string());
                return Some(cycle);
            }
            None => {}
        }
        marks.insert(node.to_string(), Mark::Open);
        stack.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, graph, marks, stack) {
                return Some(c);
            }
        }
        stack.pop();
        marks.insert(node.to_string(), Mark::Done);
        None
    }
    let mut marks = BTreeMap::new();
    for node in graph.keys() {
        if let Some(c) = visit(node, graph, &mut marks, &mut Vec::new()) {
            return Some(c);
        }
    }
    None
}

fn layer_of(file: &str) -> Option<usize> {
    let top = file.split('/').next()?.trim_end_matches(".rs");
    LAYERS.iter().position(|l| *l == top)
}

#[test]
fn no_file_imports_a_file_that_imports_it_back() {
    let graph = graph();
    // The graph is read at all: the engine's central files import others.
    assert!(graph["mixture/mstgpr.rs"].contains("transfer/prior.rs"));
    assert!(graph["gp/exact.rs"].contains("kernels/kernel.rs"));
    // A `mod.rs` names its children; only what the others import counts.
    let without_folders: BTreeMap<String, BTreeSet<String>> = graph
        .iter()
        .filter(|(f, _)| !f.ends_with("mod.rs") && f.as_str() != "lib.rs")
        .map(|(f, deps)| {
            (
                f.clone(),
                deps.iter()
                    .filter(|d| !d.ends_with("mod.rs") && d.as_str() != "lib.rs")
                    .cloned()
                    .collect(),
            )
        })
        .collect();
    assert_eq!(find_cycle(&without_folders), None, "an import cycle");
}

#[test]
fn each_layer_imports_only_itself_and_the_layers_before_it() {
    let mut upward = Vec::new();
    for (file, deps) in graph() {
        let Some(from) = layer_of(&file) else {
            continue;
        };
        for dep in deps {
            if let Some(to) = layer_of(&dep)
                && to > from
            {
                upward.push(format!("{file} -> {dep}"));
            }
        }
    }
    assert!(upward.is_empty(), "imports up the layers: {upward:#?}");
    // Every folder and root file is one of the layers.
    for file in files().keys() {
        assert!(
            file == "lib.rs" || layer_of(file).is_some(),
            "{file} is in no layer"
        );
    }
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let graph: BTreeMap<String, BTreeSet<String>> = [
        ("a.rs", vec!["b.rs"]),
        ("b.rs", vec!["c.rs"]),
        ("c.rs", vec!["a.rs"]),
    ]
    .into_iter()
    .map(|(f, d)| (f.to_string(), d.into_iter().map(String::from).collect()))
    .collect();
    assert_eq!(
        find_cycle(&graph),
        Some(
            vec!["a.rs", "b.rs", "c.rs", "a.rs"]
                .into_iter()
                .map(String::from)
                .collect()
        )
    );
}
