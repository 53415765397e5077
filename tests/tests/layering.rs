//! Core's modules import one way: each uses its own layer and the layers below it, never one
//! above, and no two modules use each other (ARCHITECTURE.md, "Core's layers").
//!
//! The checker reads `core/src` as text. An import is any `use crate::...` (or a `super::`
//! path that climbs to the crate root), any `crate::...` path in code, any path in an
//! attribute's string (serde's `deserialize_with = "crate::..."`), and any use of a root
//! re-export of `lib.rs` (`crate::Database`), counted as an import of the module that defines
//! it. Comments (doc comments included) and test modules (`#[cfg(test)] mod tests { ... }`)
//! are exempt, as is a `tests.rs` file that its folder's `mod.rs` declares as
//! `#[cfg(test)] mod tests;`: tests may build their fixtures from any layer.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Core's layers, lowest first: a module may use the modules of its own layer and of the
/// layers numbered below it. The same table is in ARCHITECTURE.md (checked below).
const LAYERS: &[(u8, &[&str])] = &[
    (
        0,
        &[
            "joints",
            "feature",
            "view",
            "fsutil",
            "display",
            "serde_bounds",
            "yielding",
        ],
    ),
    (1, &["query", "skeleton", "align"]),
    (2, &["columns", "ranges"]),
    (3, &["kernels"]),
    (4, &["search"]),
    (5, &["db"]),
    (6, &["fit"]),
    (7, &["refine"]),
    (8, &["bvh", "render", "synthetic"]),
];

/// The module path of `lib.rs`, whose `pub use`s are the root re-exports.
const ROOT: &str = "crate";

#[test]
fn core_imports_run_downward_only_and_without_cycles() {
    let source_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/src");
    let files = read_modules(&source_dir);
    assert!(
        files.iter().any(|(name, _)| name == "db") && files.len() > 10,
        "read too little of {}: {:?}",
        source_dir.display(),
        files.iter().map(|(name, _)| name).collect::<Vec<_>>()
    );
    let mut violations = check(&files, LAYERS);
    violations.extend(stale_entries(&files, LAYERS));
    assert!(
        violations.is_empty(),
        "core's layering is broken:\n{}",
        violations.join("\n")
    );
}

#[test]
fn the_layer_table_matches_architecture_md() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../ARCHITECTURE.md");
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let documented = documented_layers(&text);
    let expected: BTreeMap<u8, BTreeSet<String>> = LAYERS
        .iter()
        .map(|(layer, modules)| (*layer, modules.iter().map(|m| m.to_string()).collect()))
        .collect();
    assert_eq!(
        documented,
        expected,
        "the table under \"## Core's layers\" in {} disagrees with LAYERS",
        path.display()
    );
}

#[test]
fn an_upward_import_is_caught() {
    let files = sources(&[
        (ROOT, "pub mod db;\npub mod joints;"),
        ("joints", "use crate::db::Database;\npub struct Joint;"),
        ("db", "use crate::joints::Joint;"),
    ]);
    let violations = check(&files, LAYERS);
    assert!(
        violations
            .iter()
            .any(|v| v.contains("upward") && v.contains("`joints`") && v.contains("`db`")),
        "{violations:?}"
    );
}

#[test]
fn grouped_and_super_imports_are_imports() {
    let grouped = sources(&[
        (
            "joints",
            "use crate::{feature::Feature, fit::{rerank, RerankOptions}};",
        ),
        ("feature", ""),
        ("fit", ""),
    ]);
    assert!(
        check(&grouped, LAYERS)
            .iter()
            .any(|v| v.contains("upward") && v.contains("`fit`")),
        "a grouped use"
    );
    // From a top-level module, `super` is the crate root.
    let climbing = sources(&[("view", "use super::fit::rerank;"), ("fit", "")]);
    assert!(
        check(&climbing, LAYERS)
            .iter()
            .any(|v| v.contains("upward") && v.contains("`fit`")),
        "super from a top-level module"
    );
    // From a submodule, `super` is its own module: no import.
    let within = sources(&[("db", ""), ("db::format", "use super::Database;")]);
    assert_eq!(check(&within, LAYERS), Vec::<String>::new());
}

