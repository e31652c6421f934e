//! Reading run folders back: the resolved config (which setting it is), `summary.json` (test
//! results, present once a run finished) and `metrics.csv` (the learning curves).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use navrl::config::{Config, ConfigLoader, Exploration, Fusion};
use navrl::env::SuccessRule;
use serde::Deserialize;

/// The fields of `summary.json` the report uses (the file has more). The fields after
/// `wall_seconds` came with the appearance and held-out splits; summaries written before them
/// lack them, so they default to "not there".
#[derive(Clone, Debug, Default, Deserialize)]
pub struct RunSummary {
    pub test_success_rate: f64,
    pub test_mean_return: f64,
    pub train_episodes: u64,
    pub wall_seconds: f64,
    /// `env.appearance` of the run: fixed | variants | per_visit.
    #[serde(default)]
    pub appearance: Option<String>,
    /// How success was judged, in words.
    #[serde(default)]
    pub success_rule: Option<String>,
    /// The test on held-out rendering conditions; null when the world's pictures never vary.
    #[serde(default)]
    pub test_unseen_conditions: Option<SplitSummary>,
    /// The test on held-out goals; null when no goal was held out.
    #[serde(default)]
    pub test_unseen_goals: Option<SplitSummary>,
    /// A uniformly random policy's success on the main test's episodes; summaries written
    /// before the field lack it.
    #[serde(default)]
    pub test_chance_success_rate: Option<f64>,
}

/// One held-out test split of `summary.json`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
pub struct SplitSummary {
    pub success_rate: f64,
    #[serde(default)]
    pub mean_return: f64,
    #[serde(default)]
    pub mean_length: f64,
    #[serde(default)]
    pub episodes: usize,
    /// A uniformly random policy's success on the split's episodes.
    #[serde(default)]
    pub chance_success_rate: Option<f64>,
}

/// One evaluation row of `metrics.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalRow {
    pub episode: u64,
    pub eval_return: f64,
    pub eval_success: f64,
    pub policy_entropy: f64,
    /// `perf/rss_mb` and `perf/replay_mb`: the learner's resident memory and its replay's,
    /// in MB; `None` for runs written before these columns, or where a cell is empty.
    pub memory: Option<Memory>,
}

/// The learner's memory at an evaluation row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Memory {
    pub rss_mb: f64,
    pub replay_mb: f64,
}

/// The setting a run trained: one cell of Table I.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Setting {
    pub fusion: Fusion,
    pub exploration: Exploration,
    pub trust_region: bool,
}

impl Setting {
    /// Table I's order: fusion rows, then exploration, trust region before none.
    pub fn order(&self) -> (usize, usize, bool) {
        let f = Fusion::ALL.iter().position(|&x| x == self.fusion).unwrap_or(usize::MAX);
        let e = Exploration::ALL.iter().position(|&x| x == self.exploration).unwrap_or(usize::MAX);
        (f, e, !self.trust_region)
    }

    /// `concat-epsilon_greedy-tr`, as in run folder names.
    pub fn slug(&self) -> String {
        format!("{}-{}-{}", self.fusion.name(), self.exploration.name(), if self.trust_region { "tr" } else { "notr" })
    }
}

/// A run folder as read back.
#[derive(Clone, Debug)]
pub struct Run {
    pub dir: PathBuf,
    pub name: String,
    pub config: Config,
    pub setting: Setting,
    /// `None` while the run has not finished.
    pub summary: Option<RunSummary>,
    pub rows: Vec<EvalRow>,
    /// `curves.csv`: every test split at each checkpoint (`curves`); empty until measured.
    pub curves: Vec<super::curves::CurveRow>,
}

