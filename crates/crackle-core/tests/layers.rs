//! The crate's source files form layers, with no circle among them.
//!
//! A file-level graph is built from the `crate::` and `super::` paths in each file under
//! `src/` (comments and the `#[cfg(test)] mod tests` block stripped; `use x::{a, b}` groups
//! expanded). A path resolves to the longest module prefix that is a file; a `super::X` whose
//! X is not a file names the parent module itself (its `mod.rs`). The test fails on any circle
//! and on any use of a file that is neither in a lower layer nor in the user's own folder.
//!
//! Set `LAYERS_SRC` to check another source tree (for instance an older checkout).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Layer of each top-level module (a folder's files share its layer). A file may use files
/// of lower layers and the files of its own folder.
const LAYERS: &[(&str, u32)] = &[
    ("error", 0),
    ("params", 0),
    ("math", 1),
    ("mesh", 2),
    ("physics", 3),
    ("sim", 4),
    ("bench", 5),
    ("testing", 5),
];

fn src_dir() -> PathBuf {
    match std::env::var_os("LAYERS_SRC") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("src"),
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).expect("readable src/") {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Module path of a file: `sim/attrs.rs` → `sim::attrs`, `sim/mod.rs` → `sim`, `lib.rs` → ``.
fn module_of(src: &Path, p: &Path) -> String {
    let rel = p.strip_prefix(src).unwrap().with_extension("");
    let parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .filter(|c| c != "mod")
        .collect();
    if parts == ["lib"] || parts == ["main"] {
        return String::new();
    }
    parts.join("::")
}

/// The folder a file lies in, as a module path (`sim/mod.rs` and `sim/attrs.rs`: `sim`).
fn folder_of(src: &Path, p: &Path) -> String {
    let rel = p.strip_prefix(src).unwrap();
    let parent = rel.parent().unwrap_or(Path::new(""));
    parent
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("::")
}

/// Source text without line comments and without the unit-test module at the end.
fn strip(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let code = match line.find("//") {
            Some(i) => &line[..i],
            None => line,
        };
        out.push_str(code);
        out.push('\n');
    }
    let mut i = 0;
    while let Some(k) = out[i..].find("#[cfg(test)]") {
        let at = i + k;
        let rest = out[at + "#[cfg(test)]".len()..].trim_start();
        if let Some(r) = rest.strip_prefix("mod") {
            if r.trim_start().starts_with("tests") {
                return out[..at].to_string();
            }
        }
        i = at + 1;
    }
    out
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// The paths that follow `prefix` (`crate::` or `super::`) in `text`, as segment lists,
/// with `{a::b, c}` groups expanded (recursively).
fn paths_after(text: &str, prefix: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(k) = text[from..].find(prefix) {
        let at = from + k;
        from = at + prefix.len();
        let before = text[..at].chars().next_back();
        if before.is_some_and(|c| is_ident(c) || c == ':') {
            continue; // `foo::crate::` or `mycrate::` — not ours
        }
        parse_tail(&text[from..], Vec::new(), &mut out);
    }
    out
}

/// Parses `a::b::c`, `a::{b, c::d}` or `{a, b}` at the start of `s`, appending full paths.
fn parse_tail(s: &str, base: Vec<String>, out: &mut Vec<Vec<String>>) {
    let s = s.trim_start();
    if let Some(inner) = s.strip_prefix('{') {
        // Split the group at top-level commas.
        let mut depth = 0;
        let mut start = 0;
        for (i, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' if depth == 0 => {
                    parse_tail(&inner[start..i], base.clone(), out);
                    return;
                }
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    parse_tail(&inner[start..i], base.clone(), out);
                    start = i + 1;
                }
                _ => {}
            }
        }
        return;
    }
    let ident: String = s.chars().take_while(|&c| is_ident(c)).collect();
    if ident.is_empty() {
        if !base.is_empty() {
            out.push(base);
        }
        return;
    }
    let mut path = base;
    path.push(ident.clone());
    let rest = &s[ident.len()..];
    if let Some(r) = rest.strip_prefix("::") {
        parse_tail(r, path, out);
    } else {
        out.push(path);
    }
}

struct Graph {
    /// module → (file, folder)
    files: BTreeMap<String, (PathBuf, String)>,
    edges: BTreeMap<String, BTreeSet<String>>,
}