#[test]
fn a_path_in_code_is_an_import() {
    let files = sources(&[
        (
            "query",
            "fn f() -> usize { crate::search::PARALLEL_MIN_FEATURES }",
        ),
        ("search", ""),
    ]);
    assert!(
        check(&files, LAYERS)
            .iter()
            .any(|v| v.contains("upward") && v.contains("`search`")),
    );
}

#[test]
fn a_cycle_within_a_layer_is_caught() {
    // Same layer, so neither import is upward: only the cycle check can fail this.
    let files = sources(&[
        ("query", "use crate::skeleton::Skeleton;"),
        (
            "skeleton",
            "pub fn f() { let _ = crate::query::sketch_scale; }",
        ),
    ]);
    let violations = check(&files, LAYERS);
    assert!(violations.iter().all(|v| !v.contains("upward")));
    assert!(
        violations
            .iter()
            .any(|v| v.contains("cycle") && v.contains("query") && v.contains("skeleton")),
        "{violations:?}"
    );
}

#[test]
fn a_path_in_an_attribute_string_is_an_import() {
    let files = sources(&[
        (
            "view",
            "#[derive(Deserialize)]\npub struct ViewSet {\n    \
             #[serde(deserialize_with = \"crate::db::bounded_vec\")]\n    \
             pub views: Vec<View>,\n}\n\
             pub fn message() -> &'static str { \"crate::fit is only text here\" }",
        ),
        ("db", ""),
        ("fit", ""),
    ]);
    let violations = check(&files, LAYERS);
    assert!(
        violations
            .iter()
            .any(|v| v.contains("upward") && v.contains("`view`") && v.contains("`db`")),
        "{violations:?}"
    );
    // A string outside an attribute is only text.
    assert!(
        violations.iter().all(|v| !v.contains("`fit`")),
        "{violations:?}"
    );
}

#[test]
fn a_root_re_export_counts_as_its_defining_module() {
    for user in [
        "use crate::Database;",
        "fn open(_: &crate::Database) {}",
        "use crate::{Database, Joint};",
    ] {
        let files = sources(&[
            (
                ROOT,
                "pub mod db;\npub mod joints;\npub use db::Database;\npub use joints::Joint;",
            ),
            ("db", "pub struct Database;"),
            ("joints", "pub struct Joint;"),
            ("skeleton", user),
        ]);
        let violations = check(&files, LAYERS);
        assert!(
            violations
                .iter()
                .any(|v| v.contains("upward") && v.contains("`skeleton`") && v.contains("`db`")),
            "{user}: {violations:?}"
        );
    }
    // Through a module's own re-export to the module that defines the item.
    let files = sources(&[
        (ROOT, "pub use db::JointColumns;"),
        ("db", "pub use crate::columns::JointColumns;"),
        ("columns", "pub struct JointColumns;"),
        ("kernels", "use crate::JointColumns;"),
    ]);
    assert_eq!(check(&files, LAYERS), Vec::<String>::new());
}

#[test]
fn a_module_missing_from_the_table_is_caught() {
    let files = sources(&[("pose_prior", "use crate::fit::rerank;"), ("fit", "")]);
    let violations = check(&files, LAYERS);
    assert!(
        violations
            .iter()
            .any(|v| v.contains("`pose_prior`") && v.contains("not in the layer table")),
        "{violations:?}"
    );
}

#[test]
fn an_unknown_crate_path_is_caught() {
    let files = sources(&[("joints", "use crate::nowhere::Thing;")]);
    let violations = check(&files, LAYERS);
    assert!(
        violations.iter().any(|v| v.contains("crate::nowhere")),
        "{violations:?}"
    );
}

