//! `ddrmpc-online`: the frozen side of data-driven robust MPC for greenhouse
//! heating. It loads one artifact and turns (state, forecast, time) into a
//! heating power by solving a robust MPC step as an LP on clarabel.
//!
//! Nothing here knows about CSV, polars, plotting or training.
//!
//! The feature `test-support` adds what tests and fuzz targets share: the
//! example artifact (`encoding::fixture`) and the fuzz targets' bodies
//! (`fuzz_checks`). The deployed binary is built without it.
#![forbid(unsafe_code)]

pub mod artifact;
pub mod encoding;
pub mod estimator;
#[cfg(feature = "test-support")]
#[doc(hidden)]
pub mod fuzz_checks;
mod linalg;
pub mod lp;
pub mod mode;
pub mod model;
pub mod mos;
mod policy; // its `Policy` is re-exported by `step`
pub mod protocol;
pub mod reload;
pub mod schedule;
pub mod setpoint;
pub mod sets;
pub mod solar;
pub mod step;
pub mod time;
pub mod worst_case;
