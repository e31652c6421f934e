//! Layering of configuration sources. Every key a file or `--set` names must exist in the
//! defaults and keep the defaults' type, so a mistake is reported against the layer that made
//! it, with the key and what was expected.

use std::collections::HashMap;
use std::path::Path;

use super::{Config, DEFAULT_TOML};

/// Why a configuration could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The config file could not be read.
    #[error("{origin}: cannot read config file: {source}")]
    Io { origin: String, #[source] source: std::io::Error },
    /// The config file is not valid TOML.
    #[error("{origin}: not valid TOML: {message}")]
    Syntax { origin: String, message: String },
    /// A `--set` argument is not `section.key=value`.
    #[error("--set {arg}: expected section.key=value")]
    BadSet { arg: String },
    /// A key that the configuration does not have.
    #[error("{origin}: unknown key `{key}`{hint}")]
    UnknownKey { origin: String, key: String, hint: String },
    /// A value of the wrong type.
    #[error("{origin}: `{key}`: expected {expected}, got {got}")]
    WrongType { origin: String, key: String, expected: String, got: String },
    /// A value of the right type outside its allowed range or set.
    #[error("{origin}: `{key}`: {message}")]
    Invalid { origin: String, key: String, message: String },
}

#[derive(Debug)]
/// Builds a [`Config`] from the defaults plus files and `--set` overrides, in call order.
pub struct ConfigLoader {
    defaults: toml::Table,
    merged: toml::Table,
    /// Dotted key → the layer that last set it, for error messages.
    origins: HashMap<String, String>,
}

impl Default for ConfigLoader {
    fn default() -> Self {
        Self::new()
    }
}

impl ConfigLoader {
    pub fn new() -> Self {
        let defaults: toml::Table = DEFAULT_TOML.parse().expect("configs/default.toml is valid TOML (tested)");
        Self { merged: defaults.clone(), defaults, origins: HashMap::new() }
    }

    /// Layers a TOML file on top.
    pub fn file(&mut self, path: &Path) -> Result<&mut Self, ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io { origin: origin.clone(), source: e })?;
        self.text(&text, &origin)
    }

    /// Layers TOML text on top; `origin` names it in errors.
    pub fn text(&mut self, text: &str, origin: &str) -> Result<&mut Self, ConfigError> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| ConfigError::Syntax { origin: origin.into(), message: e.to_string().trim().to_string() })?;
        let defaults = self.defaults.clone();
        merge(&mut self.merged, &defaults, table, "", origin, &mut self.origins)?;
        Ok(self)
    }

    /// Layers one `section.key=value`; a value that is not TOML is taken as a string, so
    /// `--set model.fusion=hadamard` needs no quotes.
    pub fn set(&mut self, arg: &str) -> Result<&mut Self, ConfigError> {
        let (key, value) = arg.split_once('=').ok_or_else(|| ConfigError::BadSet { arg: arg.into() })?;
        let key = key.trim();
        let path: Vec<&str> = key.split('.').collect();
        if key.is_empty() || path.iter().any(|p| p.is_empty()) {
            return Err(ConfigError::BadSet { arg: arg.into() });
        }
        let value = value.trim();
        let parsed: toml::Value = match format!("v = {value}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(value.into())),
            Err(_) => toml::Value::String(value.into()),
        };
        let mut table = toml::Table::new();
        let mut cursor = &mut table;
        for p in &path[..path.len() - 1] {
            cursor = cursor
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .expect("just inserted a table");
        }
        cursor.insert(path[path.len() - 1].to_string(), parsed);
        let defaults = self.defaults.clone();
        merge(&mut self.merged, &defaults, table, "", &format!("--set {arg}"), &mut self.origins)?;
        Ok(self)
    }

    /// Deserialises and validates the merged configuration.
    pub fn finish(&self) -> Result<Config, ConfigError> {
        let text = toml::to_string(&self.merged).expect("a TOML table always serialises");
        let de = toml::Deserializer::new(&text);
        let cfg: Config = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            ConfigError::Invalid { origin: self.origin(&key), key, message: e.inner().message().to_string() }
        })?;
        super::validate::validate(&cfg).map_err(|(key, message)| ConfigError::Invalid {
            origin: self.origin(key),
            key: key.to_string(),
            message,
        })?;
        Ok(cfg)
    }

    fn origin(&self, key: &str) -> String {
        self.origins.get(key).cloned().unwrap_or_else(|| "configs/default.toml".to_string())
    }
}

fn merge(
    into: &mut toml::Table,
    defaults: &toml::Table,
    over: toml::Table,
    prefix: &str,
    origin: &str,
    origins: &mut HashMap<String, String>,
) -> Result<(), ConfigError> {
    for (k, v) in over {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        let Some(default) = defaults.get(&k) else {
            let known: Vec<&str> = defaults.keys().map(|s| s.as_str()).collect();
            let hint = format!(" ({} {})", if prefix.is_empty() { "sections are" } else { "keys here are" }, known.join(", "));
            return Err(ConfigError::UnknownKey { origin: origin.into(), key, hint });
        };
        match (default, v) {
            (toml::Value::Table(d), toml::Value::Table(t)) => {
                let slot = into.get_mut(&k).and_then(|x| x.as_table_mut()).expect("merged keeps the defaults' shape");
                merge(slot, d, t, &key, origin, origins)?;
            }
            (d, v) => {
                let v = coerce(d, v).map_err(|got| ConfigError::WrongType {
                    origin: origin.into(),
                    key: key.clone(),
                    expected: describe(d),
                    got,
                })?;
                into.insert(k, v);
                origins.insert(key, origin.to_string());
            }
        }
    }
    Ok(())
}

/// Accepts `v` where the default is `d`: same type, or an integer where a float is expected.
fn coerce(d: &toml::Value, v: toml::Value) -> Result<toml::Value, String> {
    use toml::Value as V;
    match (d, v) {
        (V::Float(_), V::Integer(i)) => Ok(V::Float(i as f64)),
        (V::Array(da), V::Array(va)) => {
            let elem = da.first();
            let mut out = Vec::with_capacity(va.len());
            for x in va {
                out.push(match elem {
                    Some(e) => coerce(e, x)?,
                    None => x,
                });
            }
            Ok(V::Array(out))
        }
        (d, v) if std::mem::discriminant(d) == std::mem::discriminant(&v) => Ok(v),
        (_, v) => Err(format!("{} {v}", v.type_str())),
    }
}

fn describe(d: &toml::Value) -> String {
    match d {
        toml::Value::Array(a) => match a.first() {
            Some(e) => format!("an array of {}s (default {d})", e.type_str()),
            None => "an array".into(),
        },
        other => format!("a {} (default {other})", other.type_str()),
    }
}
