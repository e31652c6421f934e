//! The configuration reference page (`docs/configuration.md`), rendered from the text of
//! `configs/default.toml`, so that the page cannot drift from the defaults: every `[section]`,
//! every `key = value` and the comment lines above it become a Markdown table per section.
//!
//! Layout rules of the defaults file, which [`Reference::parse`] enforces:
//! - comment lines before the first section describe the whole file;
//! - comment lines right after a `[section]` header, ended by a blank line, describe the section;
//! - the comment lines right above a key describe it; a key on the line after another key with
//!   no comment of its own shares that key's description (`image_height`, `image_width`);
//! - a `#` line alone separates paragraphs.

use std::collections::BTreeSet;

/// Why the defaults' text could not be turned into a reference.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// The text is not valid TOML.
    #[error("not valid TOML: {0}")]
    Toml(String),
    /// A `key = value` line before any `[section]` header.
    #[error("line {line}: key `{key}` stands before any [section]")]
    KeyOutsideSection { line: usize, key: String },
    /// A line that is none of: blank, comment, `[section]`, `key = value` (or its continuation).
    #[error("line {line}: expected a comment, a [section] header or key = value, got `{text}`")]
    Unrecognised { line: usize, text: String },
    /// A key with no comment above it and no key right above it to share one with.
    #[error("line {line}: `{key}` has no comment describing it")]
    Undocumented { line: usize, key: String },
    /// Comment lines followed by a blank line where they can describe neither the file, a
    /// section nor a key.
    #[error("line {line}: comment is attached to nothing (a blank line follows it)")]
    DetachedComment { line: usize },
    /// A comment after a value on its line: the reference takes descriptions from the lines above.
    #[error("line {line}: `{key}` has a comment after its value; put it on the lines above")]
    InlineComment { line: usize, key: String },
    /// A value whose brackets are still open at the end of the file.
    #[error("line {line}: the value of `{key}` is not closed")]
    Unterminated { line: usize, key: String },
    /// The line reading and the TOML parser disagree about a key (a layout this reader does not
    /// understand, e.g. nested tables).
    #[error("`{key}`: {what}")]
    Disagree { key: String, what: String },
}

/// One `key = value` of the defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct Key {
    pub name: String,
    /// The value exactly as the defaults file writes it.
    pub default: String,
    /// The comment above it, one paragraph per `#`-separated block.
    pub meaning: Vec<String>,
}

/// One `[section]` of the defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    pub name: String,
    pub about: Vec<String>,
    pub keys: Vec<Key>,
}

/// Every section and key of a defaults file, in the file's order.
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    pub intro: Vec<String>,
    pub sections: Vec<Section>,
}

/// Where the page tells the reader how it is made; part of the rendered text.
const GENERATED_NOTE: &str = "Generated from [`configs/default.toml`](../configs/default.toml) (its values and comments) \
by `navrl::config::reference`; do not edit by hand. After changing the defaults, regenerate it with \
`NAVRL_BLESS=1 cargo test --release -p shared --test docs` (the same test fails while the page is out of date).";