impl Run {
    pub fn load(dir: &Path) -> Result<Run> {
        let config_path = dir.join("config.toml");
        let mut l = ConfigLoader::new();
        l.file(&config_path)?;
        let config = l.finish()?;
        let setting = Setting {
            fusion: config.model.fusion,
            exploration: config.exploration.exploration,
            trust_region: config.learner.trust_region,
        };
        let summary_path = dir.join("summary.json");
        let summary = match std::fs::read(&summary_path) {
            Ok(bytes) => Some(serde_json::from_slice(&bytes).with_context(|| format!("{}: not a summary.json of a run", summary_path.display()))?),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(e).with_context(|| format!("reading {}", summary_path.display())),
        };
        let metrics_path = dir.join("metrics.csv");
        let rows = match std::fs::read_to_string(&metrics_path) {
            Ok(text) => parse_metrics(&text).with_context(|| format!("{}", metrics_path.display()))?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(e).with_context(|| format!("reading {}", metrics_path.display())),
        };
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| dir.display().to_string());
        let curves = super::curves::read(dir)?;
        Ok(Run { dir: dir.to_path_buf(), name, config, setting, summary, rows, curves })
    }

    /// The last evaluation's mean return (the "final evaluation return" of the tables).
    pub fn final_eval_return(&self) -> Option<f64> {
        self.rows.last().map(|r| r.eval_return)
    }

    /// The run's appearance mode: its summary's, else (a summary from before the field) its config's.
    pub fn appearance(&self) -> String {
        self.summary.as_ref().and_then(|s| s.appearance.clone()).unwrap_or_else(|| self.config.env.appearance.name().to_string())
    }

    /// The run's success rule in words: its summary's, else its config's.
    pub fn success_rule(&self) -> String {
        self.summary.as_ref().and_then(|s| s.success_rule.clone()).unwrap_or_else(|| SuccessRule::from_config(&self.config.world()).describe())
    }
}

/// The rows of `metrics.csv`, columns found by name so that added columns do not matter.
pub fn parse_metrics(text: &str) -> Result<Vec<EvalRow>> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).with_context(|| format!("no `{name}` column in the header"));
    let (ep, ret, succ, ent) = (col("train_episode")?, col("charts/eval_return")?, col("charts/eval_success")?, col("charts/policy_entropy")?);
    let (rss, replay) = (col("perf/rss_mb").ok(), col("perf/replay_mb").ok());
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let cells: Vec<&str> = line.split(',').collect();
        let num = |c: usize| -> Result<f64> {
            let s = cells.get(c).with_context(|| format!("line {}: too few columns", i + 2))?;
            s.trim().parse::<f64>().with_context(|| format!("line {}: `{s}` is not a number", i + 2))
        };
        let episode = num(ep)?;
        if episode < 0.0 || episode.fract() != 0.0 {
            bail!("line {}: train_episode `{episode}` is not a count", i + 2);
        }
        let memory = match (rss, replay) {
            (Some(r), Some(p)) if cells.get(r).is_some_and(|c| !c.trim().is_empty()) => Some(Memory { rss_mb: num(r)?, replay_mb: num(p)? }),
            _ => None,
        };
        rows.push(EvalRow { episode: episode as u64, eval_return: num(ret)?, eval_success: num(succ)?, policy_entropy: num(ent)?, memory });
    }
    Ok(rows)
}

/// The run folders of `dir`: its `runs/*` when it is a sweep folder, else `dir` itself when it
/// is a run folder. Sorted by name so the report does not depend on directory order.
pub fn discover(dir: &Path) -> Result<Vec<Run>> {
    let dirs = run_folders(dir)?;
    if dirs.is_empty() {
        bail!("{}: no run folders (with config.toml) in it yet", dir.join("runs").display());
    }
    dirs.iter().map(|d| Run::load(d)).collect()
}

