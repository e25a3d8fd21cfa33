//! The hourly robust MPC step (ARCHITECTURE §5): build the LP once per controller,
//! update its data every hour, solve with clarabel, fall back to a safe rule.

use std::time::Instant;

use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus};
use serde::Serialize;

use crate::artifact::Artifact;
use crate::lp::generation::{Outcome, Slots};
use crate::lp::horizon::Horizon;
use crate::lp::{Formulation, LpSet, LpSpec, MpcLp};
use crate::model::AIR;
use crate::sets::{BudgetSet, SetError, SvcPolytope, WScale};
use crate::solar::SolarRegime;
use crate::worst_case::{Method, OracleSet, WorstCase, WorstCaseError, WorstCaseReport};

pub use crate::mode::Mode;
pub use crate::policy::Policy;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControllerOptions {
    /// Intersect every robust set with B = {w_sol ≥ −v̂_sol} (ARCHITECTURE §4.4).
    pub physical_bounds: bool,
    /// Compute `worst_case_air_c` after each solve (the deployed controller
    /// always does). The closed-loop simulator, which only applies the
    /// heating, turns it off: `worst_case_air_c` then repeats
    /// `predicted_air_c` and `worst_case_ok` is false.
    pub worst_case_report: bool,
}

impl Default for ControllerOptions {
    fn default() -> Self {
        ControllerOptions {
            physical_bounds: true,
            worst_case_report: true,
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

fn artifact_error(field: impl Into<String>, reason: impl Into<String>) -> StepError {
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

fn solver_settings() -> DefaultSettings<f64> {
    // Data updates need the problem as given: no presolve, explicit zeros kept.
    // Iterative refinement of the KKT solves off: on these LPs it took 45 %
    // of every solve (NYC season: 17.1 → 9.2 ms per DDRMPC step, RMPC
    // 0.55 → 0.34 ms) for the same iteration counts and the same decisions.
    // Convergence is judged on the true residuals of each iterate either
    // way; the tests hold every formulation to the plain LP's optimum (1e-6
    // relative) and every plan to the independent worst case (1e-6 K).
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .iterative_refinement_enable(false)
        .max_iter(200)
        .time_limit(SOLVE_TIME_LIMIT_S)
        .build()
        .expect("valid clarabel settings")
}

/// One LP with its solver and preallocated update buffers.
struct SolvedLp {
    lp: MpcLp,
    solver: DefaultSolver<f64>,
    b: Vec<f64>,
    forecast_values: Vec<f64>,
    /// [`Formulation::Generated`]: the piece slots, kept from one step to the next.
    slots: Slots,
    /// [`Formulation::Generated`]: the same LP with every piece, used when
    /// generation is incomplete (same variable layout).
    full: Option<Box<SolvedLp>>,
    /// Whether the last solution came from `full`.
    used_full: bool,
}

/// What one solve left behind.
struct SolveResult {
    ok: bool,
    iterations: u32,
    objective: f64,
}

impl SolvedLp {
    fn new(what: &'static str, mut lp: MpcLp) -> Result<SolvedLp, StepError> {
        let groups = std::mem::take(&mut lp.groups);
        let pieces = std::mem::take(&mut lp.pieces);
        let slots = Slots::new(groups, pieces, &mut lp.problem.a.nzval);
        let p = lp.problem.p();
        let solver = DefaultSolver::new(
            &p,
            &lp.problem.q,
            &lp.problem.a,
            &lp.problem.b,
            &lp.problem.cones,
            solver_settings(),
        )
        .map_err(|e| StepError::Solver {
            what,
            reason: e.to_string(),
        })?;
        let b = lp.problem.b.clone();
        let forecast_values = vec![0.0; lp.forecast_nz.len()];
        Ok(SolvedLp {
            lp,
            solver,
            b,
            forecast_values,
            slots,
            full: None,
            used_full: false,
        })
    }

    /// Load this step's data into the solver.
    fn load(&mut self, free_air_c: &[f64], floors_c: &[f64], solar_w_m2: &[f64]) -> bool {
        self.lp.fill_b(free_air_c, floors_c, &mut self.b);
        let mut ok = self.solver.update_b(&self.b).is_ok();
        if !self.forecast_values.is_empty() {
            self.lp.fill_forecast(solar_w_m2, &mut self.forecast_values);
            let update = std::iter::zip(self.lp.forecast_nz.iter(), self.forecast_values.iter());
            ok &= self.solver.update_A(&update).is_ok();
        }
        ok
    }

    fn result(&self, ok: bool, iterations: u32) -> SolveResult {
        let sol = &self.solver.solution;
        let solved = matches!(sol.status, SolverStatus::Solved | SolverStatus::AlmostSolved);
        SolveResult {
            ok: ok && solved && sol.x.iter().all(|v| v.is_finite()),
            iterations,
            objective: sol.obj_val,
        }
    }

    fn solve(&mut self, free_air_c: &[f64], floors_c: &[f64], solar_w_m2: &[f64]) -> SolveResult {
        self.used_full = false;
        if !self.load(free_air_c, floors_c, solar_w_m2) {
            return SolveResult {
                ok: false,
                iterations: 0,
                objective: f64::NAN,
            };
        }
        if self.slots.is_empty() {
            self.solver.solve();
            return self.result(true, self.solver.solution.iterations);
        }
        let outcome = self.slots.solve(&mut self.solver);
        let iterations = self.slots.iterations;
        if outcome == Outcome::Exact {
            return self.result(true, iterations);
        }
        match self.full.as_deref_mut() {
            Some(full) => {
                let res = full.solve(free_air_c, floors_c, solar_w_m2);
                self.used_full = true;
                SolveResult {
                    iterations: iterations + res.iterations,
                    ..res
                }
            }
            None => self.result(false, iterations),
        }
    }

    /// This step's solar scale, for this LP and its all-pieces twin.
    fn set_solar_scale(&mut self, s: &[f64]) {
        self.lp.set_solar_scale(s);
        if let Some(full) = self.full.as_deref_mut() {
            full.set_solar_scale(s);
        }
    }

    fn x(&self) -> &[f64] {
        match (&self.full, self.used_full) {
            (Some(full), true) => full.x(),
            _ => &self.solver.solution.x,
        }
    }
}

/// The set a mode's worst case is taken over, in physical units.
pub fn oracle_set(artifact: &Artifact, mode: Mode) -> OracleSet<'_> {
    let (ambient, solar) = (&artifact.sets.ambient, &artifact.sets.solar);
    match mode {
        Mode::Ddrmpc => OracleSet::Svc { ambient, solar },
        Mode::DdrmpcLead => OracleSet::SvcLead { ambient, solar },
        // In clear-sky units: the worst case scales the solar block per step
        // (`WorstCase::set_solar_gain`). Without the set the controller refuses
        // the mode; the pooled set is the harmless stand-in here.
        Mode::DdrmpcLeadCs | Mode::DdrmpcRegime => OracleSet::SvcLead {
            ambient,
            solar: artifact.sets.solar_clear_sky.as_ref().map_or(solar, |c| &c.set),
        },
        Mode::Rmpc { omega } => OracleSet::Budget {
            sigma: &artifact.rmpc_sigma,
            omega,
        },
        Mode::Cempc => OracleSet::Nominal,
    }
}

/// Per-step solar scale of clear-sky-unit sets: w_sol,k = n_k(t) r_k and the
/// LP's w̃_k = r_k / σ_r,k, so s_k(t) = n_k(t) σ_r,k.
#[derive(Debug, Clone)]
struct ClearSkyScale {
    latitude_deg: f64,
    longitude_deg: f64,
    floor_w_m2: f64,
    dt_s: i64,
    sigma_r: Vec<f64>,
    /// n_k(t) of the last step [W/m² per unit of r].
    normaliser: Vec<f64>,
}

impl ClearSkyScale {
    fn update(&mut self, time_utc: i64) {
        for (k, n) in self.normaliser.iter_mut().enumerate() {
            *n = crate::solar::clear_sky_normaliser_w_m2(
                time_utc + k as i64 * self.dt_s,
                self.latitude_deg,
                self.longitude_deg,
                self.floor_w_m2,
            );
        }
    }

    /// s_k(t) = n_k(t) σ_r,k of the last [`update`](Self::update) into `out`.
    fn write_scale(&self, out: &mut [f64]) {
        for ((s, n), sigma) in out.iter_mut().zip(&self.normaliser).zip(&self.sigma_r) {
            *s = n * sigma;
        }
    }
}

/// Mode `ddrmpc-regime`: the regime rule and one controller per regime
/// that has a set of its own (`None`: the pooled clear-sky controller that
/// holds this switch decides).
struct RegimeSwitch {
    latitude_deg: f64,
    longitude_deg: f64,
    sun_min_w_m2: f64,
    clear_index_min: f64,
    controllers: Vec<Option<Controller>>,
    last: Option<SolarRegime>,
    last_used_own_set: bool,
}

/// A frozen controller: one artifact, one mode, LPs built once.
pub struct Controller {
    mode: Mode,
    h: usize,
    n: usize,
    u_max_w: f64,
    horizon: Horizon,
    scale: WScale,
    /// Mode `ddrmpc-lead-cs`: what turns the decision hour into this step's
    /// solar scale.
    clear_sky: Option<ClearSkyScale>,
    /// Mode `ddrmpc-regime`: the per-regime controllers.
    regimes: Option<Box<RegimeSwitch>>,
    main: SolvedLp,
    /// The CEMPC LP the fallback of a robust mode uses.
    cempc: Option<SolvedLp>,
    worst: WorstCase,
    worst_case_report: bool,
    free_air_c: Vec<f64>,
    solar_w_m2: Vec<f64>,
    report: WorstCaseReport,
}

impl Controller {
    pub fn new(artifact: &Artifact, mode: Mode, options: ControllerOptions) -> Result<Controller, StepError> {
        Controller::with_formulation(artifact, mode, options, Formulation::Generated)
    }

    /// Like [`Controller::new`] with a chosen SVC formulation (the plain one is the reference).
    pub fn with_formulation(
        artifact: &Artifact,
        mode: Mode,
        options: ControllerOptions,
        formulation: Formulation,
    ) -> Result<Controller, StepError> {
        if mode == Mode::DdrmpcRegime {
            return Controller::with_regimes(artifact, options, formulation);
        }
        let h = artifact.horizon;
        if h == 0 {
            return Err(artifact_error("horizon", "must be at least 1"));
        }
        artifact.model.check().map_err(|e| artifact_error("model", e))?;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(artifact.u_max_w) {
            return Err(artifact_error(
                "u_max_w",
                format!("{} is not a positive number", artifact.u_max_w),
            ));
        }
        if !positive(artifact.model.dt_s) {
            return Err(artifact_error("model.dt_s", "is not a positive number"));
        }
        if !positive(artifact.cost.penalty_kwh_per_k) {
            return Err(artifact_error("cost.penalty_kwh_per_k", "is not a positive number"));
        }
        if !artifact.site.ground_c.is_finite() {
            return Err(artifact_error("site.ground_c", "is not finite"));
        }
        if let Mode::Rmpc { omega } = mode {
            if !(omega.is_finite() && omega >= 0.0) {
                return Err(StepError::BadOmega(omega));
            }
        }
        let sigma_ok = artifact.rmpc_sigma.len() == 2 * h;
        let mut scale = if sigma_ok {
            WScale::from_sigma(&artifact.rmpc_sigma)
        } else {
            WScale::unit(2 * h)
        };
        if mode == Mode::DdrmpcLeadCs && matches!(formulation, Formulation::Plain | Formulation::Substituted) {
            // The per-step solar scale rewrites the knapsack form's equalities.
            return Err(StepError::Formulation { mode, formulation });
        }
        let clear_sky = match (mode, &artifact.sets.solar_clear_sky) {
            (Mode::DdrmpcLeadCs, None) => {
                return Err(artifact_error(
                    "sets.solar_clear_sky",
                    "is absent: the artifact has no clear-sky-unit solar set (refit to use ddrmpc-lead-cs)",
                ))
            }
            (Mode::DdrmpcLeadCs, Some(cs)) => {
                if cs.scale.len() != h || cs.scale.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err(artifact_error(
                        "sets.solar_clear_sky.scale",
                        format!("needs {h} positive finite entries"),
                    ));
                }
                if !(cs.floor_w_m2.is_finite() && cs.floor_w_m2 > 0.0) {
                    return Err(artifact_error(
                        "sets.solar_clear_sky.floor_w_m2",
                        "is not a positive number",
                    ));
                }
                // Until the first step: the night scale n = floor.
                let c = ClearSkyScale {
                    latitude_deg: artifact.site.latitude_deg,
                    longitude_deg: artifact.site.longitude_deg,
                    floor_w_m2: cs.floor_w_m2,
                    dt_s: artifact.model.dt_s.round() as i64,
                    sigma_r: cs.scale.clone(),
                    normaliser: vec![cs.floor_w_m2; h],
                };
                c.write_scale(&mut scale.s[h..]);
                Some(c)
            }
            _ => None,
        };
        let horizon = Horizon::new(&artifact.model, h, artifact.site.ground_c);
        let set_error = |e: SetError| artifact_error("sets", e.to_string());
        let mut lead: (Vec<SvcPolytope>, Vec<SvcPolytope>) = (Vec::new(), Vec::new());
        let (svc, budget) = match mode {
            Mode::Ddrmpc => {
                let a = SvcPolytope::new("sets.ambient", &artifact.sets.ambient, &scale.s[..h]).map_err(set_error)?;
                let s = SvcPolytope::new("sets.solar", &artifact.sets.solar, &scale.s[h..]).map_err(set_error)?;
                (Some((a, s)), None)
            }
            Mode::DdrmpcLead | Mode::DdrmpcLeadCs => {
                let (solar_name, solar_set, solar_scale) = match &artifact.sets.solar_clear_sky {
                    Some(cs) if mode == Mode::DdrmpcLeadCs => ("sets.solar_clear_sky.set", &cs.set, &cs.scale[..]),
                    _ => ("sets.solar", &artifact.sets.solar, &scale.s[h..]),
                };
                for (name, set, lp_scale, out) in [
                    ("sets.ambient", &artifact.sets.ambient, &scale.s[..h], &mut lead.0),
                    (solar_name, solar_set, solar_scale, &mut lead.1),
                ] {
                    if set.prefixes.len() != h {
                        return Err(artifact_error(
                            format!("{name}.prefixes"),
                            format!(
                                "has {} lead-aware sets, expected horizon = {h} (refit to use ddrmpc-lead)",
                                set.prefixes.len()
                            ),
                        ));
                    }
                    for k in 1..=h {
                        let field = format!("{name}.prefixes[{}]", k - 1);
                        let poly = SvcPolytope::new(&field, &set.prefix_set(k), &lp_scale[..k]).map_err(set_error)?;
                        out.push(poly);
                    }
                }
                (None, None)
            }
            Mode::Rmpc { omega } => {
                if !sigma_ok {
                    return Err(artifact_error(
                        "rmpc_sigma",
                        format!("has {} entries, expected {}", artifact.rmpc_sigma.len(), 2 * h),
                    ));
                }
                (
                    None,
                    Some(BudgetSet::new(&artifact.rmpc_sigma, &scale, omega).map_err(set_error)?),
                )
            }
            // `ddrmpc-regime` is built by `with_regimes` from lead-cs controllers.
            Mode::Cempc | Mode::DdrmpcRegime => (None, None),
        };
        let set = match (&svc, &budget) {
            (Some((a, s)), _) => LpSet::Svc { ambient: a, solar: s },
            (_, Some(b)) => LpSet::Budget(b),
            _ if matches!(mode, Mode::DdrmpcLead | Mode::DdrmpcLeadCs) => LpSet::SvcLead {
                ambient: &lead.0,
                solar: &lead.1,
            },
            _ => LpSet::Nominal,
        };
        let spec = LpSpec {
            horizon: &horizon,
            u_max_kw: artifact.u_max_w / 1e3,
            dt_h: artifact.model.dt_s / 3600.0,
            penalty_kwh_per_k: artifact.cost.penalty_kwh_per_k,
            set,
            physical_bounds: options.physical_bounds,
            scale: &scale,
            formulation,
            solar_scale_per_step: clear_sky.is_some(),
        };
        let mut main = SolvedLp::new("MPC", MpcLp::build(&spec))?;
        if !main.slots.is_empty() {
            let full = MpcLp::build(&LpSpec {
                formulation: Formulation::Knapsack,
                ..spec
            });
            main.full = Some(Box::new(SolvedLp::new("MPC (all pieces)", full)?));
        }
        let cempc = match mode {
            Mode::Cempc => None,
            _ => Some(SolvedLp::new(
                "CEMPC fallback",
                MpcLp::build(&LpSpec {
                    set: LpSet::Nominal,
                    solar_scale_per_step: false,
                    ..spec
                }),
            )?),
        };
        let oracle = oracle_set(artifact, mode);
        let worst = WorstCase::with_method(
            &artifact.model,
            h,
            artifact.site.ground_c,
            artifact.u_max_w,
            oracle,
            options.physical_bounds,
            Method::Knapsack,
        )?;
        Ok(Controller {
            mode,
            h,
            n: artifact.model.n_states(),
            u_max_w: artifact.u_max_w,
            horizon,
            scale,
            clear_sky,
            regimes: None,
            main,
            cempc,
            worst,
            worst_case_report: options.worst_case_report,
            free_air_c: vec![0.0; h],
            solar_w_m2: vec![0.0; h],
            report: WorstCaseReport {
                air_min_c: vec![0.0; h],
                u_min_w: vec![0.0; h],
                u_max_w: vec![0.0; h],
            },
        })
    }

    /// Mode `ddrmpc-regime`: the pooled clear-sky controller, which holds
    /// one controller per regime that has a set of its own.
    fn with_regimes(
        artifact: &Artifact,
        options: ControllerOptions,
        formulation: Formulation,
    ) -> Result<Controller, StepError> {
        let Some(regimes) = &artifact.sets.solar_regimes else {
            return Err(artifact_error(
                "sets.solar_regimes",
                "is missing: mode ddrmpc-regime needs an artifact fitted with solar regimes (refit with this version)",
            ));
        };
        if regimes.regimes.len() != SolarRegime::ALL.len() {
            return Err(artifact_error(
                "sets.solar_regimes.regimes",
                format!(
                    "has {} entries, expected {}",
                    regimes.regimes.len(),
                    SolarRegime::ALL.len()
                ),
            ));
        }
        let mut pooled = Controller::with_formulation(artifact, Mode::DdrmpcLeadCs, options, formulation)?;
        let mut controllers = Vec::with_capacity(regimes.regimes.len());
        for (i, g) in regimes.regimes.iter().enumerate() {
            controllers.push(match &g.set {
                Some(cs) => {
                    let mut own = artifact.clone();
                    own.sets.solar_clear_sky = Some(cs.clone());
                    own.sets.solar_regimes = None;
                    let c =
                        Controller::with_formulation(&own, Mode::DdrmpcLeadCs, options, formulation).map_err(|e| {
                            match e {
                                StepError::Artifact { field, reason } => StepError::Artifact {
                                    field: field.replacen(
                                        "sets.solar_clear_sky",
                                        &format!("sets.solar_regimes.regimes[{i}].set"),
                                        1,
                                    ),
                                    reason,
                                },
                                other => other,
                            }
                        })?;
                    Some(c)
                }
                None => None,
            });
        }
        pooled.mode = Mode::DdrmpcRegime;
        pooled.regimes = Some(Box::new(RegimeSwitch {
            latitude_deg: artifact.site.latitude_deg,
            longitude_deg: artifact.site.longitude_deg,
            sun_min_w_m2: regimes.sun_min_w_m2,
            clear_index_min: regimes.clear_index_min,
            controllers,
            last: None,
            last_used_own_set: false,
        }));
        Ok(pooled)
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Mode `ddrmpc-regime`: the regime of the last step, and whether that
    /// regime's own set decided it (false: the pooled set, the regime had
    /// too few samples). `None` in other modes and before the first step.
    pub fn last_regime(&self) -> Option<(SolarRegime, bool)> {
        let sw = self.regimes.as_deref()?;
        sw.last.map(|g| (g, sw.last_used_own_set))
    }

    /// Mode `ddrmpc-regime`: (variables, rows, nonzeros of A) of each
    /// regime's LP, the pooled one where a regime has no set of its own.
    pub fn regime_lp_dims(&self) -> Vec<(SolarRegime, (usize, usize, usize))> {
        let Some(sw) = self.regimes.as_deref() else {
            return Vec::new();
        };
        SolarRegime::ALL
            .iter()
            .zip(&sw.controllers)
            .map(|(&g, c)| (g, c.as_ref().map_or_else(|| self.lp_dims(), |c| c.lp_dims())))
            .collect()
    }

    pub fn horizon(&self) -> usize {
        self.h
    }

    /// (variables, rows, nonzeros of A) of the mode's LP.
    pub fn lp_dims(&self) -> (usize, usize, usize) {
        self.main.lp.dims()
    }

    /// [`Formulation::Generated`]: (slot LP solves, whether the full piece LP
    /// decided) of the last step; `None` for other formulations and modes.
    pub fn piece_generation(&self) -> Option<(usize, bool)> {
        if let Some(sw) = self.regimes.as_deref() {
            if let Some(c) = sw.last.and_then(|g| sw.controllers[g.index()].as_ref()) {
                return c.piece_generation();
            }
        }
        (!self.main.slots.is_empty()).then_some((self.main.slots.rounds, self.main.used_full))
    }

    /// Turn the per-hour slot reseed of piece generation off or on (on by
    /// default); for tests that exercise the other recovery paths.
    #[doc(hidden)]
    pub fn set_piece_reseed(&mut self, on: bool) {
        self.main.slots.reseed = on;
    }

    fn check_input(&self, input: &StepInput) -> Result<(), StepError> {
        let fields: [(&'static str, &[f64], usize); 4] = [
            ("x0_c", input.x0_c, self.n),
            ("forecast_ambient_c", input.forecast_ambient_c, self.h),
            ("forecast_solar_w_m2", input.forecast_solar_w_m2, self.h),
            ("floors_c", input.floors_c, self.h),
        ];
        for (field, values, expected) in fields {
            if values.len() != expected {
                return Err(StepError::InputLength {
                    field,
                    got: values.len(),
                    expected,
                });
            }
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(StepError::InputNotFinite { field, index });
            }
        }
        Ok(())
    }

    /// Solve one step. Never panics and always returns a decision:
    ///
    /// - solver succeeded: u₀ = h₀ clipped to [0, u_max], status `optimal`
    ///   (max slack ≤ [`SLACK_TOL_K`]) or `soft`;
    /// - solver failed (status other than Solved/AlmostSolved, non-finite
    ///   numbers, time limit) or invalid input: status `fallback` with the
    ///   safe rule of [`Controller::fallback`].
    pub fn step(&mut self, input: &StepInput) -> StepOutput {
        match self.try_step(input) {
            Ok(out) => out,
            Err(_) => self.invalid_input_output(input),
        }
    }

    /// Like [`step`](Self::step) but reports invalid input as an error.
    pub fn try_step(&mut self, input: &StepInput) -> Result<StepOutput, StepError> {
        self.check_input(input)?;
        if let Some(sw) = self.regimes.as_deref_mut() {
            let g = crate::solar::solar_regime(
                input.time_utc,
                input.forecast_solar_w_m2[0].max(0.0),
                sw.latitude_deg,
                sw.longitude_deg,
                sw.sun_min_w_m2,
                sw.clear_index_min,
            );
            sw.last = Some(g);
            sw.last_used_own_set = sw.controllers[g.index()].is_some();
            if let Some(c) = sw.controllers[g.index()].as_mut() {
                return c.try_step(input);
            }
        }
        let h = self.h;
        for (o, &v) in self.solar_w_m2.iter_mut().zip(input.forecast_solar_w_m2) {
            // Irradiance is never negative; a negative forecast is read as 0.
            *o = v.max(0.0);
        }
        self.horizon.free_air(
            input.x0_c,
            input.forecast_ambient_c,
            &self.solar_w_m2,
            &mut self.free_air_c,
        );
        let start = Instant::now();
        if let Some(cs) = self.clear_sky.as_mut() {
            cs.update(input.time_utc);
            cs.write_scale(&mut self.scale.s[h..]);
            self.main.set_solar_scale(&self.scale.s[h..]);
            self.worst.set_solar_gain(&cs.normaliser);
        }
        let res = self.main.solve(&self.free_air_c, input.floors_c, &self.solar_w_m2);
        let (policy, status, iterations, max_slack_k, objective) = if res.ok {
            let (policy, slack) = self.extract_policy(&self.main);
            let status = if slack <= SLACK_TOL_K {
                Status::Optimal
            } else {
                Status::Soft
            };
            (policy, status, res.iterations, slack, res.objective)
        } else {
            let (policy, extra_iterations) = self.fallback(input);
            (
                policy,
                Status::Fallback,
                res.iterations + extra_iterations,
                f64::NAN,
                f64::NAN,
            )
        };
        let solve_ms = start.elapsed().as_secs_f64() * 1e3;
        let predicted_air_c: Vec<f64> = (1..=h)
            .map(|k| {
                self.free_air_c[k - 1]
                    + (0..k)
                        .map(|j| self.horizon.gain(k, j) * policy.h_w[j] / 1e3)
                        .sum::<f64>()
            })
            .collect();
        if !self.worst_case_report {
            return Ok(StepOutput {
                heating_w: policy.h_w[0].clamp(0.0, self.u_max_w),
                status,
                worst_case_air_c: predicted_air_c.clone(),
                predicted_air_c,
                worst_case_ok: false,
                solve_ms,
                iterations,
                max_slack_k,
                objective_kwh: objective,
                policy,
            });
        }
        let (worst_case_air_c, worst_case_ok) = match self.worst.evaluate(
            input.x0_c,
            input.forecast_ambient_c,
            &self.solar_w_m2,
            &policy,
            false,
            &mut self.report,
        ) {
            Ok(()) => (self.report.air_min_c.clone(), true),
            Err(_) => (predicted_air_c.clone(), false),
        };
        Ok(StepOutput {
            heating_w: policy.h_w[0].clamp(0.0, self.u_max_w),
            status,
            predicted_air_c,
            worst_case_air_c,
            worst_case_ok,
            solve_ms,
            iterations,
            max_slack_k,
            objective_kwh: objective,
            policy,
        })
    }

    /// Policy in physical units (h [W], M [W per unit of w]) and the largest slack [K].
    fn extract_policy(&self, lp: &SolvedLp) -> (Policy, f64) {
        let (h, layout, x) = (self.h, lp.lp.layout, lp.x());
        let h_w: Vec<f64> = (0..h).map(|j| x[layout.h(j)] * 1e3).collect();
        let mut m = vec![vec![0.0; 2 * h]; h];
        for (j, row) in m.iter_mut().enumerate().skip(1) {
            for i in 0..j {
                for c in 0..2 {
                    if let Some(var) = layout.m(j, i, c) {
                        row[2 * i + c] = x[var] * 1e3 / self.scale.s[c * h + i];
                    }
                }
            }
        }
        let slack = (1..=h).map(|k| x[layout.s(k)].max(0.0)).fold(0.0, f64::max);
        (Policy { h_w, m }, slack)
    }

    /// The safe rule: full power over the whole plan if the air is below its
    /// next floor plus [`FALLBACK_MARGIN_K`]; else the CEMPC plan (robust
    /// modes); if that fails too (or in CEMPC mode), the constant power that
    /// brings the nominal air at t+1 to floor + margin, clipped to [0, u_max].
    /// Invalid input gets full power. Returns the plan (M = 0) and the
    /// iterations spent.
    pub fn fallback(&mut self, input: &StepInput) -> (Policy, u32) {
        let h = self.h;
        let zero_m = vec![vec![0.0; 2 * h]; h];
        if self.check_input(input).is_err() {
            return (
                Policy {
                    h_w: vec![self.u_max_w; h],
                    m: zero_m,
                },
                0,
            );
        }
        for (o, &v) in self.solar_w_m2.iter_mut().zip(input.forecast_solar_w_m2) {
            *o = v.max(0.0);
        }
        self.horizon.free_air(
            input.x0_c,
            input.forecast_ambient_c,
            &self.solar_w_m2,
            &mut self.free_air_c,
        );
        let air = input.x0_c.get(AIR).copied().unwrap_or(f64::NAN);
        let floor = input.floors_c.first().copied().unwrap_or(f64::NAN);
        if air.is_nan() || floor.is_nan() || air < floor + FALLBACK_MARGIN_K {
            return (
                Policy {
                    h_w: vec![self.u_max_w; h],
                    m: zero_m,
                },
                0,
            );
        }
        let mut iterations = 0;
        if let Some(cempc) = self.cempc.as_mut() {
            let res = cempc.solve(&self.free_air_c, input.floors_c, &self.solar_w_m2);
            iterations = res.iterations;
            if res.ok {
                let x = cempc.x();
                let h_w = (0..h).map(|j| x[cempc.lp.layout.h(j)] * 1e3).collect();
                return (Policy { h_w, m: zero_m }, iterations);
            }
        }
        let g = self.horizon.gain(1, 0);
        let need_kw = if g > 0.0 {
            (floor + FALLBACK_MARGIN_K - self.free_air_c[0]) / g
        } else {
            f64::INFINITY
        };
        let u_w = (need_kw * 1e3).clamp(0.0, self.u_max_w);
        let u_w = if u_w.is_finite() { u_w } else { self.u_max_w };
        (
            Policy {
                h_w: vec![u_w; h],
                m: zero_m,
            },
            iterations,
        )
    }

    /// Output for input the step cannot use: full power (the floor is the
    /// constraint that protects the crop), status `fallback`.
    fn invalid_input_output(&self, input: &StepInput) -> StepOutput {
        let h = self.h;
        let air = input
            .x0_c
            .get(AIR)
            .copied()
            .filter(|v| v.is_finite())
            .unwrap_or(f64::NAN);
        StepOutput {
            heating_w: self.u_max_w,
            status: Status::Fallback,
            predicted_air_c: vec![air; h],
            worst_case_air_c: vec![air; h],
            worst_case_ok: false,
            solve_ms: 0.0,
            iterations: 0,
            max_slack_k: f64::NAN,
            objective_kwh: f64::NAN,
            policy: Policy {
                h_w: vec![self.u_max_w; h],
                m: vec![vec![0.0; 2 * h]; h],
            },
        }
    }
}
