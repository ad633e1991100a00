//! Repository rules, checked like any other behaviour.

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
