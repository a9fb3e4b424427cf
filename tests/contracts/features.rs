//! The README's two commands build each dependency once between them: every package
//! that `cargo build` compiles gets the same features there as under `cargo test`
//! (whose dev-dependencies would otherwise turn more on, and so make cargo compile that
//! package, and everything above it up to stagecal, a second time). A package that
//! parts is to be named in Cargo.toml's feature alignment with the features listed.
//!
//! `cargo tree` lists a package once per set of features it is built with, the build
//! scripts' and proc macros' copies (for the host) beside the program's, without
//! saying which is which: so each set `cargo build` uses must be one `cargo test`
//! uses too; a set only `cargo test` has is a copy only the tests need (the program's
//! `regex`, which only the dev-dependencies use; the build script has its own).

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Each package `cargo tree` lists with `edges`, by `name version`: the feature sets
/// it is built with.
fn features(edges: &str) -> BTreeMap<String, BTreeSet<String>> {
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--locked",
            "--offline",
            "--prefix",
            "none",
            "-f",
            "{p}|{f}",
            "-e",
            edges,
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo tree -e {edges}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut found: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Some((p, f)) = line.trim_end_matches(" (*)").split_once('|') else {
            continue;
        };
        // `name vX.Y.Z (source)`: the name and version say which package it is.
        let key = p.split_whitespace().take(2).collect::<Vec<_>>().join(" ");
        found.entry(key).or_default().insert(f.trim().to_string());
    }
    found
}

#[test]
fn cargo_build_and_cargo_test_give_each_shared_package_the_same_features() {
    let build = features("normal,build");
    let test = features("normal,build,dev");
    assert!(
        build.contains_key(&format!("stagecal v{}", env!("CARGO_PKG_VERSION"))),
        "{build:?}"
    );
    let parted: Vec<String> = build
        .iter()
        .filter_map(|(p, f)| {
            let t = test.get(p)?;
            (!f.is_subset(t)).then(|| format!("{p}: cargo build {f:?}, cargo test {t:?}"))
        })
        .collect();
    assert!(
        parted.is_empty(),
        "these packages would be compiled twice, once for `cargo build` and once for \
         `cargo test`: name each in Cargo.toml's feature alignment with the features \
         cargo test gives it:\n{}",
        parted.join("\n")
    );
}
