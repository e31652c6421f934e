//! Range checks that types alone cannot express. Each failure names the dotted key.

use super::{Config, DeviceKind, LinkMode, RemoteConfig};

type Check = Result<(), (&'static str, String)>;

fn ensure(ok: bool, key: &'static str, message: impl Into<String>) -> Check {
    if ok {
        Ok(())
    } else {
        Err((key, message.into()))
    }
}

fn unit(x: f64, key: &'static str) -> Check {
    ensure((0.0..=1.0).contains(&x), key, format!("must be between 0 and 1, got {x}"))
}

fn positive(x: f64, key: &'static str) -> Check {
    ensure(x > 0.0 && x.is_finite(), key, format!("must be a positive number, got {x}"))
}

pub(super) fn validate(c: &Config) -> Check {
    // The world's own keys ([env], [render], [protocol]) are checked by the world crate, with
    // the same rules the Python package applies to its arguments.
    c.world().validate()?;
    let e = &c.env;

    let m = &c.model;
    ensure(m.downsample >= 1 && m.downsample <= e.image_height.min(e.image_width) / 8, "model.downsample", format!("must be 1..={} for {}x{} views, got {}", e.image_height.min(e.image_width) / 8, e.image_height, e.image_width, m.downsample))?;
    ensure(
        c.render.resolution != crate::render::Resolution::Half || m.downsample % 2 == 0,
        "render.resolution",
        format!("\"half\" shades one value per 2x2 pixels and needs an even model.downsample so that no pooled block splits one, got {}", m.downsample),
    )?;
    ensure(!m.conv_channels.is_empty(), "model.conv_channels", "needs at least one conv layer")?;
    ensure(m.conv_kernels.len() == m.conv_channels.len(), "model.conv_kernels", format!("needs one entry per conv layer ({}), got {}", m.conv_channels.len(), m.conv_kernels.len()))?;
    ensure(m.conv_strides.len() == m.conv_channels.len(), "model.conv_strides", format!("needs one entry per conv layer ({}), got {}", m.conv_channels.len(), m.conv_strides.len()))?;
    ensure(m.conv_channels.iter().all(|&x| x >= 1), "model.conv_channels", "every entry must be at least 1")?;
    ensure(m.conv_kernels.iter().all(|&x| x >= 1), "model.conv_kernels", "every entry must be at least 1")?;
    ensure(m.conv_strides.iter().all(|&x| x >= 1), "model.conv_strides", "every entry must be at least 1")?;
    ensure(crate::model::flops::checked_conv_layers(m, e.image_height, e.image_width).is_some(), "model.conv_kernels", format!(
        "a kernel is larger than its layer's input: the conv stack does not fit the {}x{} input (after downsample {}); use smaller kernels or strides, or less downsampling",
        e.image_height / m.downsample, e.image_width / m.downsample, m.downsample))?;
    ensure(m.embedding_size >= 1, "model.embedding_size", "must be at least 1")?;
    ensure(m.hidden_size >= 1, "model.hidden_size", "must be at least 1")?;

    let x = &c.exploration;
    unit(x.epsilon, "exploration.epsilon")?;
    unit(x.eps_start, "exploration.eps_start")?;
    unit(x.eps_end, "exploration.eps_end")?;
    unit(x.adaptive_eps_max, "exploration.adaptive_eps_max")?;
    unit(x.adaptive_eps_min, "exploration.adaptive_eps_min")?;
    ensure(x.adaptive_eps_min <= x.adaptive_eps_max, "exploration.adaptive_eps_min", format!("must not exceed exploration.adaptive_eps_max ({}), got {}", x.adaptive_eps_max, x.adaptive_eps_min))?;
    ensure(x.adaptive_window >= 1, "exploration.adaptive_window", "must be at least 1")?;

    let l = &c.learner;
    ensure(l.gamma > 0.0 && l.gamma <= 1.0, "learner.gamma", format!("must be in (0, 1], got {}", l.gamma))?;
    positive(l.reward_scale, "learner.reward_scale")?;
    positive(l.truncation_c, "learner.truncation_c")?;
    ensure(l.q_coef >= 0.0, "learner.q_coef", "must not be negative")?;
    ensure(l.ent_coef >= 0.0, "learner.ent_coef", "must not be negative")?;
    positive(l.trust_region_delta, "learner.trust_region_delta")?;
    ensure((0.0..1.0).contains(&l.avg_alpha), "learner.avg_alpha", format!("must be in [0, 1), got {}", l.avg_alpha))?;
    positive(l.lr, "learner.lr")?;
    unit(l.rmsprop_alpha, "learner.rmsprop_alpha")?;
    positive(l.rmsprop_eps, "learner.rmsprop_eps")?;
    positive(l.max_grad_norm, "learner.max_grad_norm")?;
    ensure(l.rollout_len >= 1, "learner.rollout_len", "must be at least 1")?;
    ensure(l.batch_trajectories >= 1, "learner.batch_trajectories", "must be at least 1")?;
    ensure(l.replay_batch_trajectories >= 1, "learner.replay_batch_trajectories", "must be at least 1")?;
    ensure(l.replay_capacity >= l.batch_trajectories, "learner.replay_capacity", "must hold at least one batch (learner.batch_trajectories)")?;
    ensure(l.replay_start <= l.replay_capacity, "learner.replay_start", "cannot exceed learner.replay_capacity")?;
    ensure(l.max_nonfinite_updates >= 1, "learner.max_nonfinite_updates", "must be at least 1")?;
    if l.device == DeviceKind::Cuda {
        // Checked here, not at the first tensor, so a CPU-only build says so before any work.
        ensure(tch::Cuda::is_available(), "learner.device", "is \"cuda\" but this libtorch has no CUDA device (see docs/performance.md, GPU)")?;
    }

    let a = &c.augment;
    let (net_h, net_w) = (e.image_height / m.downsample, e.image_width / m.downsample);
    ensure(a.shift_px < net_h.min(net_w), "augment.shift_px", format!("must be smaller than the pooled view ({net_h}x{net_w} at model.downsample = {}), got {}", m.downsample, a.shift_px))?;
    ensure(a.brightness >= 0.0 && a.brightness <= 1.0, "augment.brightness", format!("must be between 0 and 1 (inputs are in [0, 1]), got {}", a.brightness))?;
    ensure(a.contrast >= 0.0 && a.contrast < 1.0, "augment.contrast", format!("must be in [0, 1) (a factor of 1 - contrast must stay positive), got {}", a.contrast))?;
    ensure(a.gamma >= 0.0 && a.gamma <= 2.0, "augment.gamma", format!("must be between 0 and 2 (the power is exp(±gamma)), got {}", a.gamma))?;
    ensure(a.noise_std >= 0.0 && a.noise_std <= 1.0, "augment.noise_std", format!("must be between 0 and 1, got {}", a.noise_std))?;
    ensure(a.haze_min_m == 0.0 || (a.haze_min_m > 0.0 && a.haze_min_m.is_finite()), "augment.haze_min_m", format!("must be 0 (off) or a positive number of metres, got {}", a.haze_min_m))?;
    ensure(a.haze_min_m == 0.0 || (a.haze_max_m >= a.haze_min_m && a.haze_max_m.is_finite()), "augment.haze_max_m", format!("must be a number of metres of at least augment.haze_min_m ({}), got {}", a.haze_min_m, a.haze_max_m))?;
    ensure(a.drac_weight >= 0.0 && a.drac_weight.is_finite(), "augment.drac_weight", format!("must be a number of at least 0, got {}", a.drac_weight))?;
    ensure(a.drac_weight == 0.0 || a.transforms(), "augment.drac_weight", "is on but no transform is (augment.shift_px, brightness, contrast, gamma, noise_std, haze_min_m are all 0): the regulariser would compare a view with itself")?;
    ensure(a.same_place_weight >= 0.0 && a.same_place_weight.is_finite(), "augment.same_place_weight", format!("must be a number of at least 0, got {}", a.same_place_weight))?;
    ensure(a.same_place_weight == 0.0 || e.appearance == super::AppearanceMode::Variants, "augment.same_place_weight", format!(
        "needs env.appearance = \"variants\" (two stored pictures of a place under training's conditions), got \"{}\"", e.appearance.name()))?;
    ensure(a.same_place_weight == 0.0 || e.variants >= 2, "augment.same_place_weight", format!("needs env.variants >= 2 (two pictures of a place to pull together), got {}", e.variants))?;
    ensure(a.same_place_nodes >= 2, "augment.same_place_nodes", format!("must be at least 2 (one positive and at least one negative), got {}", a.same_place_nodes))?;
    positive(a.same_place_temperature, "augment.same_place_temperature")?;

    ensure(c.actor.envs >= 1, "actor.envs", "must be at least 1")?;
    let d = &c.distributed;
    ensure(d.max_actors >= 1, "distributed.max_actors", "must be at least 1")?;
    ensure((1..=d.max_actors).contains(&d.actors), "distributed.actors", format!("must be 1..={} (distributed.max_actors), got {}", d.max_actors, d.actors))?;
    ensure(d.inbox >= 1, "distributed.inbox", "must be at least 1")?;
    ensure(d.publish_every >= 1, "distributed.publish_every", "must be at least 1")?;
    ensure(
        d.shares_ahead == 0 || d.trajectories_per_version > 0,
        "distributed.shares_ahead",
        format!("must be 0 while distributed.trajectories_per_version is 0 (actors never wait, so there is nothing to run ahead of); got {}", d.shares_ahead),
    )?;
    ensure(d.shares_ahead <= 4, "distributed.shares_ahead", format!("must be at most 4 (each share ahead adds a training iteration of policy lag); got {}", d.shares_ahead))?;
    // Actors that wait for every new version would wait forever on a learner that trained
    // without publishing.
    ensure(
        d.publish_every == 1 || d.trajectories_per_version == 0,
        "distributed.publish_every",
        format!("must be 1 while distributed.trajectories_per_version is {} (actors wait for each new version); got {}", d.trajectories_per_version, d.publish_every),
    )?;
    ensure(d.connect_timeout_s >= 1, "distributed.connect_timeout_s", "must be at least 1")?;
    let seconds = |x: f32| x.is_finite() && x >= 0.0;
    ensure(d.split_window_s.is_finite() && d.split_window_s > 0.0, "distributed.split_window_s", format!("must be a number of seconds > 0, got {}", d.split_window_s))?;
    ensure(seconds(d.split_probe_every_s), "distributed.split_probe_every_s", format!("must be a number of seconds >= 0 (0: one probe, at the start), got {}", d.split_probe_every_s))?;
    ensure(seconds(d.straggler_timeout_s), "distributed.straggler_timeout_s", format!("must be a number of seconds >= 0 (0: wait for every share), got {}", d.straggler_timeout_s))?;
    ensure(seconds(d.hung_actor_timeout_s), "distributed.hung_actor_timeout_s", format!("must be a number of seconds >= 0 (0: never replace), got {}", d.hung_actor_timeout_s))?;
    ensure(
        d.hung_actor_timeout_s == 0.0 || d.hung_actor_timeout_s >= d.straggler_timeout_s,
        "distributed.hung_actor_timeout_s",
        format!("must be 0 or at least distributed.straggler_timeout_s ({}): an actor is a straggler before it is replaced; got {}", d.straggler_timeout_s, d.hung_actor_timeout_s),
    )?;
    let largest = [e.step_reward, e.offroad_reward, e.goal_reward].iter().fold(0.0f32, |m, r| m.max(r.abs()));
    ensure(d.max_abs_reward.is_finite() && d.max_abs_reward >= largest, "distributed.max_abs_reward", format!(
        "must be a finite number at least the largest |reward| of [env] ({largest}), got {}", d.max_abs_reward))?;
    ensure(d.held_views <= 65_536, "distributed.held_views", format!("must be 0..=65536, got {}", d.held_views))?;

    let r = &c.remote;
    validate_link(r)?;
    // The bridge's publisher on the learner's trajectory service takes one of its slots.
    ensure(r.listen.is_empty() || d.actors < d.max_actors, "distributed.actors", format!("must leave one of distributed.max_actors ({}) to the bridge of remote.listen, got {}", d.max_actors, d.actors))?;
    ensure((1..=d.max_actors).contains(&r.actors), "remote.actors", format!("must be 1..={} (distributed.max_actors), got {}", d.max_actors, r.actors))?;
    ensure(r.connect_timeout_s >= 1, "remote.connect_timeout_s", "must be at least 1")?;
    Ok(())
}

/// How the `[remote]` keys secure the link: endpoints, certificates, user/password and
/// `insecure` must select exactly one mode, and every endpoint must suit it.
fn validate_link(r: &RemoteConfig) -> Check {
    const CERTS: &str = "make them with ./launch.sh certs --out DIR, then pass --config DIR/learner-host.toml (or DIR/actor-host-TAG.toml on an actor host); see docs/security.md";
    let tls_keys = [("remote.tls_ca", &r.tls_ca), ("remote.tls_cert", &r.tls_cert), ("remote.tls_key", &r.tls_key)];
    let mode = r.mode();
    if mode == LinkMode::Tls {
        for (key, v) in tls_keys {
            ensure(!v.is_empty(), key, format!("must be set with the other remote.tls_* keys ({CERTS})"))?;
        }
        ensure(r.password_file.is_empty(), "remote.password_file", "set either the remote.tls_* keys (certificates) or remote.password_file (user/password), not both")?;
    }
    ensure(
        !(r.insecure && mode != LinkMode::Insecure),
        "remote.insecure",
        "is true, which turns authentication off, but remote.tls_* or remote.password_file are set: drop one or the other",
    )?;
    for (key, list) in [("remote.listen", &r.listen), ("remote.connect", &r.connect)] {
        for e in list {
            let Some(protocol) = link_endpoint(e) else {
                return Err((key, format!("`{e}` is not a Zenoh endpoint of this build (expected tls/HOST:PORT or tcp/HOST:PORT, e.g. tls/0.0.0.0:7447)")));
            };
            match protocol {
                LinkProtocol::Tls => ensure(mode == LinkMode::Tls, key, format!("`{e}` needs remote.tls_ca, remote.tls_cert and remote.tls_key ({CERTS})"))?,
                LinkProtocol::Tcp => {
                    ensure(mode != LinkMode::Tls, key, format!("`{e}` is plain TCP while remote.tls_* are set: use tls/{}", &e[4..]))?;
                    ensure(
                        mode == LinkMode::Password || r.insecure,
                        key,
                        format!(
                            "`{e}` would let anyone who reaches the port join the run: use tls/{} with certificates ({CERTS}); or set remote.password_file (user/password); or, on a network you trust, remote.insecure = true (--insecure)",
                            &e[4..]
                        ),
                    )?;
                }
            }
        }
    }
    for t in &r.actor_hosts {
        ensure(host_tag(t), "remote.actor_hosts", format!("`{t}`: a host tag is 1 to 24 letters, digits or `-`"))?;
    }
    ensure(r.user.is_empty() || host_tag(&r.user), "remote.user", format!("`{}`: a user name is a host tag, 1 to 24 letters, digits or `-`", r.user))?;
    ensure(
        r.listen.iter().all(|e| link_endpoint(e) != Some(LinkProtocol::Tls)) || !r.actor_hosts.is_empty(),
        "remote.actor_hosts",
        "must list the actor hosts' tags (their certificates' common names) when remote.listen has tls/ endpoints; DIR/learner-host.toml of ./launch.sh certs sets it",
    )?;
    Ok(())
}

/// A host tag (an actor host's name on the link, its certificate's common name, its user
/// name): 1 to 24 ASCII letters, digits or `-`.
pub fn host_tag(s: &str) -> bool {
    !s.is_empty() && s.len() <= 24 && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-')
}

/// The link protocols the bridge is built with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkProtocol {
    Tcp,
    Tls,
}

/// `tcp/HOST:PORT` or `tls/HOST:PORT` with a numeric port; the bridge parses it once more with
/// Zenoh's own parser.
pub fn link_endpoint(e: &str) -> Option<LinkProtocol> {
    let (protocol, addr) = if let Some(a) = e.strip_prefix("tcp/") {
        (LinkProtocol::Tcp, a)
    } else if let Some(a) = e.strip_prefix("tls/") {
        (LinkProtocol::Tls, a)
    } else {
        return None;
    };
    let addr = addr.split('#').next().unwrap_or_default();
    match addr.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok_and(|p| p > 0) => Some(protocol),
        _ => None,
    }
}

/// `tcp/HOST:PORT` with a numeric port.
pub fn tcp_endpoint(e: &str) -> bool {
    link_endpoint(e) == Some(LinkProtocol::Tcp)
}