impl Reference {
    /// Reads the sections, keys, values and comments of a defaults file.
    pub fn parse(text: &str) -> Result<Self, ReferenceError> {
        let mut r = Reference { intro: Vec::new(), sections: Vec::new() };
        let mut pending: Vec<String> = Vec::new();
        let mut pending_line = 0;
        // The previous line was a key of the current section (a following key may share its comment).
        let mut after_key = false;
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
        while let Some((n, raw)) = lines.next() {
            let line = raw.trim();
            if line.is_empty() {
                if !pending.is_empty() {
                    match r.sections.last_mut() {
                        None if r.intro.is_empty() => r.intro = paragraphs(&pending),
                        Some(s) if s.keys.is_empty() && s.about.is_empty() => s.about = paragraphs(&pending),
                        _ => return Err(ReferenceError::DetachedComment { line: pending_line }),
                    }
                    pending.clear();
                }
                after_key = false;
            } else if let Some(c) = line.strip_prefix('#') {
                if pending.is_empty() {
                    pending_line = n;
                }
                pending.push(c.strip_prefix(' ').unwrap_or(c).trim_end().to_string());
                after_key = false;
            } else if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                if !pending.is_empty() {
                    return Err(ReferenceError::DetachedComment { line: pending_line });
                }
                r.sections.push(Section { name: name.trim().to_string(), about: Vec::new(), keys: Vec::new() });
                after_key = false;
            } else if let Some((k, v)) = line.split_once('=') {
                let key = k.trim().to_string();
                if key.is_empty() || !key.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-') {
                    return Err(ReferenceError::Unrecognised { line: n, text: line.to_string() });
                }
                let Some(section) = r.sections.last_mut() else { return Err(ReferenceError::KeyOutsideSection { line: n, key }) };
                let mut default = v.trim().to_string();
                while scan(&default).0 > 0 {
                    let Some((_, more)) = lines.next() else { return Err(ReferenceError::Unterminated { line: n, key }) };
                    default.push(' ');
                    default.push_str(more.trim());
                }
                if scan(&default).1 {
                    return Err(ReferenceError::InlineComment { line: n, key });
                }
                let meaning = if !pending.is_empty() {
                    paragraphs(&std::mem::take(&mut pending))
                } else if after_key {
                    let first = section.keys.last().map(|k| k.name.clone()).unwrap_or_default();
                    vec![format!("See `{first}`.")]
                } else {
                    return Err(ReferenceError::Undocumented { line: n, key: format!("{}.{key}", section.name) });
                };
                section.keys.push(Key { name: key, default, meaning });
                after_key = true;
            } else {
                return Err(ReferenceError::Unrecognised { line: n, text: line.to_string() });
            }
        }
        if !pending.is_empty() {
            return Err(ReferenceError::DetachedComment { line: pending_line });
        }
        r.check_against_toml(text)?;
        Ok(r)
    }

    /// The TOML parser must see exactly the sections, keys and values this reader saw.
    fn check_against_toml(&self, text: &str) -> Result<(), ReferenceError> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| ReferenceError::Toml(e.message().to_string()))?;
        let mut parsed = BTreeSet::new();
        for (section, value) in &table {
            let Some(keys) = value.as_table() else {
                return Err(ReferenceError::Disagree { key: section.clone(), what: "is a value outside any section".into() });
            };
            for (key, value) in keys {
                if value.is_table() {
                    return Err(ReferenceError::Disagree { key: format!("{section}.{key}"), what: "nested tables are not supported".into() });
                }
                parsed.insert(format!("{section}.{key}"));
            }
        }
        let mut read = BTreeSet::new();
        for s in &self.sections {
            for k in &s.keys {
                let dotted = format!("{}.{}", s.name, k.name);
                let expected = table.get(&s.name).and_then(|t| t.get(&k.name));
                let mine = format!("v = {}", k.default).parse::<toml::Table>().ok().and_then(|mut t| t.remove("v"));
                if expected.is_none() || mine.as_ref() != expected {
                    return Err(ReferenceError::Disagree { key: dotted, what: format!("value `{}` reads differently as TOML", k.default) });
                }
                read.insert(dotted);
            }
        }
        if let Some(k) = parsed.difference(&read).next() {
            return Err(ReferenceError::Disagree { key: k.clone(), what: "the TOML parser finds it, the line reader does not".into() });
        }
        Ok(())
    }

    /// The reference page, one table per section in the file's order.
    pub fn to_markdown(&self) -> String {
        let mut out = String::from("# Configuration reference\n\n");
        out.push_str(GENERATED_NOTE);
        out.push_str("\n\n");
        for p in &self.intro {
            out.push_str(&prose(p));
            out.push_str("\n\n");
        }
        out.push_str("Sections: ");
        let links: Vec<String> = self.sections.iter().map(|s| format!("[`[{0}]`](#{0})", s.name)).collect();
        out.push_str(&links.join(", "));
        out.push_str(".\n");
        for s in &self.sections {
            out.push_str(&format!("\n{}\n\n", heading(&s.name)));
            for p in &s.about {
                out.push_str(&prose(p));
                out.push_str("\n\n");
            }
            out.push_str("| key | default | meaning |\n| --- | --- | --- |\n");
            for k in &s.keys {
                out.push_str(&row(k));
                out.push('\n');
            }
        }
        out
    }

    /// What `page` lacks or has wrong, key by key: `missing: section.key` (no row), `stale:
    /// section.key` (a row with another default or meaning), `unknown: section.key` (a row for a
    /// key the defaults do not have), `missing section: name`. Empty when every row is current.
    pub fn stale_keys(&self, page: &str) -> Vec<String> {
        let mut problems = Vec::new();
        for s in &self.sections {
            let Some(body) = section_body(page, &s.name) else {
                problems.push(format!("missing section: {}", s.name));
                continue;
            };
            let rows: Vec<&str> = body.lines().filter(|l| l.starts_with("| `")).collect();
            for k in &s.keys {
                let prefix = format!("| `{}` |", k.name);
                match rows.iter().find(|r| r.starts_with(&prefix)) {
                    None => problems.push(format!("missing: {}.{}", s.name, k.name)),
                    Some(r) if *r != row(k) => problems.push(format!("stale: {}.{}", s.name, k.name)),
                    Some(_) => {}
                }
            }
            for r in rows {
                let name = r.trim_start_matches("| `").split('`').next().unwrap_or_default();
                if !s.keys.iter().any(|k| k.name == name) {
                    problems.push(format!("unknown: {}.{name}", s.name));
                }
            }
        }
        problems
    }
}

