//! The reference reader follows the defaults file's layout rules, refuses what it cannot read,
//! and names every key a page lacks or has wrong.

use super::*;
use crate::config::DEFAULT_TOML;

const SAMPLE: &str = "\
# The file.
#
# Second paragraph.

[view]
# About views.

# Rows of a view.
height = 4
width = 8
# Kinds: a | b, under <root> or `<root>`.
kinds = [
  \"a\", \"b]\",
]

[run]
# Master seed.
seed = 1
";

#[test]
fn reads_sections_keys_shared_comments_and_multiline_values() {
    let r = Reference::parse(SAMPLE).unwrap();
    assert_eq!(r.intro, ["The file.", "Second paragraph."]);
    assert_eq!(r.sections.len(), 2);
    let view = &r.sections[0];
    assert_eq!(view.about, ["About views."]);
    let names: Vec<&str> = view.keys.iter().map(|k| k.name.as_str()).collect();
    assert_eq!(names, ["height", "width", "kinds"], "the file's order");
    assert_eq!(view.keys[1].meaning, ["See `height`."], "a key right below another shares its comment");
    assert_eq!(view.keys[2].default, "[ \"a\", \"b]\", ]", "a bracket inside a string does not close the array");
    let page = r.to_markdown();
    assert!(page.contains("\n## `[view]`\n\nAbout views.\n\n| key | default | meaning |"), "{page}");
    assert!(page.contains("| `kinds` | `[ \"a\", \"b]\", ]` | Kinds: a \\| b, under \\<root> or `<root>`. |"), "pipes and tags outside code are escaped: {page}");
    assert!(page.contains("[`[run]`](#run)"), "{page}");
    assert!(r.stale_keys(&page).is_empty(), "{:?}", r.stale_keys(&page));
}

#[test]
fn names_missing_stale_and_unknown_keys() {
    let r = Reference::parse(SAMPLE).unwrap();
    let page = r.to_markdown();
    let edited = page
        .replace("| `width` | `8` |", "| `width` | `9` |")
        .replace("| `seed` | `1` | Master seed. |\n", "")
        .replace("| `height` |", "| `depth` | `1` | Gone. |\n| `height` |");
    let mut problems = r.stale_keys(&edited);
    problems.sort();
    assert_eq!(problems, ["missing: run.seed", "stale: view.width", "unknown: view.depth"]);
    let no_section = page.replace("## `[run]`", "## run");
    assert_eq!(r.stale_keys(&no_section), ["missing section: run"]);
}

#[test]
fn refuses_layouts_it_cannot_read() {
    let undocumented = "[a]\n# One.\nx = 1\n\ny = 2\n";
    assert!(matches!(Reference::parse(undocumented), Err(ReferenceError::Undocumented { line: 5, ref key }) if key == "a.y"));
    let outside = "x = 1\n[a]\n# One.\ny = 2\n";
    assert!(matches!(Reference::parse(outside), Err(ReferenceError::KeyOutsideSection { line: 1, .. })));
    let detached = "[a]\n# One.\nx = 1\n# Dangling.\n\n";
    assert!(matches!(Reference::parse(detached), Err(ReferenceError::DetachedComment { line: 4 })));
    let unclosed = "[a]\n# One.\nx = [1,\n";
    assert!(matches!(Reference::parse(unclosed), Err(ReferenceError::Unterminated { line: 3, .. })));
    let inline_comment = "[a]\n# One.\nx = 1 # trailing\n";
    assert!(matches!(Reference::parse(inline_comment), Err(ReferenceError::InlineComment { line: 3, .. })));
    let hash_in_string = "[a]\n# One.\nx = \"#1\"\n";
    assert_eq!(Reference::parse(hash_in_string).unwrap().sections[0].keys[0].default, "\"#1\"");
    let nested = "[a]\n# One.\nb.c = 1\n";
    assert!(matches!(Reference::parse(nested), Err(ReferenceError::Unrecognised { line: 3, .. })));
    let garbage = "[a]\n# One.\nnot a key\n";
    assert!(matches!(Reference::parse(garbage), Err(ReferenceError::Unrecognised { line: 3, .. })));
}

#[test]
fn the_defaults_file_reads_completely() {
    let r = Reference::parse(DEFAULT_TOML).unwrap();
    let defaults: toml::Table = DEFAULT_TOML.parse().unwrap();
    let sections: Vec<&str> = r.sections.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(sections, ["run", "env", "render", "model", "exploration", "learner", "augment", "actor", "distributed", "protocol", "remote"]);
    let keys: usize = r.sections.iter().map(|s| s.keys.len()).sum();
    let expected: usize = defaults.values().map(|t| t.as_table().unwrap().len()).sum();
    assert_eq!(keys, expected);
    assert!(r.sections.iter().flat_map(|s| &s.keys).all(|k| !k.meaning.is_empty()));
}
