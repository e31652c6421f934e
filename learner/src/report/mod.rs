//! `report`: Table I, learning-curve figures, routes and REPORT.md rebuilt from run
//! folders alone (no training). The pieces are pure where they can be (stats, table layout,
//! findings) and tested by hand-computed values; drawing is in `figures` and `routes`.

pub mod curves;
pub mod figures;
pub mod findings;
pub mod routes;
pub mod runs;
pub mod stats;
pub mod table;
