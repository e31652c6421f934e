//! Drives the real `learner` binary on good and bad input, in temporary folders.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures").join(rel)
}

fn learner(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_learner")).args(args).env("RUST_LOG", "warn").output().expect("learner binary runs")
}

/// Runs, expects failure (exit 1, no panic), returns stderr.
fn fails(args: &[&str]) -> String {
    let out = learner(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "args {args:?}: expected exit 1, stderr:\n{stderr}");
    assert!(!stderr.contains("panicked"), "args {args:?} panicked:\n{stderr}");
    stderr
}

fn render_map(extra: &[&str], out: &Path) -> String {
    let mut args = vec!["render-map", "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    fails(&args)
}

#[test]
fn bad_configs_name_file_and_key_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let cases = [
        ("configs/unknown_key.toml", "unknown key `model.fusoin`"),
        ("configs/wrong_type.toml", "`learner.lr`: expected a float"),
        ("configs/out_of_range.toml", "`exploration.epsilon`: must be between 0 and 1, got 1.5"),
        ("configs/not_toml.toml", "not valid TOML"),
        ("configs/does_not_exist.toml", "cannot read config file"),
    ];
    for (file, want) in cases {
        let path = fixture(file);
        let e = fails(&["train", "--local", "--config", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(e.contains(&format!("{}: {want}", path.display())), "{file}: stderr was:\n{e}");
        assert!(!out.exists(), "{file}: a failed start must not create the run folder");
    }
    let e = fails(&["train", "--local", "--set", "learner.gamma=2", "--out", out.to_str().unwrap()]);
    assert!(e.contains("--set learner.gamma=2: `learner.gamma`: must be in (0, 1]"), "{e}");
    assert!(!out.exists());
}

#[test]
fn bad_flags_exit_2_with_usage() {
    let out = learner(&["train", "--no-such-flag"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--no-such-flag"));
}

#[test]
fn bench_against_names_what_it_needs_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    let o = out.to_str().unwrap();
    let e = fails(&["bench", "render", "--against", "/bin/true", "--out", o]);
    assert!(e.contains("--against /bin/true: it compares the protocol's pairs; give `protocol --pairs N` with it"), "{e}");
    let missing = tmp.path().join("no-learner");
    let e = fails(&["bench", "protocol", "--pairs", "1", "--against", missing.to_str().unwrap(), "--out", o]);
    assert!(e.contains(&format!("--against {}: no such file (expected a learner binary", missing.display())), "{e}");
    let e = fails(&["bench", "protocol", "--pairs", "1", "--actors", "2", "--out", o]);
    assert!(e.contains("--actors 2: it sets the mode of the --against pairs; give `protocol --pairs N --against BIN` with it"), "{e}");
    let zero = learner(&["bench", "protocol", "--pairs", "1", "--actors", "0", "--against", "/bin/true", "--out", o]);
    assert_eq!(zero.status.code(), Some(2), "--actors 0 is a bad flag value");
    assert!(String::from_utf8_lossy(&zero.stderr).contains("--actors"));
    assert!(!out.exists(), "a refused bench must not create its folder");
}

#[test]
fn bad_maps_name_file_and_node_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rendered");
    let cases = [
        ("maps/bad_action.toml", "node 0: unknown key `forward`: actions are `left`, `straight` and `right`"),
        ("maps/duplicate_id.toml", "node 0: duplicate node id"),
        ("maps/unknown_target.toml", "node 0: action `left` leads to unknown node id 7"),
        ("maps/one_node.toml", "a map needs at least 2 nodes, found 1"),
        ("maps/missing_image.toml", "node 0: image "),
        ("maps/corrupt_image.toml", "node 0: image "),
        ("maps/bad_planner.txt", ":8: `ten` is not an integer coordinate"),
        ("maps/no_such_map.toml", "cannot read"),
    ];
    for (file, want) in cases {
        let path = fixture(file);
        let e = render_map(&["--map", path.to_str().unwrap()], &out);
        assert!(e.contains(&format!("{}", path.display())) && e.contains(want), "{file}: stderr was:\n{e}");
        assert!(!out.exists(), "{file}: nothing may be written");
    }
    let e = render_map(&["--map", fixture("maps/missing_image.toml").to_str().unwrap()], &out);
    assert!(e.contains("missing.png") && e.contains("cannot open"), "{e}");
    let e = render_map(&["--map", fixture("maps/corrupt_image.toml").to_str().unwrap()], &out);
    assert!(e.contains("corrupt.png") && e.contains("not a readable image"), "{e}");
    let e = render_map(&["--map", "builtin:town03"], &out);
    assert!(e.contains("builtin:town03: no such built-in map"), "{e}");
}

#[test]
fn render_map_round_trips_through_its_own_map_file() {
    let tmp = tempfile::tempdir().unwrap();
    let first = tmp.path().join("first");
    let second = tmp.path().join("second");
    let ok = learner(&["render-map", "--out", first.to_str().unwrap()]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert_eq!(std::fs::read_dir(first.join("views")).unwrap().count(), 32);
    let overview = image::open(first.join("overview.png")).unwrap();
    assert!(overview.width() >= 500, "overview is a real picture");

    let map = first.join("map.toml");
    let ok = learner(&["render-map", "--map", map.to_str().unwrap(), "--out", second.to_str().unwrap()]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    for i in 0..32 {
        let name = format!("views/node{i:03}.png");
        let a = image::open(first.join(&name)).unwrap().to_luma8();
        let b = image::open(second.join(&name)).unwrap().to_luma8();
        assert!(a == b, "{name} differs after the round trip");
    }
    // Same graph, poses and geometry: the files agree except for the header naming the source.
    let body = |p: &Path| std::fs::read_to_string(p).unwrap().lines().skip(1).collect::<Vec<_>>().join("\n");
    assert_eq!(body(&map), body(&second.join("map.toml")));
}

#[test]
fn the_example_dataset_map_loads() {
    let map = Path::new(env!("CARGO_MANIFEST_DIR")).join("../world/maps/example/map.toml");
    let tmp = tempfile::tempdir().unwrap();
    let ok = learner(&["render-map", "--map", map.to_str().unwrap(), "--out", tmp.path().to_str().unwrap(), "--set", "env.image_height=64", "--set", "env.image_width=173", "--set", "model.downsample=1"]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let v = image::open(tmp.path().join("views/node000.png")).unwrap();
    assert_eq!((v.width(), v.height()), (173, 64), "dataset images are resized to the configured size");
}

#[test]
fn town_writes_a_planner_file_that_loads_back_as_the_generated_map() {
    use navrl::map::generate::{generate, TownSpec};
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("towns/town.txt");
    let ok = learner(&["town", "--map", "generate:6x4:seed=3", "--out", file.to_str().unwrap()]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let made = generate(&TownSpec::parse("generate:6x4:seed=3").unwrap()).unwrap();
    let stdout = String::from_utf8_lossy(&ok.stdout);
    assert!(stdout.contains(&format!("generate:6x4:seed=3: {} nodes, diameter ", made.len())), "{stdout}");
    assert!(stdout.contains(&format!("wrote {}", file.display())), "{stdout}");
    let back = navrl::map::Map::load(file.to_str().unwrap()).unwrap();
    assert_eq!(back.geometry, made.geometry);
    assert_eq!(back.nodes, made.nodes);

    // The environment takes the file, and the spec itself, as --map.
    let tiny = fixture("configs/tiny.toml");
    for map in [file.to_str().unwrap(), "generate:6x4:seed=3"] {
        let out = tmp.path().join(format!("rendered-{}", map.len()));
        let ok = learner(&["render-map", "--config", tiny.to_str().unwrap(), "--map", map, "--out", out.to_str().unwrap()]);
        assert!(ok.status.success(), "{map}: {}", String::from_utf8_lossy(&ok.stderr));
        assert_eq!(std::fs::read_dir(out.join("views")).unwrap().count(), made.len(), "{map}");
    }
}

#[test]
fn town_refuses_bad_specs_and_other_maps_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("town.txt");
    let cases = [
        ("generate:0x3", "generate:0x3: blocks across must be in 2..=16, got 0"),
        ("generate:8", "generate:8: expected the town's size as NxM blocks, got `8`"),
        ("generate:8x8:seed=x", "the seed must be a whole number"),
        ("builtin:town02", "--map builtin:town02: `town` writes generated towns only; expected generate:NxM"),
        ("maps/town.txt", "--map maps/town.txt: `town` writes generated towns only"),
    ];
    for (spec, want) in cases {
        let e = fails(&["town", "--map", spec, "--out", file.to_str().unwrap()]);
        assert!(e.contains(want), "{spec}: stderr was:\n{e}");
        assert!(!file.exists(), "{spec}: nothing may be written");
    }
    let e = render_map(&["--map", "generate:8x8:foo=1"], &tmp.path().join("rendered"));
    assert!(e.contains("`env.map`: generate:8x8:foo=1: unknown option `foo=1`"), "{e}");
}

#[test]
fn render_map_writes_contact_sheets_of_drawn_conditions() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sheets");
    let small = ["--set", "env.image_height=64", "--set", "env.image_width=173", "--set", "model.downsample=1"];
    let mut args = vec!["render-map", "--out", out.to_str().unwrap(), "--conditions", "4", "--nodes", "0,5"];
    args.extend_from_slice(&small);
    let ok = learner(&args);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(String::from_utf8_lossy(&ok.stdout).contains("2 contact sheets"));
    let mut names: Vec<String> =
        std::fs::read_dir(out.join("contact")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["node000.png", "node005.png"]);
    assert_eq!(std::fs::read_dir(out.join("views")).unwrap().count(), 32, "every node's view is still written");
    // Five 173 x 64 views at half size (86 x 32) under 12-pixel labels, three to a row, 4 pixels
    // apart and from the edges: 3 * 86 + 4 * 4 = 274 wide, 2 * (32 + 12) + 3 * 4 = 100 high.
    let sheet = image::open(out.join("contact/node005.png")).unwrap().to_rgb8();
    assert_eq!(sheet.dimensions(), (274, 100));
    // The first tile is the node's own view, each pixel the mean of a 2 x 2 block.
    let view = image::open(out.join("views/node005.png")).unwrap().to_luma8();
    for (x, y) in [(0, 0), (40, 20), (85, 31)] {
        let block: u32 = (0..4).map(|i| u32::from(view.get_pixel(2 * x + i % 2, 2 * y + i / 2)[0])).sum();
        assert_eq!(u32::from(sheet.get_pixel(4 + x, 4 + 12 + y)[0]), (block + 2) / 4, "tile pixel ({x}, {y})");
    }

    let none = tmp.path().join("none");
    let e = render_map(&["--conditions", "2", "--nodes", "0,99"], &none);
    assert!(e.contains("no node with id 99"), "{e}");
    assert!(!none.exists(), "nothing may be written");
    let usage = learner(&["render-map", "--out", none.to_str().unwrap(), "--nodes", "3"]);
    assert_eq!(usage.status.code(), Some(2), "--nodes needs --conditions");
}

/// `scripts/speed-pairs.sh` refuses an unknown comparison, a missing `--old` and a bad pair count
/// before it builds or runs anything.
#[test]
fn speed_pairs_refuses_bad_input_before_any_run() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/speed-pairs.sh");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("pairs");
    let cases: [(&[&str], &str); 3] = [
        (&["fixed-modes", "nope"], "unknown comparison 'nope' (comparisons: fixed-modes"),
        (&["fixed-against-old"], "fixed-against-old needs --old BIN"),
        (&["--pairs", "0"], "--pairs 0: expected a positive integer"),
    ];
    for (args, expected) in cases {
        let o = Command::new("bash").arg(&script).arg("--out").arg(&out).args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?}: nothing may be written");
    }
}
