//! What a step takes and gives: the controller's options, one hour's input,
//! the decision with its status and plan, and why a controller or a step
//! was refused.

use serde::Serialize;

use crate::lp::Formulation;
use crate::mode::Mode;
use crate::policy::Policy;
use crate::worst_case::WorstCaseError;

/// An upper limit on one state over the horizon: a pipe rail's water at
/// the boiler's high limit (ARCHITECTURE §5.1), as the LP takes it (the
/// artifact's `node_limit` names the state, [`crate::artifact::StateLimit`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeLimit {
    /// Index of the state in the model.
    pub node: usize,
    pub max_c: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerOptions {
    /// Intersect every robust set with B = {w_sol ≥ −v̂_sol} (ARCHITECTURE §4.4).
    pub physical_bounds: bool,
    /// Compute `worst_case_air_c` after each solve (the deployed controller
    /// always does). The closed-loop simulator, which only applies the
    /// heating, turns it off: `worst_case_air_c` then repeats
    /// `predicted_air_c` and `worst_case_ok` is false.
    pub worst_case_report: bool,
    /// Keep this state at or below its limit along the nominal plan
    /// (x_k[node] ≤ max for k = 1..H at w = 0; robust modes bound the
    /// nominal inputs h, not their disturbance feedback). `None`: the
    /// artifact's own `node_limit`, if it has one; `Some`: this limit
    /// instead of the artifact's.
    pub node_limit: Option<NodeLimit>,
}

impl Default for ControllerOptions {
    fn default() -> Self {
        ControllerOptions {
            physical_bounds: true,
            worst_case_report: true,
            node_limit: None,
        }
    }
}

/// One hour's data. All slices have length H except `x0_c` (n states).
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// Decision hour t (Unix seconds, UTC); lead k is the hour t + k·Δt.
    pub time_utc: i64,
    /// State at the start of the decision hour [°C], air first.
    pub x0_c: &'a [f64],
    /// Forecast ambient temperature for hours t..t+H−1 [°C].
    pub forecast_ambient_c: &'a [f64],
    /// Forecast GHI for hours t..t+H−1 [W/m²].
    pub forecast_solar_w_m2: &'a [f64],
    /// Floor for hours t+1..t+H [°C].
    pub floors_c: &'a [f64],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Solved, no floor slack used (≤ 1e-6 K).
    Optimal,
    /// Solved, but some floor could only be met with slack.
    Soft,
    /// The solver failed; the safe rule of [`Controller::step`](super::controller::Controller::step) decided.
    Fallback,
}

impl Status {
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Optimal => "optimal",
            Status::Soft => "soft",
            Status::Fallback => "fallback",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepOutput {
    /// u_0 = h_0 clipped to [0, u_max] [W].
    pub heating_w: f64,
    pub status: Status,
    /// Air temperature at t+1..t+H with w = 0 [°C].
    pub predicted_air_c: Vec<f64>,
    /// Minimum air temperature at t+1..t+H over the mode's set [°C]
    /// (CEMPC: the set {0}, so the predicted values), computed by
    /// [`crate::worst_case`] independently of the LP.
    pub worst_case_air_c: Vec<f64>,
    /// False when the worst-case LP failed; `worst_case_air_c` then repeats
    /// `predicted_air_c`.
    pub worst_case_ok: bool,
    /// Wall time of the LP data update and solve(s), fallback LP included [ms].
    pub solve_ms: f64,
    /// Interior-point iterations of those solves.
    pub iterations: u32,
    /// Largest floor slack of the plan [K] (NaN on fallback).
    pub max_slack_k: f64,
    /// LP optimum Σ h_j Δt + ρ Σ s_k [kWh] (NaN on fallback).
    pub objective_kwh: f64,
    pub policy: Policy,
}

#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error("artifact field {field}: {reason}")]
    Artifact { field: String, reason: String },
    /// The artifact fails [`crate::encoding::validate`].
    #[error(transparent)]
    Invalid(#[from] crate::encoding::ArtifactError),
    #[error("RMPC budget Ω = {0} must be finite and ≥ 0")]
    BadOmega(f64),
    #[error("step input {field} has {got} entries, expected {expected}")]
    InputLength {
        field: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("step input {field}[{index}] is not finite")]
    InputNotFinite { field: &'static str, index: usize },
    #[error("clarabel refused the {what} LP: {reason}")]
    Solver { what: &'static str, reason: String },
    #[error(transparent)]
    WorstCase(#[from] WorstCaseError),
    #[error("mode {mode:?} needs the knapsack or generated formulation, not {formulation:?}")]
    Formulation { mode: Mode, formulation: Formulation },
}

pub(super) fn artifact_error(field: impl Into<String>, reason: impl Into<String>) -> StepError {
    StepError::Artifact {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Margin above the next floor below which the fallback heats at full power [K].
pub const FALLBACK_MARGIN_K: f64 = 1.0;
/// Slack above which a solved step reports [`Status::Soft`] [K].
pub const SLACK_TOL_K: f64 = 1e-6;
/// Wall-clock limit of one clarabel solve [s]; beyond it the step falls back.
pub const SOLVE_TIME_LIMIT_S: f64 = 10.0;
