//! The command lines of README.md and docs/*.md work: every `./launch.sh` and `./test.sh` line
//! of their fenced code blocks is mapped to a program the way launch.sh maps it and parsed
//! with that program's own parser (the learner's, or navrl-bridge's for `--role actors`); its
//! `--set`s and the config files it names in the repository are resolved as a configuration.
//! The cheap ones then run for real on the tiny map in a temporary folder: `render-map`, `town`,
//! `report` (on a run folder from a tiny training run), `eval` (2 episodes) and every `--help`
//! of the learner (the bridge's `--help` is rendered by its parser while parsing).
//! Training, `sweep`, `bench` and `--role` lines are only parsed, and `./test.sh` lines are
//! checked for the packages and test targets they name.
//!
//! Notation the pages use is read as a shell would, plus: `$ ` prompts, `VAR=value` prefixes,
//! `\` continuations, `# comments`, commands joined by `&&`, `;` or `|`, redirections; and
//! `[...]` (usage notation for optional parts) is left out.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use navrl::config::ConfigLoader;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// One command line of a page.
#[derive(Debug, Clone)]
struct Example {
    file: String,
    line: usize,
    text: String,
    /// The program (`./launch.sh` or `./test.sh`) and its arguments.
    words: Vec<String>,
}

impl Example {
    fn at(&self) -> String {
        format!("{}:{}: `{}`", self.file, self.line, self.text)
    }
}

/// Shell words of one line, with control operators as their own words; redirections, their
/// targets and `# comments` dropped; `[...]` groups dropped.
fn shell_words(line: &str) -> Result<Vec<String>, String> {
    let mut words: Vec<(String, bool)> = Vec::new();
    let (mut cur, mut quoted, mut started) = (String::new(), false, false);
    let mut chars = line.chars().peekable();
    let mut redirect = false;
    let flush = |words: &mut Vec<(String, bool)>, cur: &mut String, quoted: &mut bool, started: &mut bool, redirect: &mut bool| {
        if *started {
            if *redirect {
                *redirect = false;
            } else {
                words.push((std::mem::take(cur), *quoted));
            }
        }
        cur.clear();
        (*quoted, *started) = (false, false);
    };
    while let Some(c) = chars.next() {
        match c {
            '\'' => {
                (quoted, started) = (true, true);
                loop {
                    match chars.next() {
                        Some('\'') => break,
                        Some(x) => cur.push(x),
                        None => return Err("unterminated '".into()),
                    }
                }
            }
            '"' => {
                (quoted, started) = (true, true);
                loop {
                    match chars.next() {
                        Some('"') => break,
                        Some('\\') => cur.push(chars.next().ok_or("unterminated \"")?),
                        Some(x) => cur.push(x),
                        None => return Err("unterminated \"".into()),
                    }
                }
            }
            '\\' => {
                started = true;
                if let Some(x) = chars.next() {
                    cur.push(x);
                }
            }
            '#' if !started => break,
            c if c.is_whitespace() => flush(&mut words, &mut cur, &mut quoted, &mut started, &mut redirect),
            '|' | '&' | ';' | '<' | '>' => {
                // A number right before a redirection is its file descriptor (`2>&1`).
                if started && !quoted && (c == '<' || c == '>') && cur.chars().all(|d| d.is_ascii_digit()) {
                    (cur, started) = (String::new(), false);
                }
                flush(&mut words, &mut cur, &mut quoted, &mut started, &mut redirect);
                let mut op = c.to_string();
                while let Some(&n) = chars.peek().filter(|n| "|&;<>".contains(**n)) {
                    op.push(n);
                    chars.next();
                }
                if op.contains('<') || op.contains('>') {
                    // `>&1` names its target in the same breath; other redirections take a word.
                    if chars.peek().is_some_and(|d| d.is_ascii_digit()) && op.ends_with('&') {
                        while chars.peek().is_some_and(|d| d.is_ascii_digit()) {
                            chars.next();
                        }
                    } else {
                        redirect = true;
                    }
                } else {
                    words.push((op, false));
                }
            }
            c => {
                started = true;
                cur.push(c);
            }
        }
    }
    flush(&mut words, &mut cur, &mut quoted, &mut started, &mut redirect);
    let mut out = Vec::new();
    let mut in_optional = false;
    for (w, quoted) in words {
        if !quoted && w.starts_with('[') && !w.contains('=') {
            in_optional = true;
        }
        if in_optional {
            in_optional = quoted || !w.ends_with(']');
        } else {
            out.push(w);
        }
    }
    Ok(out)
}

