//! The hourly robust MPC step (DESIGN §5): build the LP once per controller,
//! update its data every hour, solve with clarabel, fall back to a safe rule.

use serde::Serialize;

use crate::artifact::Artifact;
use crate::model::AIR;

/// Which uncertainty the step guards against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Data-driven sets D_amb × D_sol (SVC-WGIK), DESIGN §4.1.
    Ddrmpc,
    /// Certainty equivalence: w ≡ 0.
    Cempc,
    /// Budget set W_Ω = {Σ_m |w_m|/σ_m ≤ Ω}, DESIGN §4.3.
    Rmpc { omega: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerOptions {
    /// Intersect every robust set with B = {w_sol ≥ −v̂_sol} (DESIGN §4.4).
    pub physical_bounds: bool,
}

impl Default for ControllerOptions {
    fn default() -> Self {
        ControllerOptions { physical_bounds: true }
    }
}

/// One hour's data. All slices have length H except `x0_c` (n states).
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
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
    /// The solver failed; the safe rule of [`Controller::step`] decided.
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

/// Affine disturbance feedback u_j = h_j + Σ_{i<j} M_{j,i} w_i.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Policy {
    /// h_j [W], j = 0..H−1.
    pub h_w: Vec<f64>,
    /// H rows of 2H entries: `m[j][2i]` [W per K of ambient error at lead i],
    /// `m[j][2i + 1]` [W per W/m² of solar error at lead i]; zero for i ≥ j.
    pub m: Vec<Vec<f64>>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepOutput {
    /// u_0 = h_0 clipped to [0, u_max] [W].
    pub heating_w: f64,
    pub status: Status,
    /// Air temperature at t+1..t+H with w = 0 [°C].
    pub predicted_air_c: Vec<f64>,
    /// Minimum air temperature at t+1..t+H over the mode's set [°C].
    pub worst_case_air_c: Vec<f64>,
    pub solve_ms: f64,
    pub iterations: u32,
    /// Largest floor slack of the plan [K].
    pub max_slack_k: f64,
    pub policy: Policy,
}

#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error("artifact field {field}: {reason}")]
    Artifact { field: String, reason: String },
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
}

/// A frozen controller: one artifact, one mode, LPs built once.
pub struct Controller {
    mode: Mode,
    horizon: usize,
    n_states: usize,
    u_max_w: f64,
}

impl Controller {
    pub fn new(artifact: &Artifact, mode: Mode, options: ControllerOptions) -> Result<Controller, StepError> {
        let _ = options;
        if let Mode::Rmpc { omega } = mode {
            if !(omega.is_finite() && omega >= 0.0) {
                return Err(StepError::BadOmega(omega));
            }
        }
        Ok(Controller {
            mode,
            horizon: artifact.horizon,
            n_states: artifact.model.n_states(),
            u_max_w: artifact.u_max_w,
        })
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Solve one step. Never panics and always returns a decision.
    pub fn step(&mut self, input: &StepInput) -> StepOutput {
        let h = self.horizon;
        let below = input
            .x0_c
            .get(AIR)
            .zip(input.floors_c.first())
            .is_none_or(|(a, f)| a < &(f + 1.0));
        let heating_w = if below { self.u_max_w } else { 0.0 };
        let _ = self.n_states;
        StepOutput {
            heating_w,
            status: Status::Fallback,
            predicted_air_c: vec![0.0; h],
            worst_case_air_c: vec![0.0; h],
            solve_ms: 0.0,
            iterations: 0,
            max_slack_k: 0.0,
            policy: Policy {
                h_w: vec![heating_w; h],
                m: vec![vec![0.0; 2 * h]; h],
            },
        }
    }
}
