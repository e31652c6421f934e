//! Reading the JSON files runs and benchmarks write (`summary.json`, `profile.json`, a bench's
//! results), with the file named in every error.

use std::path::Path;

use anyhow::{Context, Result};
use serde_json::Value;

/// The JSON value in `path`.
pub fn read_json(path: &Path) -> Result<Value> {
    let text = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_slice(&text).with_context(|| format!("{} is not valid JSON", path.display()))
}