/// The `./launch.sh` and `./test.sh` commands of a page's fenced code blocks.
fn examples_in(file: &str, text: &str) -> Result<Vec<Example>, String> {
    let mut out = Vec::new();
    let mut fence: Option<String> = None;
    let mut pending: Option<(usize, String)> = None;
    for (i, raw) in text.lines().enumerate() {
        let trimmed = raw.trim_start();
        if let Some(f) = &fence {
            if trimmed.starts_with(f.as_str()) && trimmed.trim_start_matches(f.as_str()).trim().is_empty() {
                fence = None;
                pending = None;
                continue;
            }
        } else {
            for f in ["```", "~~~"] {
                if trimmed.starts_with(f) {
                    fence = Some(trimmed.chars().take_while(|&c| c == f.chars().next().unwrap()).collect());
                }
            }
            continue;
        }
        let (line, mut joined) = match pending.take() {
            Some((l, mut s)) => {
                s.push(' ');
                s.push_str(trimmed);
                (l, s)
            }
            None => (i + 1, trimmed.to_string()),
        };
        if joined.ends_with('\\') && !joined.ends_with("\\\\") {
            joined.pop();
            pending = Some((line, joined));
            continue;
        }
        let joined = joined.strip_prefix("$ ").unwrap_or(&joined).to_string();
        if !joined.contains("./launch.sh") && !joined.contains("./test.sh") {
            continue;
        }
        let words = shell_words(&joined).map_err(|e| format!("{file}:{line}: `{joined}`: {e}"))?;
        for cmd in words.split(|w| ["|", "||", "&&", ";", "&"].contains(&w.as_str())) {
            let start = cmd.iter().position(|w| !is_assignment(w)).unwrap_or(cmd.len());
            let cmd = &cmd[start..];
            if cmd.first().is_some_and(|p| p == "./launch.sh" || p == "./test.sh") {
                out.push(Example { file: file.into(), line, text: joined.trim().to_string(), words: cmd.to_vec() });
            }
        }
    }
    Ok(out)
}

fn is_assignment(w: &str) -> bool {
    w.split_once('=').is_some_and(|(k, _)| !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') && !k.starts_with(|c: char| c.is_ascii_digit()))
}

/// README.md and docs/*.md (and docs' subfolders), relative to the repository root.
fn pages() -> Vec<(String, String)> {
    let mut files = vec![root().join("README.md")];
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    let mut docs = Vec::new();
    walk(&root().join("docs"), &mut docs);
    docs.sort();
    files.extend(docs);
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p.strip_prefix(root()).unwrap_or(&p).display().to_string(), text)
        })
        .collect()
}

/// What a command line runs, as launch.sh decides it.
#[derive(Debug, PartialEq)]
enum Target {
    /// `target/release/learner ARGS`.
    Learner(Vec<String>),
    /// `target/release/navrl-bridge ARGS`.
    Bridge(Vec<String>),
    /// `cargo test --release --workspace ARGS`.
    Tests(Vec<String>),
}

/// The commands launch.sh passes on to the learner; anything else that is not a flag is refused.
const LEARNER_COMMANDS: [&str; 10] = ["train", "render-map", "town", "sweep", "report", "eval", "curves", "bench", "predict", "help"];

