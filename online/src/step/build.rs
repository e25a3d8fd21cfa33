//! Building a controller from a [`ValidArtifact`] (every check of the
//! artifact is [`crate::encoding::validate`]'s): the mode's sets in LP form
//! (`robust_sets.rs`), the MPC LP (with its all-pieces twin and the CEMPC LP
//! of the fallback) and the independent worst case, all once per
//! controller; for `ddrmpc-regime`, one lead-cs controller per regime.

use super::clear_sky::clear_sky_scale;
use super::controller::{Controller, RegimeSwitch};
use super::io::NodeLimit;
use super::io::{artifact_error, ControllerOptions, StepError};
use super::robust_sets::RobustSets;
use super::solve::SolvedLp;
use crate::artifact::{Artifact, ValidArtifact};
use crate::lp::horizon::Horizon;
use crate::lp::{Formulation, LpSet, LpSpec, MpcLp};
use crate::mode::Mode;
use crate::sets::WScale;
use crate::worst_case::{Method, OracleSet, WorstCase, WorstCaseReport};

impl Controller {
    /// The controller of `mode` for a validated artifact. The artifact's
    /// state limit holds in every plan unless `options.node_limit` gives
    /// another (ARCHITECTURE §5.1).
    pub fn new(artifact: &ValidArtifact, mode: Mode, options: ControllerOptions) -> Result<Controller, StepError> {
        Controller::with_formulation(artifact, mode, options, Formulation::Generated)
    }

    /// Like [`Controller::new`] with a chosen SVC formulation (the plain one is the reference).
    pub fn with_formulation(
        artifact: &ValidArtifact,
        mode: Mode,
        options: ControllerOptions,
        formulation: Formulation,
    ) -> Result<Controller, StepError> {
        let options = ControllerOptions {
            node_limit: options
                .node_limit
                .or_else(|| artifact.node_limit().map(|(node, max_c)| NodeLimit { node, max_c })),
            ..options
        };
        Controller::build(artifact, mode, options, formulation)
    }

    /// [`Controller::with_formulation`] on an artifact that is valid (or
    /// derived from a valid one by swapping in one of its own sets), with
    /// the options' limit as the only one.
    fn build(
        artifact: &Artifact,
        mode: Mode,
        options: ControllerOptions,
        formulation: Formulation,
    ) -> Result<Controller, StepError> {
        if mode == Mode::DdrmpcRegime {
            return Controller::with_regimes(artifact, options, formulation);
        }
        if let Mode::Rmpc { omega } = mode {
            if !(omega.is_finite() && omega >= 0.0) {
                return Err(StepError::BadOmega(omega));
            }
        }
        let h = artifact.horizon;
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
        let clear_sky = clear_sky_scale(artifact, mode, &mut scale)?;
        let horizon = match options.node_limit {
            Some(l) if l.node < artifact.model.n_states() && l.max_c.is_finite() => {
                Horizon::with_limit(&artifact.model, h, artifact.site.ground_c, l.node)
            }
            Some(l) => {
                return Err(artifact_error(
                    "node_limit",
                    format!(
                        "state {} with limit {} °C is not a state of the model or not finite",
                        l.node, l.max_c
                    ),
                ))
            }
            None => Horizon::new(&artifact.model, h, artifact.site.ground_c),
        };
        let sets = RobustSets::new(artifact, mode, &scale, sigma_ok)?;
        let spec = LpSpec {
            horizon: &horizon,
            u_max_kw: artifact.u_max_w / 1e3,
            dt_h: artifact.model.dt_s / 3600.0,
            penalty_kwh_per_k: artifact.cost.penalty_kwh_per_k,
            set: sets.lp_set(mode),
            physical_bounds: options.physical_bounds,
            scale: &scale,
            formulation,
            solar_scale_per_step: clear_sky.is_some(),
            limit_max_c: options.node_limit.map(|l| l.max_c),
        };
        let (main, cempc) = build_lps(&spec, mode)?;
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
            floor_raise_k: match (&artifact.model_residual, mode) {
                (Some(r), m) if m != Mode::Cempc => r.floor_raise_k.clone(),
                _ => Vec::new(),
            },
            floors_c: Vec::with_capacity(h),
            report: WorstCaseReport {
                air_min_c: vec![0.0; h],
                u_min_w: vec![0.0; h],
                u_max_w: vec![0.0; h],
            },
        })
    }

    /// Mode `ddrmpc-regime`: the pooled clear-sky controller, which holds
    /// one controller per regime that has a set of its own.
    pub(super) fn with_regimes(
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
        // One entry per regime, in order: `validate` checked it.
        let mut pooled = Controller::build(artifact, Mode::DdrmpcLeadCs, options, formulation)?;
        let mut controllers = Vec::with_capacity(regimes.regimes.len());
        for (i, g) in regimes.regimes.iter().enumerate() {
            controllers.push(match &g.set {
                Some(cs) => {
                    let mut own = artifact.clone();
                    own.sets.solar_clear_sky = Some(cs.clone());
                    own.sets.solar_regimes = None;
                    let c = Controller::build(&own, Mode::DdrmpcLeadCs, options, formulation).map_err(|e| match e {
                        StepError::Artifact { field, reason } => StepError::Artifact {
                            field: field.replacen(
                                "sets.solar_clear_sky",
                                &format!("sets.solar_regimes.regimes[{i}].set"),
                                1,
                            ),
                            reason,
                        },
                        other => other,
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
}

/// The mode's LP (with every piece beside it for piece generation) and,
/// for a robust mode, the CEMPC LP of its fallback.
fn build_lps(spec: &LpSpec, mode: Mode) -> Result<(SolvedLp, Option<SolvedLp>), StepError> {
    let mut main = SolvedLp::new("MPC", MpcLp::build(spec))?;
    if !main.slots.is_empty() {
        let full = MpcLp::build(&LpSpec {
            formulation: Formulation::Knapsack,
            ..*spec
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
                ..*spec
            }),
        )?),
    };
    Ok((main, cempc))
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
