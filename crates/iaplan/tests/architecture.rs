//! Dependencies inside `crates/iaplan/src` point one way, down the pipeline (ARCHITECTURE.md):
//! every `crate::<module>` path a top-level module names (its unit-test module aside) must
//! belong to its own level or a lower one.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The stage order, lowest first; modules on one line share a level. The same list is in
/// ARCHITECTURE.md.
const LEVELS: &[&[&str]] = &[
    &["io", "stats"],
    &["vehicle"],
    &["geometry"],
    &["scene", "road"],
    &["predict"],
    &["heuristic"],
    &["formulation"],
    &["tracking"],
    &["planner"],
    &["baseline"],
    &["service"],
    &["sim"],
    &["commonroad", "sumo", "bench"],
    &["plot", "replay"],
    &["demo", "report", "cli", "python", "bin"],
];

fn level(module: &str) -> Option<usize> {
    LEVELS.iter().position(|l| l.contains(&module))
}

/// The text before a `#[cfg(test)]` followed by `mod tests {` (unit tests sit at the end of
/// a file and may use anything).
fn without_unit_tests(src: &str) -> &str {
    let mut from = 0;
    while let Some(i) = src[from..].find("#[cfg(test)]") {
        let at = from + i;
        let rest = src[at + "#[cfg(test)]".len()..].trim_start();
        if let Some(r) = rest.strip_prefix("mod") {
            let r = r.trim_start();
            if let Some(r) = r.strip_prefix("tests") {
                if r.trim_start().starts_with('{') {
                    return &src[..at];
                }
            }
        }
        from = at + 1;
    }
    src
}

/// Every module name `m` of a `crate::m` path in `src` (not preceded by an identifier
/// character, so `iaplan_crate::x` does not count).
fn crate_paths(src: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let bytes = src.as_bytes();
    let mut from = 0;
    while let Some(i) = src[from..].find("crate::") {
        let at = from + i;
        from = at + "crate::".len();
        if at > 0 && (bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_') {
            continue;
        }
        let name: String = src[from..]
            .chars()
            .take_while(|c| c.is_ascii_lowercase() || *c == '_')
            .collect();
        if !name.is_empty() {
            out.insert(name);
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Every import against the order in the tree `root`, as `file -> module`.
fn upward_imports(root: &Path) -> Vec<String> {
    let mut files = Vec::new();
    rust_files(root, &mut files);
    files.sort();
    let mut bad = Vec::new();
    for f in files {
        let rel = f.strip_prefix(root).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let top = first.strip_suffix(".rs").unwrap_or(&first);
        let Some(own) = level(top) else { continue };
        let src = std::fs::read_to_string(&f).unwrap();
        for m in crate_paths(without_unit_tests(&src)) {
            if level(&m).is_some_and(|l| l > own) {
                bad.push(format!("{} -> {m}", rel.display()));
            }
        }
    }
    bad
}

/// The crate's sources, or the tree `IAPLAN_ARCH_SRC` names (to count another revision's).
#[test]
fn no_stage_imports_a_later_one() {
    let root = std::env::var_os("IAPLAN_ARCH_SRC").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("src"),
        PathBuf::from,
    );
    let bad = upward_imports(&root);
    assert!(
        bad.is_empty(),
        "{} imports against the stage order (ARCHITECTURE.md):\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn the_check_finds_an_upward_import_and_ignores_unit_tests() {
    let dir = std::env::temp_dir().join(format!("iaplan-arch-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("scene")).unwrap();
    std::fs::write(
        dir.join("scene/mod.rs"),
        "use crate::formulation::RoadEdges;\nuse crate::vehicle::NX;\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("predict.rs"),
        "use crate::scene::Road;\n#[cfg(test)]\nmod tests {\n    use crate::planner::Planner;\n}\n",
    )
    .unwrap();
    std::fs::write(dir.join("lib.rs"), "pub mod demo;\nuse crate::demo::x;\n").unwrap();
    let bad = upward_imports(&dir);
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(bad, vec!["scene/mod.rs -> formulation".to_string()]);
}

#[test]
fn every_module_of_the_library_has_a_level() {
    let lib =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs")).unwrap();
    for line in lib.lines() {
        if let Some(m) = line.trim().strip_prefix("pub mod ") {
            let m = m.trim_end_matches(';');
            assert!(level(m).is_some(), "module {m} has no level in the order");
        }
    }
}