/// launch.sh's argument handling: `--role` and `--listen` taken out anywhere, then the command.
fn map_launch(args: &[String]) -> Result<Target, String> {
    let (mut role, mut listen, mut rest) = (None, Vec::new(), Vec::new());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--role" {
            role = Some(it.next().ok_or("--role needs a value: learner or actors")?.clone());
        } else if let Some(r) = a.strip_prefix("--role=") {
            role = Some(r.to_string());
        } else if a == "--listen" {
            listen.push(it.next().ok_or("--listen needs a Zenoh endpoint")?.clone());
        } else if let Some(l) = a.strip_prefix("--listen=") {
            listen.push(l.to_string());
        } else {
            rest.push(a.clone());
        }
    }
    if !listen.is_empty() && role.as_deref() != Some("learner") {
        return Err("--listen belongs to --role learner".into());
    }
    match role.as_deref() {
        None => {}
        Some("learner") => {
            let mut a = vec!["train".to_string()];
            if !listen.is_empty() {
                let quoted: Vec<String> = listen.iter().map(|l| format!("\"{l}\"")).collect();
                a.extend(["--set".to_string(), format!("remote.listen=[{}]", quoted.join(","))]);
            }
            a.extend(rest);
            return Ok(Target::Learner(a));
        }
        Some("actors") => return Ok(Target::Bridge(std::iter::once("actors".to_string()).chain(rest).collect())),
        Some(r) => return Err(format!("--role '{r}': expected learner or actors")),
    }
    match rest.first().map(String::as_str) {
        Some("certs") => Ok(Target::Bridge(rest)),
        Some(c) if LEARNER_COMMANDS.contains(&c) => Ok(Target::Learner(rest)),
        None => Ok(Target::Learner(vec!["train".into()])),
        Some(c) if c.starts_with('-') => Ok(Target::Learner(std::iter::once("train".to_string()).chain(rest).collect())),
        Some(c) => Err(format!("unknown command '{c}' (commands: {})", LEARNER_COMMANDS.join(", "))),
    }
}

fn map_example(e: &Example) -> Result<Target, String> {
    match e.words[0].as_str() {
        "./test.sh" => Ok(Target::Tests(e.words[1..].to_vec())),
        _ => map_launch(&e.words[1..]),
    }
}

/// The values of `--flag V` and `--flag=V` in `args`.
fn values<'a>(args: &'a [String], flag: &str) -> Vec<&'a str> {
    let eq = format!("{flag}=");
    let mut out = Vec::new();
    for (i, a) in args.iter().enumerate() {
        if a == flag {
            if let Some(v) = args.get(i + 1) {
                out.push(v.as_str());
            }
        } else if let Some(v) = a.strip_prefix(&eq) {
            out.push(v);
        }
    }
    out
}

/// `args` with the value of `flag` set to `value` (replaced where given, else appended).
fn with_flag(args: &[String], flag: &str, value: &str) -> Vec<String> {
    let eq = format!("{flag}=");
    let mut out = Vec::new();
    let mut found = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == flag {
            it.next();
            out.extend([flag.to_string(), value.to_string()]);
            found = true;
        } else if a.starts_with(&eq) {
            out.push(format!("{flag}={value}"));
            found = true;
        } else {
            out.push(a.clone());
        }
    }
    if !found {
        out.extend([flag.to_string(), value.to_string()]);
    }
    out
}

/// A relative path into the checkout (its first folder is one of the repository's, not a
/// build or run output): it must exist. Other paths are the reader's own files.
fn repository_path(p: &str) -> Option<PathBuf> {
    let path = Path::new(p);
    let first = path.components().next()?.as_os_str().to_str()?;
    let ours = !first.starts_with('.') && !["target", "runs"].contains(&first) && root().join(first).is_dir();
    (path.is_relative() && path.components().count() > 1 && ours).then(|| root().join(path))
}

/// The repository's packages and test targets, for `./test.sh -p X --test Y`.
fn workspace_targets() -> &'static (BTreeSet<String>, BTreeSet<String>) {
    static T: OnceLock<(BTreeSet<String>, BTreeSet<String>)> = OnceLock::new();
    T.get_or_init(|| {
        let read = |p: PathBuf| -> toml::Table { std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).parse().unwrap() };
        let ws = read(root().join("Cargo.toml"));
        let (mut packages, mut tests) = (BTreeSet::new(), BTreeSet::new());
        for m in ws["workspace"]["members"].as_array().unwrap() {
            let t = read(root().join(m.as_str().unwrap()).join("Cargo.toml"));
            packages.insert(t["package"]["name"].as_str().unwrap().to_string());
            for test in t.get("test").and_then(|x| x.as_array()).into_iter().flatten() {
                tests.insert(test["name"].as_str().unwrap().to_string());
            }
        }
        (packages, tests)
    })
}