#[test]
fn comments_and_test_modules_are_exempt() {
    let files = sources(&[
        (
            "joints",
            "//! Uses [`crate::db::Database`] in its docs.\n\
             /// See [`crate::fit::rerank`].\n\
             pub struct Joint; // crate::render::render_figure\n\
             /* crate::synthetic::random_database */\n\
             pub const BRACE: char = '{';\n\
             #[cfg(test)]\n\
             mod tests {\n    use crate::synthetic::random_database;\n    \
             #[test]\n    fn t() { let _ = \"}\"; let _ = crate::db::MAGIC; }\n}\n\
             #[cfg(test)]\n\
             mod procrustes_tests {\n    use crate::fit::rerank;\n}\n",
        ),
        ("db", ""),
        ("fit", ""),
        ("render", ""),
        ("synthetic", ""),
    ]);
    assert_eq!(check(&files, LAYERS), Vec::<String>::new());
    // The same import outside the test module is caught.
    let files = sources(&[
        (
            "joints",
            "#[cfg(test)]\nmod tests {\n    use crate::synthetic::random_database;\n}\n\
             use crate::synthetic::stick_skeleton;",
        ),
        ("synthetic", ""),
    ]);
    assert!(
        check(&files, LAYERS)
            .iter()
            .any(|v| v.contains("upward") && v.contains("`synthetic`")),
    );
}

#[test]
fn a_stale_table_entry_is_caught() {
    let table: &[(u8, &[&str])] = &[(0, &["joints", "gone"])];
    let files = sources(&[("joints", "")]);
    let violations = stale_entries(&files, table);
    assert!(
        violations.iter().any(|v| v.contains("`gone`")),
        "{violations:?}"
    );
}

fn sources(files: &[(&str, &str)]) -> Vec<(String, String)> {
    files
        .iter()
        .map(|(name, text)| (name.to_string(), text.to_string()))
        .collect()
}

/// Every `.rs` file under `dir` as (module path, text): `lib.rs` is [`ROOT`], `db.rs` and
/// `db/mod.rs` are `db`, `db/format.rs` is `db::format`.
fn read_modules(dir: &Path) -> Vec<(String, String)> {
    let mut files = Vec::new();
    let mut pending: Vec<PathBuf> = vec![dir.to_path_buf()];
    while let Some(folder) = pending.pop() {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                pending.push(path);
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let Ok(relative) = path.strip_prefix(dir) else {
                continue;
            };
            if is_test_module_file(&path) {
                continue;
            }
            let mut segments: Vec<String> = relative
                .with_extension("")
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            if segments.last().is_some_and(|s| s == "mod") {
                segments.pop();
            }
            let name = if segments == ["lib"] {
                ROOT.to_string()
            } else {
                segments.join("::")
            };
            let text = std::fs::read_to_string(&path).unwrap_or_default();
            files.push((name, text));
        }
    }
    files.sort();
    files
}

/// Whether `path` is a `tests.rs` that its folder's `mod.rs` declares as `#[cfg(test)] mod
/// tests;`: a test module in its own file, exempt like an inline one.
fn is_test_module_file(path: &Path) -> bool {
    if path.file_name().is_none_or(|n| n != "tests.rs") {
        return false;
    }
    let parent = path.with_file_name("mod.rs");
    std::fs::read_to_string(parent).is_ok_and(|text| text.contains("#[cfg(test)]\nmod tests;"))
}

