//! One module per subcommand.

pub mod render_map;
pub mod sweep;
pub mod train;