fn build_graph(src: &Path) -> Graph {
    let mut paths = Vec::new();
    rust_files(src, &mut paths);
    let mut files = BTreeMap::new();
    for p in &paths {
        files.insert(module_of(src, p), (p.clone(), folder_of(src, p)));
    }
    let resolve = |segs: &[String]| -> Option<String> {
        (1..=segs.len())
            .rev()
            .map(|k| segs[..k].join("::"))
            .find(|cand| files.contains_key(cand))
    };
    let mut edges = BTreeMap::new();
    for (m, (p, _)) in &files {
        let text = strip(&std::fs::read_to_string(p).unwrap());
        let mut deps = BTreeSet::new();
        for segs in paths_after(&text, "crate::") {
            if let Some(d) = resolve(&segs) {
                deps.insert(d);
            }
        }
        // `super::` of `a::b` (file a/b.rs) is `a`; of `a` (a/mod.rs or a.rs) the crate root.
        let parent: Vec<String> = match m.rfind("::") {
            Some(i) => m[..i].split("::").map(str::to_string).collect(),
            None => Vec::new(),
        };
        for segs in paths_after(&text, "super::") {
            let mut full = parent.clone();
            full.extend(segs);
            match resolve(&full) {
                Some(d) => {
                    deps.insert(d);
                }
                None if !parent.is_empty() => {
                    deps.insert(parent.join("::"));
                }
                None => {}
            }
        }
        deps.remove(m);
        deps.remove("");
        edges.insert(m.clone(), deps);
    }
    Graph { files, edges }
}

/// Circles of the graph (strongly connected components with more than one file).
fn circles(g: &Graph) -> Vec<Vec<String>> {
    struct T<'a> {
        g: &'a Graph,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a str) {
        let i = t.index.len();
        t.index.insert(v, i);
        t.low.insert(v, i);
        t.stack.push(v);
        t.on.insert(v);
        for w in &t.g.edges[v] {
            let w = w.as_str();
            if !t.index.contains_key(w) {
                visit(t, w);
                let lw = t.low[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if t.on.contains(w) {
                let iw = t.index[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            loop {
                let w = t.stack.pop().unwrap();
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
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in g.edges.keys() {
        if !t.index.contains_key(v.as_str()) {
            visit(&mut t, v);
        }
    }
    t.out
}

fn layer(m: &str) -> Option<u32> {
    let top = m.split("::").next().unwrap();
    LAYERS.iter().find(|(n, _)| *n == top).map(|&(_, l)| l)
}

/// Every problem found: circles, files missing from the layer table, uses of higher layers
/// (or of same-layer files in another folder), and items other than `mod`/`use` in lib.rs.
fn problems(src: &Path) -> Vec<String> {
    let g = build_graph(src);
    let mut out: Vec<String> = circles(&g)
        .into_iter()
        .map(|c| format!("circle among {}", c.join(", ")))
        .collect();
    for (m, deps) in &g.edges {
        if m.is_empty() {
            continue;
        }
        let Some(lm) = layer(m) else {
            out.push(format!("{m}: not in the layer table"));
            continue;
        };
        for d in deps {
            let Some(ld) = layer(d) else { continue };
            let same_folder = g.files[m].1 == g.files[d].1;
            if !(ld < lm || same_folder) {
                out.push(format!("{m} (layer {lm}) uses {d} (layer {ld})"));
            }
        }
    }
    if let Some((p, _)) = g.files.get("") {
        let text = strip(&std::fs::read_to_string(p).unwrap());
        for word in [
            "fn ", "struct ", "enum ", "impl ", "trait ", "const ", "static ",
        ] {
            if text.contains(word) {
                out.push(format!(
                    "lib.rs defines items (`{}`): re-exports only",
                    word.trim()
                ));
            }
        }
    }
    out
}

#[test]
fn source_files_form_layers_without_circles() {
    let src = src_dir();
    let found = problems(&src);
    assert!(
        found.is_empty(),
        "layering of {}:\n  {}",
        src.display(),
        found.join("\n  ")
    );
}

#[test]
fn path_parsing() {
    let t = "use crate::math::{add, sub};\nuse super::{attrs::Attrs, Simulation};\nx = crate::mesh::NONE;";
    assert_eq!(
        paths_after(t, "crate::"),
        vec![
            vec!["math".to_string(), "add".into()],
            vec!["math".to_string(), "sub".into()],
            vec!["mesh".to_string(), "NONE".into()],
        ]
    );
    assert_eq!(
        paths_after(t, "super::"),
        vec![
            vec!["attrs".to_string(), "Attrs".into()],
            vec!["Simulation".to_string()],
        ]
    );
    let s = strip("use crate::a; // crate::b\n#[cfg(test)]\nmod tests {\n use crate::c;\n}\n");
    assert!(s.contains("crate::a") && !s.contains("crate::b") && !s.contains("crate::c"));
}