/// The layers that ARCHITECTURE.md's table under "## Core's layers" gives: each row's first
/// cell is the layer number and its second the modules, in backticks.
fn documented_layers(text: &str) -> BTreeMap<u8, BTreeSet<String>> {
    let mut layers = BTreeMap::new();
    let mut in_section = false;
    for line in text.lines() {
        if line.starts_with("## ") {
            in_section = line.trim() == "## Core's layers";
            continue;
        }
        if !in_section {
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let (Some(number), Some(modules)) = (cells.get(1), cells.get(2)) else {
            continue;
        };
        let Ok(layer) = number.parse::<u8>() else {
            continue;
        };
        let names: BTreeSet<String> = modules
            .split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect();
        if !names.is_empty() {
            layers.insert(layer, names);
        }
    }
    layers
}

/// The violations of the layering in `files` (module path, source text) under `layers`: upward
/// imports, cycles, modules missing from the table, and crate paths that name nothing. Empty
/// when the layering holds. (Table entries with no module are [`stale_entries`].)
fn check(files: &[(String, String)], layers: &[(u8, &[&str])]) -> Vec<String> {
    let layer_of: BTreeMap<&str, u8> = layers
        .iter()
        .flat_map(|(layer, modules)| modules.iter().map(move |m| (*m, *layer)))
        .collect();
    let parsed: Vec<(String, Source)> = files
        .iter()
        .map(|(name, text)| (name.clone(), Source::parse(text)))
        .collect();
    let top_level: BTreeSet<String> = parsed
        .iter()
        .filter(|(name, _)| name != ROOT)
        .map(|(name, _)| top_of(name).to_string())
        .collect();
    let mut violations = Vec::new();
    for module in &top_level {
        if !layer_of.contains_key(module.as_str()) {
            violations.push(format!(
                "module `{module}` is not in the layer table; add it to LAYERS and ARCHITECTURE.md"
            ));
        }
    }
    // Root re-exports: name -> the module the root takes it from.
    let mut root_names: BTreeMap<String, String> = BTreeMap::new();
    for (name, source) in &parsed {
        if name == ROOT {
            for (alias, path) in &source.public_uses {
                let segments = strip_root_prefix(path);
                if let Some(first) = segments.first() {
                    root_names.insert(alias.clone(), first.clone());
                }
            }
        }
    }
    // Each top-level module's own re-exports: name -> the module it takes it from.
    let mut module_re_exports: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for (name, source) in &parsed {
        if name == ROOT {
            continue;
        }
        for (alias, path) in &source.public_uses {
            if let Some(Target::Module(target)) = resolve(name, path, &top_level, &BTreeMap::new())
            {
                module_re_exports
                    .entry(top_of(name).to_string())
                    .or_default()
                    .insert(alias.clone(), target);
            }
        }
    }
    // A root name resolves to the module that defines it, through modules' own re-exports.
    let mut defining: BTreeMap<String, String> = BTreeMap::new();
    for (item, first) in &root_names {
        let mut module = first.clone();
        for _ in 0..top_level.len() + 1 {
            match module_re_exports.get(&module).and_then(|m| m.get(item)) {
                Some(next) if *next != module => module = next.clone(),
                _ => break,
            }
        }
        defining.insert(item.clone(), module);
    }
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (name, source) in &parsed {
        if name == ROOT {
            continue;
        }
        let from = top_of(name).to_string();
        for path in &source.paths {
            match resolve(name, path, &top_level, &defining) {
                Some(Target::Module(to)) if to != from => {
                    edges.entry(from.clone()).or_default().insert(to);
                }
                Some(Target::Unknown(shown)) => violations.push(format!(
                    "`{name}` uses `{shown}`, which names no module or root re-export of core"
                )),
                Some(Target::Module(_)) | None => {}
            }
        }
    }
    for (from, targets) in &edges {
        for to in targets {
            if let (Some(&low), Some(&high)) =
                (layer_of.get(to.as_str()), layer_of.get(from.as_str()))
                && low > high
            {
                violations.push(format!(
                    "upward import: `{from}` (layer {high}) uses `{to}` (layer {low})"
                ));
            }
        }
    }
    if let Some(cycle) = find_cycle(&edges) {
        violations.push(format!("import cycle: {}", cycle.join(" -> ")));
    }
    violations.sort();
    violations.dedup();
    violations
}

/// The table's modules that `files` do not have (a renamed or deleted module left in the
/// table).
fn stale_entries(files: &[(String, String)], layers: &[(u8, &[&str])]) -> Vec<String> {
    let top_level: BTreeSet<&str> = files.iter().map(|(name, _)| top_of(name)).collect();
    layers
        .iter()
        .flat_map(|(_, modules)| modules.iter())
        .filter(|module| !top_level.contains(**module))
        .map(|module| format!("the layer table names `{module}`, which core/src does not have"))
        .collect()
}

fn top_of(module: &str) -> &str {
    module.split("::").next().unwrap_or(module)
}

/// A path with a leading `crate`, `$crate` or `self` removed (the root's own paths).
fn strip_root_prefix(path: &[String]) -> Vec<String> {
    match path.first().map(String::as_str) {
        Some("crate" | "$crate" | "self") => path[1..].to_vec(),
        _ => path.to_vec(),
    }
}

enum Target {
    Module(String),
    Unknown(String),
}

/// What a path used in module `module` imports: a top-level module, an unknown crate path, or
/// nothing of the crate (`std::...`, a local name, a sibling within the same top-level module).
fn resolve(
    module: &str,
    path: &[String],
    top_level: &BTreeSet<String>,
    defining: &BTreeMap<String, String>,
) -> Option<Target> {
    let from_root: &[String] = match path.first().map(String::as_str) {
        Some("crate" | "$crate") => &path[1..],
        Some("super") => {
            let depth = module.split("::").count();
            let climbs = path.iter().take_while(|s| *s == "super").count();
            if climbs < depth {
                return None;
            }
            &path[climbs..]
        }
        _ => return None,
    };
    let first = from_root.first()?;
    if top_level.contains(first) {
        return Some(Target::Module(first.clone()));
    }
    if let Some(defined_in) = defining.get(first) {
        return Some(Target::Module(defined_in.clone()));
    }
    Some(Target::Unknown(format!("crate::{}", from_root.join("::"))))
}

/// A cycle in the import graph, as the modules along it, if there is one.
fn find_cycle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        finished: &mut BTreeSet<String>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        if let Some(start) = stack.iter().position(|n| n == node) {
            let mut cycle = stack[start..].to_vec();
            cycle.push(node.to_string());
            return Some(cycle);
        }
        if finished.contains(node) {
            return None;
        }
        stack.push(node.to_string());
        for next in edges.get(node).into_iter().flatten() {
            if let Some(cycle) = visit(next, edges, finished, stack) {
                return Some(cycle);
            }
        }
        stack.pop();
        finished.insert(node.to_string());
        None
    }
    let mut finished = BTreeSet::new();
    for node in edges.keys() {
        if let Some(cycle) = visit(node, edges, &mut finished, &mut Vec::new()) {
            return Some(cycle);
        }
    }
    None
}

