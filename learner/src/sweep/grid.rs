//! The sweep's grid: which fusions, explorations, trust-region settings, seeds (and maps) to
//! train. A small file format of its own, a `[sweep]` table given with `--grid FILE`, so the
//! training configuration keeps only what one run needs:
//!
//! ```toml
//! [sweep]
//! fusions = ["concat", "hadamard"]            # default: concat, hadamard, gated_attention
//! explorations = ["epsilon_categorical"]       # default: the paper's three (not adaptive)
//! trust_region = [true, false]                 # default: both
//! seeds = 3                                    # a count (seeds 1..=3) or a list: [1, 5, 9]
//! maps = ["builtin:town02"]                    # default: the configured map
//! ```

use std::collections::HashSet;
use std::path::Path;

use navrl::config::{Exploration, Fusion};
use serde::Deserialize;

use crate::report::runs::map_label;

/// Why a grid file cannot be used; every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    #[error("{file}: cannot read grid file: {source}")]
    Io { file: String, #[source] source: std::io::Error },
    #[error("{file}: {message}")]
    Format { file: String, message: String },
    #[error("{file}: `sweep.{key}`: {message}")]
    Invalid { file: String, key: &'static str, message: String },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridFile {
    sweep: GridTable,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridTable {
    fusions: Option<Vec<Fusion>>,
    explorations: Option<Vec<Exploration>>,
    trust_region: Option<Vec<bool>>,
    /// Read by hand: a count or a list, with a message that says so.
    seeds: Option<toml::Value>,
    maps: Option<Vec<String>>,
}

/// The settings a sweep trains.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    pub fusions: Vec<Fusion>,
    pub explorations: Vec<Exploration>,
    pub trust_region: Vec<bool>,
    pub seeds: Vec<u64>,
    /// `None`: every run uses the configured map (and run names carry no map label).
    pub maps: Option<Vec<String>>,
}

/// One run of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// Folder name under `runs/`: `[<map>-]<fusion>-<exploration>-<tr|notr>-s<seed>`.
    pub name: String,
    /// `--set` arguments that make the run this setting.
    pub sets: Vec<String>,
    pub map: Option<String>,
}

impl Grid {
    /// The paper's grid: 3 fusions × 3 explorations × trust region on/off × `seeds` seeds.
    pub fn paper(seeds: u64) -> Grid {
        Grid {
            fusions: vec![Fusion::Concat, Fusion::Hadamard, Fusion::GatedAttention],
            // The paper's three; `adaptive` is this project's and is run when a grid names it.
            explorations: vec![Exploration::EpsilonGreedy, Exploration::Categorical, Exploration::EpsilonCategorical],
            trust_region: vec![true, false],
            seeds: (1..=seeds).collect(),
            maps: None,
        }
    }

