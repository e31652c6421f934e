//! `curves.csv`: the test splits' learning curves that `curves` measures from a run's
//! checkpoints (one row per checkpoint and split), written and read back here.

use std::path::Path;

use anyhow::{bail, Context, Result};

/// The file's header; the order of the columns in every row.
pub const HEADER: &str = "train_episode,split,episodes,success_rate,chance_success_rate,mean_return,mean_length";

/// One point of one split's curve.
#[derive(Clone, Debug, PartialEq)]
pub struct CurveRow {
    /// The protocol point the checkpoint stands for (its folder's number).
    pub episode: u64,
    /// `seen`, `unseen_conditions` or `unseen_goals`.
    pub split: String,
    /// Test episodes played.
    pub episodes: u32,
    pub success_rate: f64,
    /// A uniformly random policy's success on the same episodes.
    pub chance_success_rate: f64,
    pub mean_return: f64,
    pub mean_length: f64,
}

/// `curves.csv` as text: the header, then the rows in the order given.
pub fn format(rows: &[CurveRow]) -> String {
    let mut s = format!("{HEADER}\n");
    for r in rows {
        s.push_str(&format!("{},{},{},{},{},{},{}\n", r.episode, r.split, r.episodes, r.success_rate, r.chance_success_rate, r.mean_return, r.mean_length));
    }
    s
}

/// Reads `curves.csv` text back; errors name `file`, the line and what was expected.
pub fn parse(text: &str, file: &Path) -> Result<Vec<CurveRow>> {
    let mut lines = text.lines();
    match lines.next() {
        Some(h) if h.trim() == HEADER => {}
        other => bail!("{}: line 1 should be the header `{HEADER}`, found `{}`", file.display(), other.unwrap_or("")),
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let n = i + 2;
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 7 {
            bail!("{}: line {n} has {} fields, expected 7 ({HEADER})", file.display(), f.len());
        }
        let num = |k: usize| -> Result<f64> { f[k].parse::<f64>().with_context(|| format!("{}: line {n}, field {}: `{}` is not a number", file.display(), k + 1, f[k])) };
        let int = |k: usize| -> Result<u64> { f[k].parse::<u64>().with_context(|| format!("{}: line {n}, field {}: `{}` is not a whole number", file.display(), k + 1, f[k])) };
        if crate::trained::split_named(f[1]).is_none() {
            bail!("{}: line {n}: split `{}` is not seen, unseen_conditions or unseen_goals", file.display(), f[1]);
        }
        let episodes = u32::try_from(int(2)?).with_context(|| format!("{}: line {n}: episodes out of range", file.display()))?;
        rows.push(CurveRow { episode: int(0)?, split: f[1].to_string(), episodes, success_rate: num(3)?, chance_success_rate: num(4)?, mean_return: num(5)?, mean_length: num(6)? });
    }
    Ok(rows)
}

/// `<run>/curves.csv`'s rows; none when the file does not exist.
pub fn read(run: &Path) -> Result<Vec<CurveRow>> {
    let path = run.join("curves.csv");
    match std::fs::read_to_string(&path) {
        Ok(text) => parse(&text, &path),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(episode: u64, split: &str, s: f64) -> CurveRow {
        CurveRow { episode, split: split.into(), episodes: 100, success_rate: s, chance_success_rate: 0.05, mean_return: -1.25, mean_length: 7.5 }
    }

    #[test]
    fn rows_survive_the_file() {
        let rows = vec![row(250, "seen", 0.31), row(250, "unseen_goals", 0.1), row(500, "unseen_conditions", 1.0)];
        let text = format(&rows);
        assert!(text.starts_with(HEADER));
        assert_eq!(parse(&text, Path::new("c.csv")).unwrap(), rows);
    }

    #[test]
    fn bad_files_name_the_line_and_field() {
        let p = Path::new("run/curves.csv");
        let e = parse("episode,success\n", p).unwrap_err().to_string();
        assert!(e.contains("run/curves.csv: line 1") && e.contains("header"), "{e}");
        let e = parse(&format!("{HEADER}\n250,seen,100,0.5,0.1,2.0\n"), p).unwrap_err().to_string();
        assert!(e.contains("line 2 has 6 fields, expected 7"), "{e}");
        let e = format!("{:#}", parse(&format!("{HEADER}\n250,seen,100,half,0.1,2.0,3\n"), p).unwrap_err());
        assert!(e.contains("line 2, field 4: `half` is not a number"), "{e}");
        let e = parse(&format!("{HEADER}\n250,foggy,100,0.5,0.1,2.0,3\n"), p).unwrap_err().to_string();
        assert!(e.contains("split `foggy`"), "{e}");
    }
}