/// What the checker needs of one file: every path its code and attribute strings use (test
/// modules and comments left out), and its `pub use`s (alias, path).
struct Source {
    paths: Vec<Vec<String>>,
    public_uses: Vec<(String, Vec<String>)>,
}

#[derive(Clone, Debug, PartialEq)]
enum Token {
    Ident(String),
    /// `::`
    PathSep,
    Punct(char),
    /// A string literal's contents.
    Str(String),
}

impl Source {
    fn parse(text: &str) -> Source {
        let tokens = without_test_modules(lex(text));
        let mut paths = Vec::new();
        let mut public_uses = Vec::new();
        let mut attribute_depth: Option<usize> = None;
        let mut i = 0;
        while i < tokens.len() {
            // Attributes: `#[...]` and `#![...]`; their strings are paths to read.
            if tokens[i] == Token::Punct('#') {
                let mut j = i + 1;
                if tokens.get(j) == Some(&Token::Punct('!')) {
                    j += 1;
                }
                if tokens.get(j) == Some(&Token::Punct('[')) && attribute_depth.is_none() {
                    attribute_depth = Some(0);
                    i = j;
                    continue;
                }
            }
            if let Some(depth) = attribute_depth.as_mut() {
                match &tokens[i] {
                    Token::Punct('[') => *depth += 1,
                    Token::Punct(']') => {
                        *depth = depth.saturating_sub(1);
                        if *depth == 0 {
                            attribute_depth = None;
                        }
                    }
                    Token::Str(content) => {
                        let inner = lex(content);
                        let mut k = 0;
                        while k < inner.len() {
                            let (found, next) = path_at(&inner, k);
                            paths.extend(found.into_iter().map(|(_, p)| p));
                            k = next.max(k + 1);
                        }
                    }
                    _ => {}
                }
                i += 1;
                continue;
            }
            let is_pub_use = tokens[i] == Token::Ident("pub".into()) && {
                // `pub use` or `pub(crate) use`
                let mut j = i + 1;
                if tokens.get(j) == Some(&Token::Punct('(')) {
                    while j < tokens.len() && tokens[j] != Token::Punct(')') {
                        j += 1;
                    }
                    j += 1;
                }
                tokens.get(j) == Some(&Token::Ident("use".into()))
            };
            if is_pub_use {
                let Some(use_at) =
                    (i..tokens.len()).find(|&j| tokens[j] == Token::Ident("use".into()))
                else {
                    break;
                };
                let (found, next) = path_at(&tokens, use_at + 1);
                for (alias, path) in found {
                    public_uses.push((alias, path.clone()));
                    paths.push(path);
                }
                i = next.max(use_at + 1);
                continue;
            }
            let (found, next) = path_at(&tokens, i);
            paths.extend(found.into_iter().map(|(_, p)| p));
            i = next.max(i + 1);
        }
        Source { paths, public_uses }
    }
}

