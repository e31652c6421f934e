//! `learner sweep`: the grid of settings (its own small file format) and the bookkeeping that
//! makes a sweep resumable; the command in `commands::sweep` runs the children.

pub mod grid;
