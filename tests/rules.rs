//! Repository rules, checked like any other behaviour.

use std::collections::BTreeSet;

use hacr_repo_tests::{files, root};

#[test]
fn every_rust_file_opens_with_a_doc_line() {
    let bad: Vec<String> = files(&root(), &[".rs"])
        .into_iter()
        .filter(|p| {
            !std::fs::read_to_string(p)
                .unwrap_or_default()
                .starts_with("//!")
        })
        .map(|p| p.display().to_string())
        .collect();
    assert!(bad.is_empty(), "files without a leading //! line: {bad:?}");
}

#[test]
fn every_workspace_crate_is_described_in_the_architecture() {
    let manifest = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let architecture = std::fs::read_to_string(root().join("docs/architecture.md")).unwrap();
    for member in manifest
        .lines()
        .filter_map(|l| l.trim().strip_prefix("\"crates/"))
    {
        let folder = member.trim_end_matches(['"', ',']);
        let package = format!("hacr-{folder}");
        assert!(
            architecture.contains(&format!("`{package}`")),
            "docs/architecture.md does not describe {package}"
        );
    }
}

#[test]
fn every_crate_names_its_hacr_dependencies_in_the_architecture() {
    let architecture = std::fs::read_to_string(root().join("docs/architecture.md")).unwrap();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let output = std::process::Command::new(&cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .unwrap_or_else(|error| panic!("cannot run `{cargo} metadata`: {error}"));
    assert!(
        output.status.success(),
        "`{cargo} metadata` failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let metadata: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let mut errors = Vec::new();
    for package in metadata["packages"].as_array().unwrap() {
        let name = package["name"].as_str().unwrap();
        // Normal dependencies have no kind; dev- and build-dependencies are not declared.
        let used: BTreeSet<String> = package["dependencies"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|dependency| dependency["kind"].is_null())
            .filter_map(|dependency| dependency["name"].as_str())
            .filter(|dependency| dependency.starts_with("hacr-"))
            .map(str::to_string)
            .collect();
        let Some(declared) = declared_dependencies(&architecture, name) else {
            errors.push(format!(
                "docs/architecture.md has no `Depends on:` line in a section headed ### `{name}`"
            ));
            continue;
        };
        for dependency in used.difference(&declared) {
            errors.push(format!(
                "{name} depends on {dependency}, which its `Depends on:` line in docs/architecture.md does not name"
            ));
        }
        for dependency in declared.difference(&used) {
            errors.push(format!(
                "{name}'s `Depends on:` line in docs/architecture.md names {dependency}, which is not one of its [dependencies]"
            ));
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

/// The crates named by the `Depends on:` line of the section headed ### `package`, or `None`
/// when there is no such section or line. "Depends on: no hacr crate." names none.
fn declared_dependencies(architecture: &str, package: &str) -> Option<BTreeSet<String>> {
    let mut lines = architecture
        .lines()
        .skip_while(|line| !(line.starts_with("### ") && line.split('`').nth(1) == Some(package)));
    lines.next()?;
    let list = lines
        .take_while(|line| !line.starts_with('#'))
        .find_map(|line| line.strip_prefix("Depends on:"))?;
    let list = list.trim().trim_end_matches('.');
    if list == "no hacr crate" {
        return Some(BTreeSet::new());
    }
    Some(
        list.split(',')
            .map(|name| name.trim().to_string())
            .collect(),
    )
}

#[test]
fn fixtures_hold_no_alfred_annotator_ids() {
    // ALFRED's assignment ids look like A + 12 or more capitals/digits + _ + 20 or more.
    for path in files(&root().join("fixtures"), &[".json"]) {
        let text = std::fs::read_to_string(&path).unwrap();
        let suspicious = text
            .split(|c: char| !c.is_ascii_alphanumeric() && c != '_')
            .any(|word| {
                let Some((head, tail)) = word.split_once('_') else {
                    return false;
                };
                head.len() >= 13
                    && head.starts_with('A')
                    && head
                        .chars()
                        .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit())
                    && tail.len() >= 20
            });
        assert!(
            !suspicious,
            "{} holds what looks like an ALFRED annotator id",
            path.display()
        );
    }
}

#[test]
fn ci_runs_the_test_command_of_the_readme() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let ci = std::fs::read_to_string(root().join(".ci/run")).unwrap();
    let command = "cargo test --workspace";
    assert!(readme.contains(command), "README.md must give `{command}`");
    assert!(ci.contains(command), ".ci/run must run `{command}`");
}