/// The paths of the path or use tree starting at token `start` (each with the name it brings
/// into scope), and the index after it. A lone identifier is a path of one segment.
fn path_at(tokens: &[Token], start: usize) -> (Vec<(String, Vec<String>)>, usize) {
    let mut found = Vec::new();
    let next = tree_at(tokens, start, &mut Vec::new(), &mut found);
    (found, next)
}

fn tree_at(
    tokens: &[Token],
    start: usize,
    prefix: &mut Vec<String>,
    found: &mut Vec<(String, Vec<String>)>,
) -> usize {
    let depth = prefix.len();
    let mut i = start;
    // A leading `::` (a path from the extern prelude) and `$crate`.
    if tokens.get(i) == Some(&Token::PathSep) {
        i += 1;
    }
    loop {
        match tokens.get(i) {
            Some(Token::Punct('$')) if tokens.get(i + 1) == Some(&Token::Ident("crate".into())) => {
                prefix.push("$crate".into());
                i += 2;
            }
            Some(Token::Ident(name)) => {
                prefix.push(name.clone());
                i += 1;
            }
            Some(Token::Punct('*')) => {
                prefix.push("*".into());
                i += 1;
                break;
            }
            Some(Token::Punct('{')) if prefix.len() > depth || depth > 0 => {
                i += 1;
                loop {
                    match tokens.get(i) {
                        Some(Token::Punct('}')) => {
                            i += 1;
                            break;
                        }
                        Some(Token::Punct(',')) => i += 1,
                        None => break,
                        Some(_) => {
                            let before = i;
                            i = tree_at(tokens, i, prefix, found);
                            if i == before {
                                i += 1;
                            }
                        }
                    }
                }
                prefix.truncate(depth);
                return i;
            }
            _ => break,
        }
        if tokens.get(i) == Some(&Token::PathSep) {
            i += 1;
            continue;
        }
        break;
    }
    if prefix.len() > depth {
        let mut alias = prefix.last().cloned().unwrap_or_default();
        if tokens.get(i) == Some(&Token::Ident("as".into()))
            && let Some(Token::Ident(name)) = tokens.get(i + 1)
        {
            alias = name.clone();
            i += 2;
        }
        // `use crate::db::{self, Database}` brings `db` itself.
        if alias == "self" && prefix.len() >= 2 {
            prefix.pop();
            alias = prefix.last().cloned().unwrap_or_default();
        }
        found.push((alias, prefix.clone()));
    }
    prefix.truncate(depth);
    i
}

