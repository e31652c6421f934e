//! ACER (Wang et al. 2016) for the UVFA network: Retrace targets, truncated importance
//! weights with bias correction, and the efficient trust region with an average policy.

pub mod augment;
pub mod invariance;
pub mod learner;
pub mod losses;
pub mod retrace;
pub mod same_place;
pub mod trust_region;

#[cfg(test)]
mod losses_tests;

pub use learner::{Acer, AcerError, Places, UpdateStats};
