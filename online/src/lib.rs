//! `ddrmpc-online`: the frozen side of data-driven robust MPC for greenhouse
//! heating. It loads one artifact and turns (state, forecast, time) into a
//! heating power by solving a robust MPC step as an LP on clarabel.
//!
//! Nothing here knows about CSV, polars, plotting or training.
#![forbid(unsafe_code)]

pub mod artifact;
pub mod encoding;
pub mod estimator;
#[doc(hidden)]
pub mod fuzz_checks;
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
