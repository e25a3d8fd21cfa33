//! The set a worst case is taken over ([`OracleSet`]) and the evaluator of
//! each of its blocks, by [`Method`]: the primal LP, the knapsack dual, the
//! closed forms.

use super::budget::{budget_lp, budget_support_greedy};
use super::error::WorstCaseError;
use super::knapsack::KnapsackSupport;
use super::primal::{svc_lp, SupportLp};
use super::separable::SeparableSupport;
use crate::artifact::SvcSet;
use crate::sets::SvcPolytope;

/// The set a worst case is taken over, in physical units.
#[derive(Debug, Clone, Copy)]
pub enum OracleSet<'a> {
    Nominal,
    Svc {
        ambient: &'a SvcSet,
        solar: &'a SvcSet,
    },
    /// Lead-aware: a quantity that depends on the first k leads is minimised
    /// over the sets of the first k leads (`SvcSet::prefixes`).
    SvcLead {
        ambient: &'a SvcSet,
        solar: &'a SvcSet,
    },
    /// σ has length 2H (ambient leads, then solar leads).
    Budget {
        sigma: &'a [f64],
        omega: f64,
    },
}

/// How [`WorstCase`](super::evaluator::WorstCase) takes the SVC minima.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Primal LP over the lifted polytope.
    Primal,
    /// Knapsack dual with piece generation; primal LP when generation is incomplete.
    Knapsack,
}

pub(super) enum SvcOracle {
    Primal(Box<SupportLp>),
    Knapsack(Box<KnapsackSupport>),
    /// [`Method::Knapsack`] for a set without the physical bound.
    Separable(Box<SeparableSupport>),
}

impl SvcOracle {
    fn new(what: &'static str, set: &SvcSet, bound: bool, method: Method) -> Result<SvcOracle, WorstCaseError> {
        Ok(match method {
            Method::Primal => SvcOracle::Primal(Box::new(svc_lp(what, set, bound)?)),
            Method::Knapsack if !bound => {
                let d = set.dim();
                let poly = SvcPolytope::new(what, set, &vec![1.0; d]).map_err(|e| WorstCaseError::Build {
                    what,
                    reason: e.to_string(),
                })?;
                match SeparableSupport::new(&poly) {
                    Some(s) => SvcOracle::Separable(Box::new(s)),
                    None => SvcOracle::Knapsack(Box::new(KnapsackSupport::new(what, set, bound)?)),
                }
            }
            Method::Knapsack => SvcOracle::Knapsack(Box::new(KnapsackSupport::new(what, set, bound)?)),
        })
    }

    fn set_bound(&mut self, solar_w_m2: &[f64]) -> Result<(), WorstCaseError> {
        match self {
            SvcOracle::Primal(lp) => lp.set_bound(solar_w_m2),
            SvcOracle::Knapsack(k) => k.set_bound(solar_w_m2),
            SvcOracle::Separable(_) => Ok(()),
        }
    }

    fn min(&mut self, c: &[f64]) -> Result<f64, WorstCaseError> {
        match self {
            SvcOracle::Primal(lp) => lp.min(c),
            SvcOracle::Knapsack(k) => k.min(c),
            // min cᵀw = −max (−c)ᵀw.
            SvcOracle::Separable(sep) => Ok(-sep.support(c, -1.0)),
        }
    }
}

/// A built [`OracleSet`].
pub(super) enum Oracle {
    Nominal,
    Svc {
        ambient: Box<SvcOracle>,
        solar: Box<SvcOracle>,
    },
    /// Entry k−1: the sets of the first k leads.
    SvcLead {
        ambient: Vec<SvcOracle>,
        solar: Vec<SvcOracle>,
    },
    Budget(Box<SupportLp>),
    /// The budget set by the greedy knapsack of [`budget_support_greedy`].
    BudgetGreedy {
        sigma: Vec<f64>,
        omega: f64,
        bound: bool,
        /// −(lower bound) of each coordinate (∞ where unbounded).
        room: Vec<f64>,
        buf: Vec<(f64, f64)>,
    },
}

impl Oracle {
    pub(super) fn new(
        set: OracleSet,
        horizon: usize,
        physical_bounds: bool,
        method: Method,
    ) -> Result<Oracle, WorstCaseError> {
        Ok(match set {
            OracleSet::Nominal => Oracle::Nominal,
            OracleSet::Svc { ambient, solar } => Oracle::Svc {
                ambient: Box::new(SvcOracle::new("ambient set", ambient, false, method)?),
                solar: Box::new(SvcOracle::new("solar set", solar, physical_bounds, method)?),
            },
            OracleSet::SvcLead { ambient, solar } => {
                let build = |what: &'static str, set: &SvcSet, bound: bool| -> Result<Vec<SvcOracle>, WorstCaseError> {
                    if set.prefixes.len() != horizon {
                        return Err(WorstCaseError::Build {
                            what,
                            reason: format!(
                                "has {} lead-aware prefixes, expected horizon = {horizon}",
                                set.prefixes.len()
                            ),
                        });
                    }
                    (1..=horizon)
                        .map(|k| SvcOracle::new(what, &set.prefix_set(k), bound, method))
                        .collect()
                };
                Oracle::SvcLead {
                    ambient: build("ambient lead-aware sets", ambient, false)?,
                    solar: build("solar lead-aware sets", solar, physical_bounds)?,
                }
            }
            OracleSet::Budget { sigma, omega } if method == Method::Knapsack => Oracle::BudgetGreedy {
                sigma: sigma.to_vec(),
                omega,
                bound: physical_bounds,
                room: vec![f64::INFINITY; sigma.len()],
                buf: Vec::with_capacity(sigma.len()),
            },
            OracleSet::Budget { sigma, omega } => Oracle::Budget(Box::new(budget_lp(sigma, omega, physical_bounds)?)),
        })
    }

    /// The physical bound −w_sol ≤ v̂ in the set's units (`bound_r`, H entries).
    pub(super) fn set_bound(&mut self, bound_r: &[f64], h: usize) -> Result<(), WorstCaseError> {
        match self {
            Oracle::Nominal => {}
            Oracle::Svc { solar, .. } => solar.set_bound(bound_r)?,
            Oracle::SvcLead { solar, .. } => {
                for (k, o) in solar.iter_mut().enumerate() {
                    o.set_bound(&bound_r[..=k])?;
                }
            }
            Oracle::Budget(lp) => lp.set_bound(bound_r)?,
            Oracle::BudgetGreedy { bound, room, .. } => {
                if *bound {
                    for (r, s) in room[h..].iter_mut().zip(bound_r) {
                        *r = s.max(0.0);
                    }
                }
            }
        }
        Ok(())
    }

    /// min over the set of cᵀw (`coef` of length 2H: ambient, then solar)
    /// for a quantity that depends on the first `leads` leads only.
    pub(super) fn min(&mut self, coef: &[f64], h: usize, leads: usize) -> Result<f64, WorstCaseError> {
        Ok(match self {
            Oracle::Nominal => 0.0,
            Oracle::Svc { ambient, solar } => ambient.min(&coef[..h])? + solar.min(&coef[h..])?,
            Oracle::SvcLead { .. } if leads == 0 => 0.0,
            Oracle::SvcLead { ambient, solar } => {
                ambient[leads - 1].min(&coef[..leads])? + solar[leads - 1].min(&coef[h..h + leads])?
            }
            Oracle::Budget(lp) => lp.min(coef)?,
            Oracle::BudgetGreedy {
                sigma,
                omega,
                room,
                buf,
                ..
            } => budget_support_greedy(sigma, *omega, coef, room, buf),
        })
    }
}