fn check_tests_args(args: &[String]) -> Result<(), String> {
    let (packages, tests) = workspace_targets();
    let args = args.split(|a| a == "--").next().unwrap_or_default();
    for p in values(args, "-p").into_iter().chain(values(args, "--package")) {
        if !packages.contains(p) {
            return Err(format!("no package `{p}` in the workspace (packages: {packages:?})"));
        }
    }
    for t in values(args, "--test") {
        if !tests.contains(t) {
            return Err(format!("no test target `{t}` (targets: {tests:?})"));
        }
    }
    Ok(())
}

/// Layers the config files the line names in the repository and its `--set`s over the
/// defaults, as the program would. A line that also names a file of the user's own (certs
/// made by `./launch.sh certs`, say) cannot be validated whole: its `--set`s are still read.
fn check_config(args: &[String]) -> Result<(), String> {
    let mut l = ConfigLoader::new();
    let mut whole = true;
    for f in values(args, "--config") {
        match repository_path(f) {
            Some(p) => {
                l.file(&p).map_err(|e| e.to_string())?;
            }
            None => whole = false,
        }
    }
    for s in values(args, "--set") {
        l.set(s).map_err(|e| e.to_string())?;
    }
    if !whole {
        return Ok(());
    }
    l.finish().map(|_| ()).map_err(|e| e.to_string())
}

fn check_paths(args: &[String]) -> Result<(), String> {
    for flag in ["--config", "--map", "--grid"] {
        for v in values(args, flag) {
            if let Some(p) = repository_path(v).filter(|p| !p.exists()) {
                return Err(format!("{flag} {v}: {} does not exist", p.display()));
            }
        }
    }
    Ok(())
}

/// Whether clap stopped to show help or the version: the line is valid.
fn shows_help(e: &clap::Error) -> bool {
    matches!(e.kind(), clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion | clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand)
}

/// Parses one example; `Ok` holds what it runs.
fn check(e: &Example) -> Result<Target, String> {
    let target = map_example(e)?;
    match &target {
        Target::Learner(args) => {
            match learner::cli::command().try_get_matches_from(std::iter::once("./launch.sh").chain(args.iter().map(String::as_str))) {
                Ok(_) => {}
                Err(err) if shows_help(&err) => return Ok(target),
                Err(err) => return Err(err.render().to_string()),
            }
            check_paths(args)?;
            if !["report", "eval"].contains(&args[0].as_str()) {
                check_config(args)?;
            }
        }
        Target::Bridge(args) => {
            match bridge::cli::command().try_get_matches_from(std::iter::once("navrl-bridge").chain(args.iter().map(String::as_str))) {
                Ok(_) => {}
                Err(err) if shows_help(&err) => return Ok(target),
                Err(err) => return Err(err.render().to_string()),
            }
            check_paths(args)?;
            check_config(args)?;
        }
        Target::Tests(args) => check_tests_args(args)?,
    }
    Ok(target)
}

fn failures(examples: &[Example]) -> Vec<String> {
    examples.iter().filter_map(|e| check(e).err().map(|why| format!("{}\n    {}", e.at(), why.trim().replace('\n', "\n    ")))).collect()
}