    pub fn load(path: &Path) -> Result<Grid, GridError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| GridError::Io { file: file.clone(), source })?;
        Grid::parse(&text, &file)
    }

    /// Reads a grid file's text; keys it leaves out keep the paper's grid (3 seeds).
    pub fn parse(text: &str, file: &str) -> Result<Grid, GridError> {
        let raw: GridFile = toml::from_str(text).map_err(|e| GridError::Format { file: file.into(), message: e.message().to_string() })?;
        let t = raw.sweep;
        let invalid = |key: &'static str, message: String| GridError::Invalid { file: file.into(), key, message };
        let mut g = Grid::paper(3);
        if let Some(f) = t.fusions {
            g.fusions = f;
        }
        if let Some(e) = t.explorations {
            g.explorations = e;
        }
        if let Some(tr) = t.trust_region {
            g.trust_region = tr;
        }
        if let Some(s) = t.seeds {
            let bad = || invalid("seeds", "expected a count of seeds (e.g. 3) or a list of seeds (e.g. [1, 5, 9])".into());
            g.seeds = match s {
                toml::Value::Integer(n) if n >= 1 => (1..=n as u64).collect(),
                toml::Value::Array(xs) => xs.iter().map(|x| x.as_integer().filter(|&n| n >= 0).map(|n| n as u64)).collect::<Option<Vec<u64>>>().ok_or_else(bad)?,
                _ => return Err(bad()),
            };
        }
        if let Some(m) = t.maps {
            g.maps = Some(m);
        }
        g.check().map_err(|(key, message)| invalid(key, message))?;
        Ok(g)
    }

    /// Non-empty lists without repeats, and maps whose labels (in run names) differ.
    fn check(&self) -> Result<(), (&'static str, String)> {
        fn distinct<T: std::fmt::Debug + PartialEq>(key: &'static str, xs: &[T]) -> Result<(), (&'static str, String)> {
            if xs.is_empty() {
                return Err((key, "must list at least one value".into()));
            }
            for (i, x) in xs.iter().enumerate() {
                if xs[..i].contains(x) {
                    return Err((key, format!("{x:?} is listed twice")));
                }
            }
            Ok(())
        }
        distinct("fusions", &self.fusions)?;
        distinct("explorations", &self.explorations)?;
        distinct("trust_region", &self.trust_region)?;
        distinct("seeds", &self.seeds)?;
        if let Some(maps) = &self.maps {
            distinct("maps", maps)?;
            let mut seen = HashSet::new();
            for m in maps {
                if !seen.insert(map_label(m)) {
                    return Err(("maps", format!("two maps would share the run-name label `{}`", map_label(m))));
                }
            }
        }
        Ok(())
    }

    /// The grid as a grid file, for the sweep folder.
    pub fn to_toml(&self) -> String {
        let list = |xs: Vec<String>| format!("[{}]", xs.join(", "));
        let q = |s: &str| toml::Value::String(s.to_string()).to_string();
        let mut s = String::from("[sweep]\n");
        s.push_str(&format!("fusions = {}\n", list(self.fusions.iter().map(|f| q(f.name())).collect())));
        s.push_str(&format!("explorations = {}\n", list(self.explorations.iter().map(|e| q(e.name())).collect())));
        s.push_str(&format!("trust_region = {}\n", list(self.trust_region.iter().map(|b| b.to_string()).collect())));
        s.push_str(&format!("seeds = {}\n", list(self.seeds.iter().map(|n| n.to_string()).collect())));
        if let Some(maps) = &self.maps {
            s.push_str(&format!("maps = {}\n", list(maps.iter().map(|m| q(m)).collect())));
        }
        s
    }

    /// Every run, maps outermost and seeds innermost, so the settings of Table I fill in
    /// seed by seed across the grid rather than one setting at a time.
    pub fn jobs(&self) -> Vec<Job> {
        let maps: Vec<Option<&String>> = match &self.maps {
            Some(m) => m.iter().map(Some).collect(),
            None => vec![None],
        };
        let mut jobs = Vec::new();
        for map in maps {
            for &seed in &self.seeds {
                for &f in &self.fusions {
                    for &e in &self.explorations {
                        for &tr in &self.trust_region {
                            let prefix = map.map_or(String::new(), |m| format!("{}-", map_label(m)));
                            jobs.push(Job {
                                name: format!("{prefix}{}-{}-{}-s{seed}", f.name(), e.name(), if tr { "tr" } else { "notr" }),
                                sets: vec![
                                    format!("model.fusion={}", f.name()),
                                    format!("exploration.exploration={}", e.name()),
                                    format!("learner.trust_region={tr}"),
                                    format!("run.seed={seed}"),
                                ],
                                map: map.cloned(),
                            });
                        }
                    }
                }
            }
        }
        jobs
    }
}

/// What a sweep does with a run folder it finds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunState {
    /// `summary.json` exists: finished, skipped.
    Done,
    /// A checkpoint but no summary: continued with `--resume`.
    Resume,
    /// Nothing usable (no folder, or a start that never checkpointed): trained from scratch.
    Fresh,
}

