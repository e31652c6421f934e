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
    // The third layer's input is 6 x 20: a 7 x 7 kernel does not fit, whatever the stride.
    let e = err_of("[model]\nconv_kernels = [8, 4, 7]\nconv_strides = [4, 2, 2]");
    assert!(e.starts_with("my.toml: `model.conv_kernels`: a kernel is larger than its layer's input"), "{e}");
    assert!(e.contains("64x172"), "{e}");
}

#[test]
fn straggler_and_hung_actor_timeouts_are_checked() {
    let e = err_of("[distributed]\nstraggler_timeout_s = -1");
    assert!(e.starts_with("my.toml: `distributed.straggler_timeout_s`: must be a number of seconds >= 0"), "{e}");
    let e = err_of("[distributed]\nstraggler_timeout_s = 10\nhung_actor_timeout_s = 5");
    assert!(e.starts_with("my.toml: `distributed.hung_actor_timeout_s`: must be 0 or at least distributed.straggler_timeout_s (10)"), "{e}");
    let mut l = ConfigLoader::new();
    l.text("[distributed]\nstraggler_timeout_s = 10\nhung_actor_timeout_s = 0", "ok.toml").unwrap();
    assert_eq!(l.finish().unwrap().distributed.hung_actor_timeout_s, 0.0);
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
fn generated_town_specs_are_checked_as_env_map() {
    let mut l = ConfigLoader::new();
    l.set("env.map=generate:6x4:seed=2").unwrap();
    assert_eq!(l.finish().unwrap().env.map, "generate:6x4:seed=2");
    let e = ConfigLoader::new().set("env.map=generate:6x40").unwrap().finish().unwrap_err().to_string();
    assert!(e.starts_with("--set env.map=generate:6x40: `env.map`: generate:6x40: blocks down must be in 2..=16, got 40"), "{e}");
    let e = err_of("[env]\nmap = \"generate:6x4:sed=2\"");
    assert!(e.starts_with("my.toml: `env.map`: generate:6x4:sed=2: unknown option `sed=2`"), "{e}");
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
    l.set("remote.insecure=true").unwrap();
    assert_eq!(l.finish().unwrap().remote.listen, ["tcp/0.0.0.0:7447"]);
    let e = err_of("[remote]\nlisten = [\"udp/0.0.0.0:7447\"]");
    assert!(e.contains("remote.listen") && e.contains("tls/HOST:PORT or tcp/HOST:PORT"), "{e}");
    let e = err_of("[remote]\ninsecure = true\nconnect = [\"tcp/10.0.0.1\"]");
    assert!(e.contains("remote.connect"), "{e}");
    let e = err_of("[distributed]\nactors = 16\nmax_actors = 16\n[remote]\ninsecure = true\nlisten = [\"tcp/0.0.0.0:7447\"]");
    assert!(e.contains("distributed.actors") && e.contains("bridge"), "{e}");
    assert!(tcp_endpoint("tcp/[::1]:7447") && !tcp_endpoint("tcp/host:0") && !tcp_endpoint("tcp/:7447"));
    assert_eq!(link_endpoint("tls/10.0.0.1:7447"), Some(LinkProtocol::Tls));
    assert_eq!(link_endpoint("tls/10.0.0.1"), None);
}

const TLS: &str = "[remote]\ntls_ca = \"ca.pem\"\ntls_cert = \"h.pem\"\ntls_key = \"h.key\"\n";

#[test]
fn plain_tcp_is_refused_without_a_password_or_insecure_and_says_how_to_make_certificates() {
    let e = err_of("[remote]\nlisten = [\"tcp/0.0.0.0:7447\"]");
    assert!(e.starts_with("my.toml: `remote.listen`: `tcp/0.0.0.0:7447` would let anyone"), "{e}");
    assert!(e.contains("./launch.sh certs --out DIR") && e.contains("tls/0.0.0.0:7447") && e.contains("--insecure"), "{e}");
    let e = err_of("[remote]\nconnect = [\"tcp/10.0.0.1:7447\"]");
    assert!(e.contains("`remote.connect`") && e.contains("would let anyone"), "{e}");
    // User/password mode makes tcp/ endpoints acceptable.
    let mut l = ConfigLoader::new();
    l.text("[remote]\npassword_file = \"pw\"\nconnect = [\"tcp/10.0.0.1:7447\"]", "pw.toml").unwrap();
    assert_eq!(l.finish().unwrap().remote.mode(), LinkMode::Password);
}

#[test]
fn tls_endpoints_need_all_three_files_and_the_learner_host_its_actor_hosts() {
    let e = err_of("[remote]\nconnect = [\"tls/10.0.0.1:7447\"]");
    assert!(e.starts_with("my.toml: `remote.connect`: `tls/10.0.0.1:7447` needs remote.tls_ca"), "{e}");
    let e = err_of("[remote]\ntls_ca = \"ca.pem\"\nconnect = [\"tls/10.0.0.1:7447\"]");
    // Never set by a layer: the error's origin is the defaults, the key is the point.
    assert!(e.contains("`remote.tls_cert`: must be set with the other remote.tls_* keys"), "{e}");
    let e = err_of(&format!("{TLS}listen = [\"tls/0.0.0.0:7447\"]"));
    assert!(e.contains("`remote.actor_hosts`: must list the actor hosts' tags"), "{e}");
    let e = err_of(&format!("{TLS}listen = [\"tcp/0.0.0.0:7447\"]"));
    assert!(e.contains("`remote.listen`") && e.contains("use tls/0.0.0.0:7447"), "{e}");
    let e = err_of(&format!("{TLS}password_file = \"pw\""));
    assert!(e.starts_with("my.toml: `remote.password_file`: set either"), "{e}");
    let e = err_of(&format!("{TLS}insecure = true"));
    assert!(e.starts_with("my.toml: `remote.insecure`"), "{e}");
    let e = err_of(&format!("{TLS}actor_hosts = [\"a b\"]"));
    assert!(e.starts_with("my.toml: `remote.actor_hosts`: `a b`"), "{e}");
    let mut l = ConfigLoader::new();
    l.text(&format!("{TLS}listen = [\"tls/0.0.0.0:7447\"]\nactor_hosts = [\"a\", \"b-2\"]"), "ok.toml").unwrap();
    assert_eq!(l.finish().unwrap().remote.mode(), LinkMode::Tls);
}

fn remote_with(dir: &std::path::Path, files: &[(&str, &str)], keys: &str) -> RemoteConfig {
    for (name, text) in files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let text = keys.replace("DIR", &dir.display().to_string());
    let mut l = ConfigLoader::new();
    l.text(&text, "files.toml").unwrap();
    l.finish().unwrap().remote
}

#[test]
fn remote_files_are_checked_and_errors_name_the_key_and_path() {
    let dir = tempfile::tempdir().unwrap();
    let cert = "-----BEGIN CERTIFICATE-----\nMIIB\n-----END CERTIFICATE-----\n";
    let key = "-----BEGIN PRIVATE KEY-----\nMIIE\n-----END PRIVATE KEY-----\n";
    let tls = "[remote]\ntls_ca = \"DIR/ca.pem\"\ntls_cert = \"DIR/h.pem\"\ntls_key = \"DIR/h.key\"\n";
    let r = remote_with(dir.path(), &[("ca.pem", cert), ("h.pem", cert), ("h.key", key)], tls);
    assert_eq!(check_remote_files(&r, Side::Connect).unwrap(), RemoteSecrets::default());
    std::fs::remove_file(dir.path().join("h.key")).unwrap();
    let e = check_remote_files(&r, Side::Connect).unwrap_err().to_string();
    assert!(e.starts_with("`remote.tls_key` = ") && e.contains("h.key: cannot read it"), "{e}");
    std::fs::write(dir.path().join("h.key"), cert).unwrap();
    let e = check_remote_files(&r, Side::Connect).unwrap_err().to_string();
    assert!(e.contains("`remote.tls_key`") && e.contains("no PEM private key"), "{e}");
    std::fs::write(dir.path().join("ca.pem"), key).unwrap();
    let e = check_remote_files(&r, Side::Listen).unwrap_err().to_string();
    assert!(e.contains("`remote.tls_ca`") && e.contains("no PEM certificate"), "{e}");

    let pw = "[remote]\npassword_file = \"DIR/pw\"\n";
    let r = remote_with(dir.path(), &[("pw", "\n  s3cret \n")], pw);
    assert_eq!(check_remote_files(&r, Side::Connect).unwrap().password.as_deref(), Some("s3cret"));
    let e = check_remote_files(&r, Side::Listen).unwrap_err().to_string();
    assert!(e.contains("`remote.password_file`") && e.contains("entry 1: expected user:password"), "{e}");
    let r = remote_with(dir.path(), &[("pw", "host-a:one\nhost-b: two\n")], pw);
    assert_eq!(check_remote_files(&r, Side::Listen).unwrap().users, ["host-a", "host-b"]);
    let r = remote_with(dir.path(), &[("pw", "host-a:\n")], pw);
    assert!(check_remote_files(&r, Side::Listen).unwrap_err().to_string().contains("empty password"));
    let r = remote_with(dir.path(), &[("pw", "")], pw);
    assert!(check_remote_files(&r, Side::Connect).unwrap_err().to_string().contains("is empty"));
}

#[test]
fn publishing_less_often_needs_actors_that_do_not_wait() {
    let e = err_of("[distributed]\npublish_every = 5\n");
    assert!(e.contains("distributed.publish_every") && e.contains("trajectories_per_version is 2"), "{e}");
    let mut l = ConfigLoader::new();
    l.text("[distributed]\npublish_every = 5\ntrajectories_per_version = 0\n", "ok.toml").unwrap();
    assert_eq!(l.finish().unwrap().distributed.publish_every, 5);
}

#[test]
fn the_candidate_splits_follow_the_keys() {
    let candidates = |sets: &[&str]| {
        let mut l = ConfigLoader::new();
        for s in sets {
            l.set(s).unwrap();
        }
        let c = l.finish().unwrap();
        assert_eq!(c.distributed_split(), c.split_candidates()[0], "the run starts with the first");
        c.split_candidates().iter().map(|s| (s.learner_threads, s.shares_ahead)).collect::<Vec<_>>()
    };
    assert_eq!(candidates(&[]), [(2, 0), (2, 1), (1, 1)], "lock-step first, then acting ahead, then a core to acting");
    assert_eq!(candidates(&["env.appearance=per_visit"]), [(2, 0), (2, 1), (1, 1)], "every world is measured alike");
    assert_eq!(candidates(&["learner.threads=1"]), [(1, 0), (1, 1)]);
    assert_eq!(candidates(&["learner.threads=0"]), [(0, 0), (0, 1), (1, 1)], "libtorch's default threads, or one");
    assert_eq!(candidates(&["distributed.shares_ahead=2"]), [(2, 0), (2, 2), (1, 2)]);
    assert_eq!(candidates(&["distributed.trajectories_per_version=0"]), [(2, 0), (1, 0)], "actors that never wait: the threads alone");
    assert_eq!(candidates(&["distributed.auto_split=false", "distributed.shares_ahead=1"]), [(2, 1)], "as set");
    assert_eq!(candidates(&["distributed.auto_split=false"]), [(2, 0)]);
}

#[test]
fn split_probe_times_are_checked() {
    for (set, field) in [("distributed.split_window_s=0", "distributed.split_window_s"), ("distributed.split_probe_every_s=-1", "distributed.split_probe_every_s")] {
        let mut l = ConfigLoader::new();
        l.set(set).unwrap();
        let e = l.finish().unwrap_err().to_string();
        assert!(e.contains(field) && e.contains("seconds"), "{e}");
    }
}

#[test]
fn the_single_process_mode_keeps_its_threads_in_every_world() {
    let mut l = ConfigLoader::new();
    l.set("env.appearance=per_visit").unwrap();
    l.set("learner.threads=3").unwrap();
    let c = l.finish().unwrap();
    assert_eq!(c.core_split(true), CoreSplit { learner_threads: 3, shares_ahead: 0 }, "local: no auto split");
    assert_eq!(c.core_split(false), c.distributed_split());
    assert_eq!(c.core_split(false), CoreSplit { learner_threads: 3, shares_ahead: 0 }, "distributed: starts in lock-step");
}

#[test]
fn half_resolution_needs_an_even_downsample() {
    let e = err_of("[render]\nresolution = \"half\"\n[model]\ndownsample = 3");
    assert!(e.starts_with("my.toml: `render.resolution`: \"half\" shades one value per 2x2 pixels and needs an even model.downsample"), "{e}");
    assert!(e.ends_with("got 3"), "{e}");
    let e = err_of("[render]\nresolution = \"quarter\"");
    assert!(e.contains("quarter") && e.contains("full") && e.contains("half"), "{e}");
    let mut l = ConfigLoader::new();
    l.text("[render]\nresolution = \"half\"", "ok.toml").unwrap();
    assert_eq!(l.finish().unwrap().render.resolution, crate::render::Resolution::Half);
    // "auto", the default, is half for the even default downsample and full for an odd one.
    use crate::render::Resolution;
    let world = |downsample: u32| {
        let mut l = ConfigLoader::new();
        l.set(&format!("model.downsample={downsample}")).unwrap();
        let c = l.finish().unwrap();
        assert_eq!(c.render.resolution, Resolution::Auto);
        c.world().render.resolution
    };
    assert_eq!((world(4), world(2), world(1), world(3)), (Resolution::Half, Resolution::Half, Resolution::Full, Resolution::Full));
}

#[test]
fn augment_keys_are_checked_and_name_themselves() {
    for (text, want) in [
        ("[augment]\nshift_px = 64", "my.toml: `augment.shift_px`: must be smaller than the pooled view (64x172 at model.downsample = 4), got 64"),
        ("[augment]\nbrightness = -0.1", "my.toml: `augment.brightness`: must be between 0 and 1"),
        ("[augment]\ncontrast = 1.0", "my.toml: `augment.contrast`: must be in [0, 1)"),
        ("[augment]\ngamma = 3.0", "my.toml: `augment.gamma`: must be between 0 and 2"),
        ("[augment]\nnoise_std = 2.0", "my.toml: `augment.noise_std`: must be between 0 and 1"),
        ("[augment]\nhaze_min_m = -1.0", "my.toml: `augment.haze_min_m`: must be 0 (off) or a positive number of metres, got -1"),
        ("[augment]\nhaze_min_m = 50.0\nhaze_max_m = 20.0", "my.toml: `augment.haze_max_m`: must be a number of metres of at least augment.haze_min_m (50), got 20"),
        ("[augment]\ndrac_weight = 0.5", "my.toml: `augment.drac_weight`: is on but no transform is"),
        ("[augment]\nsame_place_weight = 0.5", "my.toml: `augment.same_place_weight`: needs env.appearance = \"variants\""),
        ("[env]\nappearance = \"variants\"\nvariants = 1\n\n[augment]\nsame_place_weight = 0.5", "my.toml: `augment.same_place_weight`: needs env.variants >= 2"),
        ("[augment]\nsame_place_nodes = 1", "my.toml: `augment.same_place_nodes`: must be at least 2"),
        ("[augment]\nsame_place_temperature = 0.0", "my.toml: `augment.same_place_temperature`: must be a positive number"),
    ] {
        let e = err_of(text);
        assert!(e.starts_with(want), "{text}: {e}");
    }
    // Every lever off by default, and a full set of levers is valid.
    let c = Config::default_config();
    assert!(!c.augment.transforms() && c.augment.drac_weight == 0.0 && c.augment.same_place_weight == 0.0);
    let mut l = ConfigLoader::new();
    l.text("[env]\nappearance = \"variants\"\n[augment]\nshift_px = 4\ncontrast = 0.3\ndrac_weight = 0.1\nsame_place_weight = 0.1\napply_to = \"goal\"", "ok.toml").unwrap();
    assert_eq!(l.finish().unwrap().augment.apply_to, AugmentTarget::Goal);
}
