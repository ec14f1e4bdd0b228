//! The library's top-level modules and the command line's files form no import cycle:
//! each file's `crate::` paths (outside its test items, wherever they stand in the file)
//! are edges from its module, and the graph must be acyclic, so every layer can be read
//! and tested on its own.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("read src") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// `text` without its test items: each `#[cfg(test)]` item (a `mod tests;`, a
/// `mod tests { ... }` block, a helper) is cut, everything after it is kept.
fn without_tests(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..i]);
        let item = &rest[i + "#[cfg(test)]".len()..];
        // The item ends at its first `;` before any `{`, else at the brace closing it.
        let end = match (item.find(';'), item.find('{')) {
            (Some(semi), brace) if brace.is_none_or(|b| semi < b) => semi + 1,
            (_, Some(open)) => {
                let mut depth = 0usize;
                let mut end = item.len();
                for (k, c) in item[open..].char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = open + k + 1;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                end
            }
            _ => item.len(),
        };
        rest = &item[end..];
    }
    out.push_str(rest);
    out
}

/// Module -> the modules its code names: the library's top-level modules through
/// `crate::` (and `brickgrasp::` from the binary), the command line's own files as
/// `cli::NAME` through `crate::cli::NAME`.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let node = |p: &Path| -> String {
        let rel = p.strip_prefix(src).expect("under src");
        let parts: Vec<String> = rel
            .components()
            .map(|c| {
                c.as_os_str()
                    .to_string_lossy()
                    .trim_end_matches(".rs")
                    .to_string()
            })
            .collect();
        match parts.as_slice() {
            [cli, file, ..] if cli == "cli" && file != "mod" => format!("cli::{file}"),
            [first, ..] => first.clone(),
            [] => String::new(),
        }
    };
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let modules: BTreeSet<String> = files
        .iter()
        .map(|f| node(f))
        .filter(|m| !["lib", "main", "build"].contains(&m.as_str()))
        .collect();
    let mut g: BTreeMap<String, BTreeSet<String>> = modules
        .iter()
        .map(|m| (m.clone(), BTreeSet::new()))
        .collect();
    for f in &files {
        let from = node(f);
        if !modules.contains(&from) || f.file_name().is_some_and(|n| n == "tests.rs") {
            continue;
        }
        let text = std::fs::read_to_string(f).expect("read");
        // Code only: doc links name other modules without importing them.
        let code: String = without_tests(&text)
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        let ident = |at: &str| -> String {
            at.chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect()
        };
        for prefix in ["crate::", "brickgrasp::"] {
            for (i, _) in code.match_indices(prefix) {
                let after = &code[i + prefix.len()..];
                let mut name = ident(after);
                if name == "cli" {
                    name = format!("cli::{}", ident(after.trim_start_matches("cli::")));
                }
                if name != from && modules.contains(&name) {
                    g.get_mut(&from).expect("module").insert(name);
                }
            }
        }
    }
    g
}

/// A cycle of `g`, if any (depth-first search).
fn cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        g: &BTreeMap<String, BTreeSet<String>>,
        m: &str,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(k) = path.iter().position(|p| p == m) {
            let mut c = path[k..].to_vec();
            c.push(m.to_string());
            return Some(c);
        }
        if done.contains(m) {
            return None;
        }
        path.push(m.to_string());
        for next in &g[m] {
            if let Some(c) = visit(g, next, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(m.to_string());
        None
    }
    let mut done = BTreeSet::new();
    g.keys()
        .find_map(|m| visit(g, m, &mut Vec::new(), &mut done))
}

#[test]
fn top_level_modules_import_no_cycle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let g = graph(&src);
    assert!(g.contains_key("config") && g.contains_key("train"), "{g:?}");
    assert!(
        g.contains_key("cli::eval") && g.contains_key("cli::render"),
        "{g:?}"
    );
    assert_eq!(cycle(&g), None, "{g:#?}");
    // Config is plain data: it names no layer above it.
    for upper in ["agent", "train", "env", "task", "eval", "report"] {
        assert!(!g["config"].contains(upper), "config imports {upper}");
    }
}

#[test]
fn test_items_are_cut_and_what_follows_them_is_kept() {
    let text = "use crate::a;\n#[cfg(test)]\nmod tests {\n fn f() { crate::b::x(); }\n}\nuse crate::c;\n#[cfg(test)]\nmod more;\nuse crate::d;";
    let kept = without_tests(text);
    assert!(kept.contains("crate::a") && kept.contains("crate::c") && kept.contains("crate::d"));
    assert!(
        !kept.contains("crate::b") && !kept.contains("more"),
        "{kept}"
    );
}

#[test]
fn a_cycle_through_the_command_line_is_found() {
    let dir = tempfile::tempdir().expect("tmp");
    let cli = dir.path().join("cli");
    std::fs::create_dir_all(&cli).expect("mkdir");
    std::fs::write(cli.join("a.rs"), "use crate::cli::b::x;").expect("a");
    std::fs::write(cli.join("b.rs"), "fn y() { crate::cli::a::z(); }").expect("b");
    let c = cycle(&graph(dir.path())).expect("a cycle");
    assert!(
        c.contains(&"cli::a".to_string()) && c.contains(&"cli::b".to_string()),
        "{c:?}"
    );
}