pub fn state_of(dir: &Path) -> RunState {
    if dir.join("summary.json").is_file() {
        RunState::Done
    } else if dir.join("checkpoints/latest").is_file() && dir.join("config.toml").is_file() {
        RunState::Resume
    } else {
        RunState::Fresh
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_grid_is_the_papers_18_settings_per_seed() {
        let jobs = Grid::paper(3).jobs();
        assert_eq!(jobs.len(), 54);
        assert_eq!(jobs[0].name, "concat-epsilon_greedy-tr-s1");
        assert_eq!(jobs[1].name, "concat-epsilon_greedy-notr-s1");
        assert_eq!(jobs[17].name, "gated_attention-epsilon_categorical-notr-s1");
        assert_eq!(jobs[18].name, "concat-epsilon_greedy-tr-s2");
        assert_eq!(jobs[0].sets, ["model.fusion=concat", "exploration.exploration=epsilon_greedy", "learner.trust_region=true", "run.seed=1"]);
        let names: HashSet<&str> = jobs.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names.len(), 54, "names are unique");
    }

    #[test]
    fn a_grid_file_narrows_and_round_trips() {
        let g = Grid::parse("[sweep]\nfusions = [\"concat\", \"hadamard\"]\nexplorations = [\"categorical\"]\nseeds = [4, 9]\nmaps = [\"builtin:town02\", \"world/maps/example/map.toml\"]\n", "g.toml").unwrap();
        assert_eq!(g.trust_region, vec![true, false], "left-out keys keep the paper's grid");
        let jobs = g.jobs();
        // maps × fusions × trust region × seeds (one exploration).
        assert_eq!(jobs.len(), 2 * 2 * 2 * 2);
        assert_eq!(jobs[0].name, "town02-concat-categorical-tr-s4");
        assert_eq!(jobs[0].map.as_deref(), Some("builtin:town02"));
        assert_eq!(jobs[15].name, "example-hadamard-categorical-notr-s9");
        assert_eq!(Grid::parse(&g.to_toml(), "again").unwrap(), g);
        assert_eq!(Grid::parse("[sweep]\nseeds = 2\n", "g").unwrap().seeds, vec![1, 2]);
    }

    #[test]
    fn bad_grid_files_name_file_and_key() {
        let err = |text: &str| Grid::parse(text, "g.toml").unwrap_err().to_string();
        assert!(err("[sweep]\nfusions = []\n").contains("g.toml: `sweep.fusions`: must list at least one value"));
        assert!(err("[sweep]\nseeds = 0\n").contains("g.toml: `sweep.seeds`: expected a count"));
        assert!(err("[sweep]\nseeds = [1, 1]\n").contains("`sweep.seeds`: 1 is listed twice"));
        assert!(err("[sweep]\nseeds = [\"a\"]\n").contains("`sweep.seeds`: expected"));
        assert!(err("[sweep]\nfusions = [\"dot\"]\n").contains("g.toml: unknown variant `dot`"), "{}", err("[sweep]\nfusions = [\"dot\"]\n"));
        assert!(err("[sweep]\nfusion = [\"concat\"]\n").contains("unknown field `fusion`"));
        assert!(err("[model]\nfusion = \"concat\"\n").starts_with("g.toml: "));
        assert!(err("[sweep]\nmaps = [\"a/map.toml\", \"b/a.toml\"]\n").contains("share the run-name label `a`"));
    }

    #[test]
    fn run_folders_are_classified_by_what_they_hold() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path().join("run");
        assert_eq!(state_of(&d), RunState::Fresh);
        std::fs::create_dir_all(d.join("checkpoints")).unwrap();
        std::fs::write(d.join("config.toml"), "").unwrap();
        assert_eq!(state_of(&d), RunState::Fresh, "started but never checkpointed");
        std::fs::write(d.join("checkpoints/latest"), "ep0000100").unwrap();
        assert_eq!(state_of(&d), RunState::Resume);
        std::fs::write(d.join("summary.json"), "{}").unwrap();
        assert_eq!(state_of(&d), RunState::Done);
    }
}
