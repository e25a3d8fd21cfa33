//! The mode's uncertainty sets as the MPC LP takes them (ARCHITECTURE §4,
//! §5.2–§5.3): SVC polytopes, lead-aware prefixes, or the budget set.

use super::io::{artifact_error, StepError};
use crate::artifact::Artifact;
use crate::lp::LpSet;
use crate::mode::Mode;
use crate::sets::{BudgetSet, SetError, SvcPolytope, WScale};

/// The mode's uncertainty sets in the LP's scaled units.
pub(super) struct RobustSets {
    /// `ddrmpc`: D_amb × D_sol.
    svc: Option<(SvcPolytope, SvcPolytope)>,
    /// `rmpc`: W_Ω.
    budget: Option<BudgetSet>,
    /// `ddrmpc-lead`, `ddrmpc-lead-cs`: the sets of the first k leads,
    /// k = 1..H (ambient, solar).
    lead: (Vec<SvcPolytope>, Vec<SvcPolytope>),
}

impl RobustSets {
    pub(super) fn new(
        artifact: &Artifact,
        mode: Mode,
        scale: &WScale,
        sigma_ok: bool,
    ) -> Result<RobustSets, StepError> {
        let h = artifact.horizon;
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
                    Some(BudgetSet::new(&artifact.rmpc_sigma, scale, omega).map_err(set_error)?),
                )
            }
            // `ddrmpc-regime` is built by `with_regimes` from lead-cs controllers.
            Mode::Cempc | Mode::DdrmpcRegime => (None, None),
        };
        Ok(RobustSets { svc, budget, lead })
    }

    pub(super) fn lp_set(&self, mode: Mode) -> LpSet<'_> {
        match (&self.svc, &self.budget) {
            (Some((a, s)), _) => LpSet::Svc { ambient: a, solar: s },
            (_, Some(b)) => LpSet::Budget(b),
            _ if matches!(mode, Mode::DdrmpcLead | Mode::DdrmpcLeadCs) => LpSet::SvcLead {
                ambient: &self.lead.0,
                solar: &self.lead.1,
            },
            _ => LpSet::Nominal,
        }
    }
}