#[test]
fn the_notation_of_the_pages_is_read_as_a_shell_would() {
    let page = "text ./launch.sh outside a block is prose\n\
                ```bash\n\
                $ ./launch.sh --local --out runs/x \\\n    --set learner.trust_region=false   # a comment\n\
                NAVRL_TRACE_DIR=/tmp/t ./launch.sh --out 'runs/a b' 2>&1 | tee log.txt\n\
                cd somewhere && ./test.sh -p learner --test readme -- --nocapture > out.txt\n\
                ./launch.sh --role actors --connect tcp/H:7447 [--actors N] [--run-id ID]\n\
                # ./launch.sh in a comment\n\
                ```\n";
    let ex = examples_in("page.md", page).unwrap();
    let words: Vec<Vec<&str>> = ex.iter().map(|e| e.words.iter().map(String::as_str).collect()).collect();
    assert_eq!(
        words,
        vec![
            vec!["./launch.sh", "--local", "--out", "runs/x", "--set", "learner.trust_region=false"],
            vec!["./launch.sh", "--out", "runs/a b"],
            vec!["./test.sh", "-p", "learner", "--test", "readme", "--", "--nocapture"],
            vec!["./launch.sh", "--role", "actors", "--connect", "tcp/H:7447"],
        ]
    );
    assert_eq!(ex[0].line, 3, "a continued line is named by its first line");
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    assert_eq!(map_launch(&s(&["--local"])), Ok(Target::Learner(s(&["train", "--local"]))));
    assert_eq!(map_launch(&s(&[])), Ok(Target::Learner(s(&["train"]))));
    assert_eq!(map_launch(&s(&["--listen", "tcp/0.0.0.0:7447", "--out", "r", "--role", "learner"])), Ok(Target::Learner(s(&["train", "--set", "remote.listen=[\"tcp/0.0.0.0:7447\"]", "--out", "r"]))));
    assert_eq!(map_launch(&s(&["--role=actors", "--actors", "2"])), Ok(Target::Bridge(s(&["actors", "--actors", "2"]))));
    assert!(map_launch(&s(&["--listen", "tcp/x:1"])).unwrap_err().contains("--listen belongs to --role learner"));
    assert!(map_launch(&s(&["trian"])).unwrap_err().contains("unknown command 'trian'"));
}

#[test]
fn a_line_that_does_not_parse_is_named_with_its_file_and_line() {
    let page = "```\n./launch.sh sweep --parallel 2\n./launch.sh --loacl\n./launch.sh --set learner.trustregion=false\n\
                ./launch.sh --role actors --actors 0\n./launch.sh --config configs/no-such.toml\n./test.sh -p learner --test no_such_test\n\
                ./launch.sh evaluate\n```\n";
    let ex = examples_in("docs/page.md", page).unwrap();
    let f = failures(&ex);
    assert_eq!(f.len(), 6, "{f:#?}");
    for (i, (line, why)) in [(3, "--loacl"), (4, "unknown key `learner.trustregion`"), (5, "--actors"), (6, "configs/no-such.toml"), (7, "no_such_test"), (8, "unknown command 'evaluate'")].into_iter().enumerate() {
        assert!(f[i].starts_with(&format!("docs/page.md:{line}: `")) && f[i].contains(why), "{}", f[i]);
    }
}

/// A tiny trained run folder, once for the whole test.
fn tiny_run(tmp: &Path) -> PathBuf {
    let dir = tmp.join("trained");
    let o = Command::new(env!("CARGO_BIN_EXE_learner"))
        .args(["train", "--local", "--quiet", "--out", dir.to_str().unwrap(), "--set", "protocol.train_episodes=100"])
        .args(tiny_flags())
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(o.status.success(), "tiny training run:\n{}", String::from_utf8_lossy(&o.stderr));
    dir
}

fn tiny_flags() -> Vec<String> {
    vec![
        "--config".into(),
        root().join("tests/fixtures/configs/tiny.toml").display().to_string(),
        "--map".into(),
        root().join("world/maps/example/map.toml").display().to_string(),
    ]
}

/// Paths into the checkout made absolute, since the examples run in a temporary folder.
fn absolute_repository_paths(args: &[String]) -> Vec<String> {
    args.iter().map(|a| repository_path(a).filter(|p| p.exists()).map_or_else(|| a.clone(), |p| p.display().to_string())).collect()
}

