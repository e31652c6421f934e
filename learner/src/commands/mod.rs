//! One module per subcommand.

pub mod contact;
pub mod curves;
pub mod eval;
pub mod predict;
pub mod render_map;
pub mod report;
pub mod sweep;
pub mod town;
pub mod train;
