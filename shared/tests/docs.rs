//! The documentation cannot drift: `docs/configuration.md` is the rendering of
//! `configs/default.toml` (with `NAVRL_BLESS=1` this test writes it instead of comparing), and
//! every relative link of README.md and docs/*.md points at a file that exists.

use std::path::{Path, PathBuf};

use navrl::config::reference::Reference;
use navrl::config::DEFAULT_TOML;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("shared/ has a parent").to_path_buf()
}

const REGENERATE: &str = "regenerate it with NAVRL_BLESS=1 cargo test --release -p shared --test docs";

#[test]
fn docs_configuration_is_current() {
    let reference = Reference::parse(DEFAULT_TOML).unwrap_or_else(|e| panic!("configs/default.toml: {e}"));
    let rendered = reference.to_markdown();
    let path = root().join("docs/configuration.md");
    if std::env::var("NAVRL_BLESS").is_ok_and(|v| v == "1") {
        std::fs::write(&path, &rendered).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        return;
    }
    let page = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}; {REGENERATE}", path.display()));
    let problems = reference.stale_keys(&page);
    assert!(problems.is_empty(), "docs/configuration.md is out of date with configs/default.toml: {}; {REGENERATE}", problems.join(", "));
    assert!(page == rendered, "docs/configuration.md differs from the rendering of configs/default.toml outside the key rows (a section's or the file's description); {REGENERATE}");
}

/// Targets of the inline links `[text](target)` and images `![alt](target)` outside fenced code
/// blocks and code spans that are neither web addresses nor anchors on the same page, without
/// their `#fragment`.
fn relative_links(markdown: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fenced = false;
    for line in markdown.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Code spans are literal text: drop every other backtick-delimited part.
        let prose: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
        let mut rest = prose.as_str();
        while let Some(at) = rest.find("](") {
            rest = &rest[at + 2..];
            let Some(end) = rest.find(')') else { break };
            let target = rest[..end].split_whitespace().next().unwrap_or_default();
            rest = &rest[end..];
            let external = ["http://", "https://", "mailto:"].iter().any(|p| target.starts_with(p));
            if target.is_empty() || target.starts_with('#') || external {
                continue;
            }
            out.push(target.split('#').next().unwrap_or_default().to_string());
        }
    }
    out
}

#[test]
fn link_scanner_finds_relative_links_only() {
    let text = "See [the agent](docs/agent.md#acer) and ![route](results/a.png \"title\").\n\
                [web](https://example.org) [here](#top) `[code](not/a/link.md)`\n\
                ```\n[in a block](not/either.md)\n```\n[two](a.md) and [three](b/c.md)\n";
    assert_eq!(relative_links(text), ["docs/agent.md", "results/a.png", "a.md", "b/c.md"]);
}

#[test]
fn docs_links_resolve() {
    let root = root();
    let mut pages = vec![root.join("README.md")];
    let docs = root.join("docs");
    let entries = std::fs::read_dir(&docs).unwrap_or_else(|e| panic!("{}: {e}", docs.display()));
    for entry in entries {
        let path = entry.expect("a readable docs/ entry").path();
        if path.extension().is_some_and(|e| e == "md") {
            pages.push(path);
        }
    }
    assert!(pages.len() > 1, "docs/ holds no pages");
    let mut broken = Vec::new();
    for page in &pages {
        let text = std::fs::read_to_string(page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
        let dir = page.parent().expect("a page has a folder");
        for target in relative_links(&text) {
            if !dir.join(&target).exists() {
                broken.push(format!("{} → {target}", page.strip_prefix(&root).unwrap_or(page).display()));
            }
        }
    }
    assert!(broken.is_empty(), "links to files that do not exist: {}", broken.join(", "));
}
