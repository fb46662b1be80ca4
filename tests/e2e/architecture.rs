//! The layering of the source tree (ARCHITECTURE.md): no import cycle between the top-level
//! modules or between files, and no source file over 700 lines (test files aside). The dependencies are
//! read from the code (`crate::` and `super::` paths, outside comments and test modules).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Lines a source file may have.
const MAX_LINES: usize = 700;

/// Every `.rs` file below `dir`.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|x| x == "rs") {
            out.push(path);
        }
    }
}

/// The module path of a file below `src` (`metrics::mixture`; `crate` for lib.rs and main.rs).
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    match parts.as_slice() {
        [one] if one == "lib" || one == "main" => "crate".to_string(),
        _ => parts.join("::"),
    }
}

/// The code of a file without its comments and without its test module (by the style of
/// this tree, `#[cfg(test)] mod tests` at the end of the file).
fn code_of(text: &str) -> String {
    let text = match text.find("#[cfg(test)]\nmod tests") {
        Some(at) => &text[..at],
        None => text,
    };
    text.lines()
        .map(|line| match line.find("//") {
            Some(at) => &line[..at],
            None => line,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The paths that follow `prefix` (`crate::` or `super::`) in `code`, each expanded through
/// a `{...}` group one level deep: `super::{a, b::c}` gives `a` and `b::c`.
fn paths_after(code: &str, prefix: &str) -> Vec<String> {
    let mut out = Vec::new();
    let is_word = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == ':';
    for (at, _) in code.match_indices(prefix) {
        if code[..at].ends_with(|c: char| c.is_ascii_alphanumeric() || c == '_' || c == ':') {
            continue; // `self::super::` or part of a longer name
        }
        let rest = &code[at + prefix.len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let inner = &group[..group.find('}').unwrap_or(group.len())];
            out.extend(
                inner
                    .split(',')
                    .map(|p| p.trim().trim_start_matches('{').to_string())
                    .filter(|p| !p.is_empty()),
            );
        } else {
            let end = rest.find(|c: char| !is_word(c)).unwrap_or(rest.len());
            out.push(rest[..end].trim_end_matches(':').to_string());
        }
    }
    out
}

/// The longest prefix of `path` that is a module of the tree.
fn resolve(modules: &BTreeSet<String>, path: &str) -> Option<String> {
    let parts: Vec<&str> = path.split("::").collect();
    (1..=parts.len())
        .rev()
        .map(|n| parts[..n].join("::"))
        .find(|m| modules.contains(m))
}

/// A cycle of `graph`, if it has one, as the modules along it.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(node.to_string(), 1);
        stack.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            match state.get(next.as_str()) {
                Some(1) => {
                    let from = stack.iter().position(|m| m == next).unwrap();
                    let mut cycle = stack[from..].to_vec();
                    cycle.push(next.clone());
                    return Some(cycle);
                }
                Some(_) => {}
                None => {
                    if let Some(cycle) = visit(next, graph, state, stack) {
                        return Some(cycle);
                    }
                }
            }
        }
        stack.pop();
        state.insert(node.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for node in graph.keys() {
        if !state.contains_key(node)
            && let Some(cycle) = visit(node, graph, &mut state, &mut Vec::new())
        {
            return Some(cycle);
        }
    }
    None
}

/// The tree's modules and the code of each.
fn sources() -> BTreeMap<String, String> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files
        .iter()
        .map(|f| (module_of(&src, f), std::fs::read_to_string(f).unwrap()))
        .collect()
}

/// Which module uses which, by file, outside tests and comments.
fn file_graph(sources: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    let modules: BTreeSet<String> = sources.keys().cloned().collect();
    let mut graph = BTreeMap::new();
    for (module, text) in sources.iter().filter(|(m, _)| !m.ends_with("::tests")) {
        let code = code_of(text);
        let parent = module.rsplit_once("::").map(|(p, _)| p.to_string());
        let mut uses = BTreeSet::new();
        for path in paths_after(&code, "crate::") {
            uses.extend(resolve(&modules, &path));
        }
        if let Some(parent) = &parent {
            for path in paths_after(&code, "super::") {
                uses.extend(resolve(&modules, &format!("{parent}::{path}")));
            }
        }
        uses.remove(module);
        graph.insert(module.clone(), uses);
    }
    graph
}

#[test]
fn the_top_level_modules_have_no_import_cycle() {
    let graph = file_graph(&sources());
    let top = |m: &str| m.split("::").next().unwrap().to_string();
    let mut layers: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (module, uses) in &graph {
        let entry = layers.entry(top(module)).or_default();
        entry.extend(uses.iter().map(|u| top(u)).filter(|u| *u != top(module)));
    }
    // `crate` (lib.rs, main.rs) declares the modules and may name any of them.
    layers.remove("crate");
    for uses in layers.values_mut() {
        uses.remove("crate");
    }
    assert!(layers.len() > 10, "{layers:?}");
    assert_eq!(find_cycle(&layers), None);
}

#[test]
fn no_two_files_import_each_other_around_a_cycle() {
    let graph = file_graph(&sources());
    // A module's own files and the module that declares them (its mod.rs re-exports them).
    let related =
        |a: &str, b: &str| a.starts_with(&format!("{b}::")) || b.starts_with(&format!("{a}::"));
    let files: BTreeMap<String, BTreeSet<String>> = graph
        .iter()
        .filter(|(m, _)| *m != "crate")
        .map(|(m, uses)| {
            let uses = uses
                .iter()
                .filter(|u| *u != "crate" && !related(m, u))
                .cloned()
                .collect();
            (m.clone(), uses)
        })
        .collect();
    assert_eq!(find_cycle(&files), None);
}

#[test]
fn the_cycle_check_finds_a_cycle_and_reads_grouped_paths() {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    graph.insert("a".into(), ["b".to_string()].into());
    graph.insert("b".into(), ["c".to_string()].into());
    graph.insert("c".into(), ["a".to_string()].into());
    assert_eq!(
        find_cycle(&graph),
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
    graph.insert("c".into(), BTreeSet::new());
    assert_eq!(find_cycle(&graph), None);
    let code = "use super::{BagError, scene};\nuse crate::metrics::mixture::x; // crate::model\n";
    assert_eq!(paths_after(code, "super::"), ["BagError", "scene"]);
    assert_eq!(
        paths_after(&code_of(code), "crate::"),
        ["metrics::mixture::x"]
    );
}

#[test]
fn no_source_file_is_over_700_lines() {
    let long: Vec<(String, usize)> = sources()
        .iter()
        .filter(|(m, _)| !m.ends_with("::tests"))
        .map(|(m, text)| (m.clone(), text.lines().count()))
        .filter(|(_, n)| *n > MAX_LINES)
        .collect();
    assert!(long.is_empty(), "{long:?}");
}
