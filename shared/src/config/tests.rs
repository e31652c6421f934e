//! The defaults load, layers override, and mistakes name their source and key.

use super::*;

#[test]
fn defaults_are_valid_and_round_trip() {
    let c = Config::default_config();
    assert_eq!(c.env.map, "builtin:town02");
    assert_eq!((c.env.image_height, c.env.image_width), (256, 691));
    let mut l = ConfigLoader::new();
    l.text(&c.to_toml(), "resolved.toml").unwrap();
    assert_eq!(l.finish().unwrap(), c);
}

#[test]
fn files_and_sets_override_in_order() {
    let mut l = ConfigLoader::new();
    l.text("[model]\nfusion = \"hadamard\"\n[learner]\nlr = 1\n", "a.toml").unwrap();
    l.set("model.fusion=concat").unwrap();
    l.set("learner.trust_region=false").unwrap();
    let c = l.finish().unwrap();
    assert_eq!(c.model.fusion, Fusion::Concat);
    assert_eq!(c.learner.lr, 1.0, "an integer is accepted where a float is expected");
    assert!(!c.learner.trust_region);
    assert_eq!(c.exploration.exploration, Exploration::EpsilonCategorical, "untouched keys keep defaults");
}

fn err_of(text: &str) -> String {
    let mut l = ConfigLoader::new();
    match l.text(text, "my.toml") {
        Err(e) => e.to_string(),
        Ok(l) => l.finish().unwrap_err().to_string(),
    }
}

#[test]
fn mistakes_name_the_file_and_key() {
    assert!(err_of("[model]\nfusoin = \"concat\"").starts_with("my.toml: unknown key `model.fusoin`"));
    assert!(err_of("[modle]\n").starts_with("my.toml: unknown key `modle` (sections are"));
    assert!(err_of("[learner]\nlr = \"fast\"").starts_with("my.toml: `learner.lr`: expected a float"));
    assert!(err_of("[learner]\ngamma = 1.5").starts_with("my.toml: `learner.gamma`: must be in (0, 1]"));
    let e = err_of("[model]\nfusion = \"sum\"");
    assert!(e.starts_with("my.toml: `model.fusion`: unknown variant `sum`"), "{e}");
    assert!(err_of("[model\n").starts_with("my.toml: not valid TOML"));
    let e = err_of("[model]\nconv_kernels = [8, 4]");
    assert!(e.starts_with("my.toml: `model.conv_kernels`: needs one entry per conv layer"), "{e}");
}

#[test]
fn bad_set_arguments_are_refused() {
    let mut l = ConfigLoader::new();
    assert!(matches!(l.set("learner.lr"), Err(ConfigError::BadSet { .. })));
    assert!(l.set("learner..lr=1").is_err());
    let e = l.set("learner.nope=1").unwrap_err().to_string();
    assert!(e.starts_with("--set learner.nope=1: unknown key `learner.nope`"), "{e}");
    let e = ConfigLoader::new().set("env.image_width=8").unwrap().finish().unwrap_err().to_string();
    assert!(e.starts_with("--set env.image_width=8: `env.image_width`"), "{e}");
}

#[test]
fn missing_file_is_an_error_naming_it() {
    let e = ConfigLoader::new().file(std::path::Path::new("/nonexistent/cfg.toml")).err().unwrap().to_string();
    assert!(e.starts_with("/nonexistent/cfg.toml: cannot read config file"), "{e}");
}

#[test]
fn remote_endpoints_are_checked_and_leave_the_bridge_a_slot() {
    let mut l = ConfigLoader::new();
    l.set(r#"remote.listen=["tcp/0.0.0.0:7447"]"#).unwrap();
    assert_eq!(l.finish().unwrap().remote.listen, ["tcp/0.0.0.0:7447"]);
    let e = err_of("[remote]\nlisten = [\"udp/0.0.0.0:7447\"]");
    assert!(e.contains("remote.listen") && e.contains("tcp/HOST:PORT"), "{e}");
    let e = err_of("[remote]\nconnect = [\"tcp/10.0.0.1\"]");
    assert!(e.contains("remote.connect"), "{e}");
    let e = err_of("[distributed]\nactors = 16\nmax_actors = 16\n[remote]\nlisten = [\"tcp/0.0.0.0:7447\"]");
    assert!(e.contains("distributed.actors") && e.contains("bridge"), "{e}");
    assert!(tcp_endpoint("tcp/[::1]:7447") && !tcp_endpoint("tcp/host:0") && !tcp_endpoint("tcp/:7447"));
}

#[test]
fn publishing_less_often_needs_actors_that_do_not_wait() {
    let e = err_of("[distributed]\npublish_every = 5\n");
    assert!(e.contains("distributed.publish_every") && e.contains("trajectories_per_version is 2"), "{e}");
    let mut l = ConfigLoader::new();
    l.text("[distributed]\npublish_every = 5\ntrajectories_per_version = 0\n", "ok.toml").unwrap();
    assert_eq!(l.finish().unwrap().distributed.publish_every, 5);
}