/// Runs one cheap example on the tiny map in `tmp`; `None` for those that are only parsed.
fn run_cheap(target: &Target, k: usize, tmp: &Path, trained: &mut Option<PathBuf>) -> Option<Result<(), String>> {
    let Target::Learner(args) = target else {
        // `--role actors --help` was rendered by the bridge's parser in `check`.
        return None;
    };
    let args = absolute_repository_paths(args);
    let help = args.iter().any(|a| a == "--help" || a == "-h") || args[0] == "help";
    let out = tmp.join(format!("example-{k}"));
    let example_map = root().join("world/maps/example/map.toml").display().to_string();
    let args = if help {
        args
    } else {
        match args[0].as_str() {
            "render-map" => {
                let mut a = with_flag(&args, "--out", out.to_str().unwrap());
                a.extend(["--config".into(), root().join("tests/fixtures/configs/tiny.toml").display().to_string()]);
                if values(&a, "--conditions").is_empty() {
                    with_flag(&a, "--map", &example_map)
                } else {
                    // Contact sheets need rendered views: the example's planner map, its node 0.
                    let planner = root().join("world/maps/example/two_blocks_planner.txt").display().to_string();
                    let a = with_flag(&a, "--map", &planner);
                    if values(&a, "--nodes").is_empty() { a } else { with_flag(&a, "--nodes", "0") }
                }
            }
            "town" => with_flag(&args, "--out", out.join("town.txt").to_str().unwrap()),
            "report" => {
                let run = trained.get_or_insert_with(|| tiny_run(tmp)).clone();
                vec!["report".into(), run.display().to_string()]
            }
            "eval" => {
                let run = trained.get_or_insert_with(|| tiny_run(tmp)).clone();
                let a = with_flag(&args, "--checkpoint", run.to_str().unwrap());
                let a = if values(&a, "--map").is_empty() { a } else { with_flag(&a, "--map", &example_map) };
                with_flag(&with_flag(&a, "--episodes", "2"), "--out", out.to_str().unwrap())
            }
            _ => return None,
        }
    };
    let o = Command::new(env!("CARGO_BIN_EXE_learner")).args(&args).current_dir(tmp).env("RUST_LOG", "warn").output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    if !o.status.success() {
        return Some(Err(format!("ran as `learner {}`: {}\n{text}", args.join(" "), o.status)));
    }
    if help && !text.contains("Usage: ./launch.sh") {
        return Some(Err(format!("ran as `learner {}`: no usage in\n{text}", args.join(" "))));
    }
    Some(Ok(()))
}

#[test]
fn every_command_of_the_readme_and_docs_parses_and_the_cheap_ones_run() {
    let mut examples = Vec::new();
    for (file, text) in pages() {
        examples.extend(examples_in(&file, &text).unwrap_or_else(|e| panic!("{e}")));
    }
    assert!(examples.iter().any(|e| e.file == "README.md" && e.words[0] == "./launch.sh"), "README.md shows ./launch.sh in a code block");
    let bad = failures(&examples);
    assert!(bad.is_empty(), "{} of {} command lines do not parse:\n{}", bad.len(), examples.len(), bad.join("\n"));

    let tmp = tempfile::tempdir().unwrap();
    let mut trained = None;
    let (mut ran, mut parsed_only) = (Vec::new(), 0);
    for (k, e) in examples.iter().enumerate() {
        let target = check(e).unwrap();
        match run_cheap(&target, k, tmp.path(), &mut trained) {
            Some(Ok(())) => ran.push(e.at()),
            Some(Err(why)) => panic!("{}\n    {why}", e.at()),
            None => parsed_only += 1,
        }
    }
    eprintln!("{} command lines: {} ran on the tiny map, {parsed_only} parsed only", examples.len(), ran.len());
    for r in &ran {
        eprintln!("  ran {r}");
    }
}

#[test]
fn launch_help_shows_the_training_flags_and_the_commands() {
    let o = Command::new(env!("CARGO_BIN_EXE_learner")).args(["train", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{help}");
    for want in ["Usage: ./launch.sh [train] [OPTIONS]", "--local", "--config <FILE>", "./launch.sh sweep", "./launch.sh report", "./launch.sh eval", "./launch.sh bench", "./launch.sh render-map", "--role learner", "--role actors"] {
        assert!(help.contains(want), "{want}:\n{help}");
    }
    let launch = std::fs::read_to_string(root().join("launch.sh")).unwrap();
    for c in LEARNER_COMMANDS {
        assert!(launch.contains(&format!("|{c}|")) || launch.contains(&format!("{c}|")) || launch.contains(&format!("|{c})")), "launch.sh dispatches `{c}` as tests/readme.rs assumes");
    }
}