/// The run folders of `dir`: a sweep folder's `runs/*` that hold a `config.toml` (none yet is
/// an empty list), in name order, or `dir` itself when it is a run folder.
pub fn run_folders(dir: &Path) -> Result<Vec<PathBuf>> {
    let runs_dir = dir.join("runs");
    if runs_dir.is_dir() {
        let mut dirs = Vec::new();
        for entry in std::fs::read_dir(&runs_dir).with_context(|| format!("listing {}", runs_dir.display()))? {
            let path = entry.with_context(|| format!("listing {}", runs_dir.display()))?.path();
            // Folders a run never got to write its config into (a failed start) hold nothing to report.
            if path.join("config.toml").is_file() {
                dirs.push(path);
            }
        }
        dirs.sort();
        return Ok(dirs);
    }
    if dir.join("config.toml").is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    bail!("{}: neither a sweep folder (with runs/) nor a run folder (with config.toml)", dir.display())
}

/// A short name for a map, for file and folder names: `town02` for `builtin:town02`, the file
/// stem otherwise (the folder's name for a `map.toml`), in `[a-z0-9_]`.
pub fn map_label(spec: &str) -> String {
    let raw = match spec.strip_prefix("builtin:") {
        Some(name) => name.to_string(),
        None => {
            let p = Path::new(spec);
            let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            match p.parent().and_then(Path::file_name) {
                Some(parent) if stem == "map" => parent.to_string_lossy().into_owned(),
                _ => stem,
            }
        }
    };
    let label: String = raw.to_lowercase().chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
    if label.is_empty() {
        "map".into()
    } else {
        label
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_columns_are_found_by_name() {
        let text = "train_episode,charts/eval_success,extra,charts/eval_return,charts/policy_entropy\n100,0.5,9,-1.25,1.0\n200,0.75,9,2.5,NaN\n";
        let rows = parse_metrics(text).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0], EvalRow { episode: 100, eval_return: -1.25, eval_success: 0.5, policy_entropy: 1.0, memory: None });
        assert!(rows[1].policy_entropy.is_nan());
        let rows = parse_metrics("train_episode,charts/eval_success,charts/eval_return,charts/policy_entropy,perf/replay_mb,perf/rss_mb\n100,0.5,1,1,2.5,300\n").unwrap();
        assert_eq!(rows[0].memory, Some(Memory { rss_mb: 300.0, replay_mb: 2.5 }));
        let e = parse_metrics("train_episode,charts/eval_success,charts/eval_return,charts/policy_entropy,perf/replay_mb,perf/rss_mb\n100,0.5,1,1,y,300\n").unwrap_err();
        assert!(format!("{e:#}").contains("line 2: `y` is not a number"), "{e:#}");
        let e = parse_metrics("train_episode,charts/eval_return\n").unwrap_err();
        assert!(format!("{e:#}").contains("no `charts/eval_success` column"), "{e:#}");
        let e = parse_metrics("train_episode,charts/eval_return,charts/eval_success,charts/policy_entropy\n100,x,1,1\n").unwrap_err();
        assert!(format!("{e:#}").contains("line 2: `x` is not a number"), "{e:#}");
    }

    #[test]
    fn summaries_with_and_without_the_split_fields_parse() {
        // A summary.json from before the appearance and held-out splits, with fields the report ignores.
        let old = r#"{"test_success_rate": 0.5, "test_mean_return": 1.5, "test_mean_length": 7.0, "test_episodes": 100,
            "train_episodes": 300, "wall_seconds": 12.0, "fusion": "concat", "actors": {}}"#;
        let s: RunSummary = serde_json::from_str(old).unwrap();
        assert_eq!((s.test_success_rate, s.train_episodes), (0.5, 300));
        assert!(s.appearance.is_none() && s.success_rule.is_none() && s.test_unseen_conditions.is_none() && s.test_unseen_goals.is_none());
        let new = r#"{"test_success_rate": 0.5, "test_mean_return": 1.5, "train_episodes": 300, "wall_seconds": 12.0,
            "appearance": "per_visit", "success_rule": "goal within shortest path + 2 actions",
            "test_unseen_conditions": {"success_rate": 0.25, "mean_return": -1.0, "mean_length": 9.5, "episodes": 40},
            "test_unseen_goals": null, "held_out_goals": [3, 7], "draws": {"train": {}}}"#;
        let s: RunSummary = serde_json::from_str(new).unwrap();
        assert_eq!(s.appearance.as_deref(), Some("per_visit"));
        assert_eq!(s.test_unseen_conditions, Some(SplitSummary { success_rate: 0.25, mean_return: -1.0, mean_length: 9.5, episodes: 40, chance_success_rate: None }));
        assert!(s.test_unseen_goals.is_none() && s.test_chance_success_rate.is_none());
        let chance = r#"{"test_success_rate": 0.5, "test_mean_return": 1.5, "train_episodes": 300, "wall_seconds": 12.0, "test_chance_success_rate": 0.0625,
            "test_unseen_goals": {"success_rate": 0.25, "chance_success_rate": 0.125, "mean_return": -1.0, "mean_length": 9.5, "episodes": 40}}"#;
        let s: RunSummary = serde_json::from_str(chance).unwrap();
        assert_eq!((s.test_chance_success_rate, s.test_unseen_goals.unwrap().chance_success_rate), (Some(0.0625), Some(0.125)));
        assert!(serde_json::from_str::<RunSummary>(r#"{"test_success_rate": "high"}"#).is_err(), "a wrong type is an error, not a panic");
    }

    #[test]
    fn a_run_folder_with_an_older_summary_loads() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join("config.toml"), Config::default_config().to_toml()).unwrap();
        std::fs::write(tmp.path().join("summary.json"), r#"{"test_success_rate": 0.25, "test_mean_return": 0.0, "train_episodes": 100, "wall_seconds": 3.0}"#).unwrap();
        let run = Run::load(tmp.path()).unwrap();
        let s = run.summary.as_ref().unwrap();
        assert_eq!(s.test_success_rate, 0.25);
        assert!(s.test_unseen_conditions.is_none() && s.test_unseen_goals.is_none());
        assert_eq!(run.appearance(), "fixed");
        std::fs::write(tmp.path().join("summary.json"), "{\"test_success_rate\": ").unwrap();
        let e = Run::load(tmp.path()).unwrap_err();
        assert!(format!("{e:#}").contains("not a summary.json of a run"), "{e:#}");
    }

    #[test]
    fn appearance_and_rule_fall_back_to_the_config() {
        let config = Config::default_config();
        let setting = Setting { fusion: config.model.fusion, exploration: config.exploration.exploration, trust_region: config.learner.trust_region };
        let mut run = Run { dir: "x".into(), name: "x".into(), config, setting, summary: Some(RunSummary::default()), rows: vec![], curves: vec![] };
        assert_eq!((run.appearance().as_str(), run.success_rule().as_str()), ("fixed", "goal in fewer than 10 actions"));
        run.summary = Some(RunSummary { appearance: Some("variants".into()), success_rule: Some("goal within shortest path + 2 actions".into()), ..Default::default() });
        assert_eq!((run.appearance().as_str(), run.success_rule().as_str()), ("variants", "goal within shortest path + 2 actions"));
    }

    #[test]
    fn map_labels_are_short_file_names() {
        assert_eq!(map_label("builtin:town02"), "town02");
        assert_eq!(map_label("world/maps/example/map.toml"), "example");
        assert_eq!(map_label("/data/My Town.txt"), "my_town");
        assert_eq!(map_label(""), "map");
    }

    #[test]
    fn settings_sort_in_table_order() {
        let a = Setting { fusion: Fusion::GatedAttention, exploration: Exploration::EpsilonGreedy, trust_region: true };
        let b = Setting { fusion: Fusion::Concat, exploration: Exploration::Categorical, trust_region: false };
        let c = Setting { trust_region: true, ..b };
        assert!(b.order() < a.order() && c.order() < b.order());
        assert_eq!(b.slug(), "concat-categorical-notr");
    }
}