/// Tokens without the `#[cfg(test)] mod name { ... }` blocks.
fn without_test_modules(tokens: Vec<Token>) -> Vec<Token> {
    let cfg_test = [
        Token::Punct('#'),
        Token::Punct('['),
        Token::Ident("cfg".into()),
        Token::Punct('('),
        Token::Ident("test".into()),
        Token::Punct(')'),
        Token::Punct(']'),
    ];
    let mut out = Vec::with_capacity(tokens.len());
    let mut i = 0;
    'tokens: while i < tokens.len() {
        if tokens[i..].starts_with(&cfg_test) {
            let mut j = i + cfg_test.len();
            // Further attributes.
            while tokens.get(j) == Some(&Token::Punct('#')) {
                let mut depth = 0usize;
                j += 1;
                while let Some(token) = tokens.get(j) {
                    j += 1;
                    match token {
                        Token::Punct('[') => depth += 1,
                        Token::Punct(']') => {
                            depth = depth.saturating_sub(1);
                            if depth == 0 {
                                break;
                            }
                        }
                        _ => {}
                    }
                }
            }
            if tokens.get(j) == Some(&Token::Ident("pub".into())) {
                j += 1;
            }
            if tokens.get(j) == Some(&Token::Ident("mod".into()))
                && matches!(tokens.get(j + 1), Some(Token::Ident(_)))
                && tokens.get(j + 2) == Some(&Token::Punct('{'))
            {
                let mut depth = 0usize;
                let mut k = j + 2;
                while let Some(token) = tokens.get(k) {
                    k += 1;
                    match token {
                        Token::Punct('{') => depth += 1,
                        Token::Punct('}') => {
                            depth = depth.saturating_sub(1);
                            if depth == 0 {
                                i = k;
                                continue 'tokens;
                            }
                        }
                        _ => {}
                    }
                }
                // Unbalanced: drop the rest rather than read a test module as code.
                break;
            }
        }
        out.push(tokens[i].clone());
        i += 1;
    }
    out
}

/// Rust source as tokens, without comments; string literals keep their contents, char
/// literals and lifetimes are dropped, numbers become identifiers (harmless here).
fn lex(text: &str) -> Vec<Token> {
    let chars: Vec<char> = text.chars().collect();
    let mut tokens = Vec::new();
    let mut i = 0;
    let is_ident = |c: char| c.is_alphanumeric() || c == '_';
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        if c.is_whitespace() {
            i += 1;
        } else if c == '/' && next == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0usize;
            while i < chars.len() {
                if chars[i] == '/' && chars.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if chars[i] == '*' && chars.get(i + 1) == Some(&'/') {
                    depth = depth.saturating_sub(1);
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if c == '"' {
            let mut content = String::new();
            i += 1;
            while i < chars.len() && chars[i] != '"' {
                if chars[i] == '\\' {
                    i += 1;
                }
                if let Some(&ch) = chars.get(i) {
                    content.push(ch);
                }
                i += 1;
            }
            i += 1;
            tokens.push(Token::Str(content));
        } else if (c == 'r' || (c == 'b' && next == Some('r')))
            && (i == 0 || !is_ident(chars[i - 1]))
            && {
                let r = if c == 'b' { i + 1 } else { i };
                let mut j = r + 1;
                while chars.get(j) == Some(&'#') {
                    j += 1;
                }
                chars.get(j) == Some(&'"')
            }
        {
            // A raw string: r"..." or r#"..."#, perhaps a byte string.
            let r = if c == 'b' { i + 1 } else { i };
            let mut j = r + 1;
            let mut hashes = 0;
            while chars.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            j += 1;
            let mut content = String::new();
            while j < chars.len() {
                if chars[j] == '"' && (0..hashes).all(|h| chars.get(j + 1 + h) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                content.push(chars[j]);
                j += 1;
            }
            i = j;
            tokens.push(Token::Str(content));
        } else if c == 'b' && next == Some('"') && (i == 0 || !is_ident(chars[i - 1])) {
            // A byte string: its contents follow as a string.
            i += 1;
        } else if c == '\'' {
            if next == Some('\\') {
                // An escaped char literal: up to the closing quote.
                i += 2;
                while i < chars.len() && chars[i] != '\'' {
                    i += 1;
                }
                i += 1;
            } else if chars.get(i + 2) == Some(&'\'') {
                i += 3;
            } else {
                // A lifetime or label.
                i += 1;
                while i < chars.len() && is_ident(chars[i]) {
                    i += 1;
                }
            }
        } else if is_ident(c) {
            let start = i;
            while i < chars.len() && is_ident(chars[i]) {
                i += 1;
            }
            tokens.push(Token::Ident(chars[start..i].iter().collect()));
        } else if c == ':' && next == Some(':') {
            tokens.push(Token::PathSep);
            i += 2;
        } else {
            tokens.push(Token::Punct(c));
            i += 1;
        }
    }
    tokens
}
