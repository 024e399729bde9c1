//! `cargo xtask modules`: the file-level import graph of each crate (which source file names
//! which other module through `crate::…`), and its circles: files that import each other,
//! directly or round a loop. A lower module must never name a higher one (rust-analyzer's
//! layering); the check is textual, like `plant-free`, so xtask needs only cargo.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use crate::root;

/// The crates held to no circles, and those whose circles are only reported.
const CHECKED: [&str; 5] = ["core/src", "firmware-sim/src", "firmware/src", "host-trainer/src", "xtask/src"];
const REPORTED: [&str; 0] = [];

/// Module path of each `.rs` file under `src` (`a/b.rs` and `a/b/mod.rs` are `a::b`; `lib.rs`,
/// `main.rs` and `bin/…` are the crate root).
fn modules(src: &Path) -> Result<BTreeMap<String, String>, String> {
    let mut out = BTreeMap::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            if path.extension().is_none_or(|x| x != "rs") {
                continue;
            }
            let rel = path.strip_prefix(src).map_err(|e| e.to_string())?.with_extension("");
            let parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
            let name = match parts.as_slice() {
                [only] if only == "lib" || only == "main" => String::new(),
                [first, ..] if first == "bin" => String::new(),
                [init @ .., last] if last == "mod" => init.join("::"),
                all => all.join("::"),
            };
            let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            out.entry(name).or_insert_with(String::new).push_str(&text);
        }
    }
    Ok(out)
}

/// The `crate::a::b…` paths a source text names outside comments, with `use crate::{a, b}`
/// groups expanded; `super::…` paths come back with a leading `super`.
fn named_paths(text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let word = |c: char| c.is_alphanumeric() || c == '_';
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        for root in ["crate::", "super::"] {
            let mut rest = code;
            while let Some(at) = rest.find(root) {
                let before = rest[..at].chars().next_back();
                rest = &rest[at + root.len()..];
                if before.is_some_and(|c| word(c) || c == ':') {
                    continue;
                }
                let lead: Vec<String> = if root == "super::" { vec!["super".into()] } else { Vec::new() };
                if let Some(group) = rest.strip_prefix('{') {
                    let inner = group.split('}').next().unwrap_or("");
                    for item in inner.split(',') {
                        let seg: Vec<String> = item.trim().split("::").map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
                        if !seg.is_empty() {
                            out.push(lead.iter().cloned().chain(seg).collect());
                        }
                    }
                    continue;
                }
                let path: String = rest.chars().take_while(|c| word(*c) || *c == ':').collect();
                let seg: Vec<String> = path.split("::").filter(|s| !s.is_empty()).map(str::to_string).collect();
                if !seg.is_empty() {
                    out.push(lead.into_iter().chain(seg).collect());
                }
            }
        }
    }
    out
}

/// Edges from each module to the modules it names (the longest module prefix of each path).
fn graph(mods: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (name, text) in mods {
        let edges = g.entry(name.clone()).or_default();
        for mut path in named_paths(text) {
            if path.first().is_some_and(|p| p == "super") {
                // Relative to the parent module (a module's own `mod.rs` is its parent's file).
                let parent: Vec<String> = name.split("::").filter(|s| !s.is_empty()).map(str::to_string).collect();
                let parent = &parent[..parent.len().saturating_sub(1)];
                path = parent.iter().cloned().chain(path.into_iter().skip(1)).collect();
            }
            let target = (1..=path.len()).rev().map(|n| path[..n].join("::")).find(|p| mods.contains_key(p));
            // A module naming its own children (or itself) is not an import across files.
            if let Some(t) = target
                && t != *name
                && !t.starts_with(&format!("{name}::"))
                && !name.is_empty()
            {
                edges.insert(t);
            }
        }
    }
    g
}

/// Strongly connected components with more than one module (Tarjan's algorithm).
fn circles(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct T<'g> {
        g: &'g BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'g str, usize>,
        low: BTreeMap<&'g str, usize>,
        stack: Vec<&'g str>,
        on: BTreeSet<&'g str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'g>(t: &mut T<'g>, v: &'g str) {
        let i = t.index.len();
        t.index.insert(v, i);
        t.low.insert(v, i);
        t.stack.push(v);
        t.on.insert(v);
        for w in t.g.get(v).into_iter().flatten() {
            let w = w.as_str();
            if !t.index.contains_key(w) {
                visit(t, w);
                let lw = t.low[w];
                let lv = t.low.get_mut(v).expect("visited");
                *lv = (*lv).min(lw);
            } else if t.on.contains(w) {
                let iw = t.index[w];
                let lv = t.low.get_mut(v).expect("visited");
                *lv = (*lv).min(iw);
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                t.out.push(comp);
            }
        }
    }
    let mut t = T { g, index: BTreeMap::new(), low: BTreeMap::new(), stack: Vec::new(), on: BTreeSet::new(), out: Vec::new() };
    for v in g.keys() {
        if !t.index.contains_key(v.as_str()) {
            visit(&mut t, v.as_str());
        }
    }
    t.out
}

/// `cargo xtask modules`: fails on a circle in a checked crate, reports the others.
pub fn check() -> Result<(), String> {
    eprintln!("xtask: module import circles (a file that names another file's module, round a loop)");
    let mut failures = Vec::new();
    for (src, enforced) in CHECKED.iter().map(|s| (s, true)).chain(REPORTED.iter().map(|s| (s, false))) {
        let found = circles(&graph(&modules(&root().join(src))?));
        let listed: Vec<String> = found.iter().map(|c| c.join(" ↔ ")).collect();
        match (found.is_empty(), enforced) {
            (true, _) => println!("modules {src}: no circles"),
            (false, true) => failures.push(format!("{src}: {}", listed.join("; "))),
            (false, false) => println!("modules {src}: {} circles (reported, not enforced): {}", found.len(), listed.join("; ")),
        }
    }
    if failures.is_empty() { Ok(()) } else { Err(format!("module import circles: {}", failures.join("; "))) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_two_file_circle_is_found_and_a_layered_graph_is_not() {
        let mut m = BTreeMap::new();
        m.insert(String::new(), "mod a; mod b; mod c;".to_string());
        m.insert("a".into(), "use crate::b::Thing;\n// crate::c in a comment".into());
        m.insert("b".into(), "fn f() { crate::a::g() }".into());
        m.insert("c".into(), "use crate::{a, b::X};".into());
        assert_eq!(circles(&graph(&m)), vec![vec!["a".to_string(), "b".to_string()]]);
        m.insert("b".into(), "fn f() {}".into());
        assert!(circles(&graph(&m)).is_empty());
        assert_eq!(named_paths("use crate::{x::y, z};"), vec![vec!["x".to_string(), "y".to_string()], vec!["z".to_string()]]);
        // `super::` from a nested module names its sibling.
        let mut n = BTreeMap::new();
        n.insert("t".to_string(), "mod p; mod q;".to_string());
        n.insert("t::p".to_string(), "use super::q::Q;".to_string());
        n.insert("t::q".to_string(), "use super::p;".to_string());
        assert_eq!(circles(&graph(&n)), vec![vec!["t::p".to_string(), "t::q".to_string()]]);
    }
}
