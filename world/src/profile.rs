//! The stage spans that the agent's profiler adds up (`navrl::profile`): the world marks its
//! own hot stages (rendering) with the same target, so its time shows in the same table.

/// The target of stage spans: `tracing::info_span!(target: navworld::profile::TARGET, "render")`.
pub const TARGET: &str = "stage";

/// Runs `f` inside a stage span named `name`.
#[macro_export]
macro_rules! stage {
    ($name:literal, $body:expr) => {{
        let _stage = tracing::info_span!(target: $crate::profile::TARGET, $name).entered();
        $body
    }};
}