/// Comment lines joined into paragraphs; an empty comment line separates them.
fn paragraphs(lines: &[String]) -> Vec<String> {
    lines.split(|l| l.is_empty()).filter(|p| !p.is_empty()).map(|p| p.join(" ")).collect()
}

/// Open `[`/`{` minus closed ones outside quoted strings, and whether a `#` (a comment) stands
/// outside them.
fn scan(value: &str) -> (i32, bool) {
    let (mut depth, mut comment, mut quote, mut escaped) = (0, false, None, false);
    for c in value.chars() {
        match quote {
            Some(q) => {
                if escaped {
                    escaped = false;
                } else if c == '\\' && q == '"' {
                    escaped = true;
                } else if c == q {
                    quote = None;
                }
            }
            None => match c {
                '"' | '\'' => quote = Some(c),
                '[' | '{' => depth += 1,
                ']' | '}' => depth -= 1,
                '#' => comment = true,
                _ => {}
            },
        }
    }
    (depth, comment)
}

/// A table row: `| `key` | `default` | meaning |`.
fn row(k: &Key) -> String {
    format!("| `{}` | `{}` | {} |", k.name, k.default.replace('|', "\\|"), cell(&k.meaning.join(" ")))
}

/// `<` escaped outside code spans, where `<run id>` would read as an HTML tag.
fn prose(text: &str) -> String {
    let parts: Vec<String> = text
        .split('`')
        .enumerate()
        .map(|(i, part)| if i % 2 == 0 { part.replace('<', "\\<") } else { part.to_string() })
        .collect();
    parts.join("`")
}

/// A table cell: prose with `|` escaped too (GFM splits cells on it even inside code spans).
fn cell(text: &str) -> String {
    prose(text).replace('|', "\\|")
}

/// A section's heading on the page; its GitHub anchor is the bare section name.
fn heading(name: &str) -> String {
    format!("## `[{name}]`")
}

/// The text between a section's heading and the next `## ` heading.
fn section_body<'a>(page: &'a str, name: &str) -> Option<&'a str> {
    let h = format!("\n{}\n", heading(name));
    let start = page.find(&h)? + h.len();
    let rest = &page[start..];
    Some(rest.find("\n## ").map_or(rest, |end| &rest[..end]))
}

#[cfg(test)]
#[path = "reference_tests.rs"]
mod tests;
