//! The hourly robust MPC step (ARCHITECTURE §5): build the LP once per controller,
//! update its data every hour, solve with clarabel, fall back to a safe rule.
//!
//! One idea a file, each using only the ones listed before it:
//!
//! - `io.rs`: what a step takes and gives ([`StepInput`], [`StepOutput`],
//!   [`Status`], [`StepError`], [`ControllerOptions`], the tolerances);
//! - `solve.rs`: one LP with its clarabel solver, the hour's data loaded,
//!   piece generation with the all-pieces LP behind it;
//! - `clear_sky.rs`: the per-step solar scale of `ddrmpc-lead-cs`;
//! - `robust_sets.rs`: the mode's sets in the LP's units;
//! - `controller.rs`: [`Controller`]'s state and what it tells about itself;
//! - `build.rs`: building a controller ([`Controller::new`]) and the set of
//!   its worst case ([`oracle_set`]);
//! - `regime.rs`: the regime switch of `ddrmpc-regime`;
//! - `fallback.rs`: the safe rule ([`Controller::fallback`]);
//! - `hour.rs`: one hour ([`Controller::step`]).

mod build;
mod clear_sky;
mod controller;
mod fallback;
mod hour;
mod io;
mod regime;
mod robust_sets;
mod solve;

pub use crate::mode::Mode;
pub use crate::policy::Policy;
pub use build::oracle_set;
pub use controller::Controller;
pub use io::{
    ControllerOptions, NodeLimit, Status, StepError, StepInput, StepOutput, FALLBACK_MARGIN_K, SLACK_TOL_K,
    SOLVE_TIME_LIMIT_S,
};
