//! Which strategy a name means (ARCHITECTURE §8): the names of the reports
//! and of `--strategies`, parsed once into a type, so that the closed loop,
//! the default set and the artifacts a strategy needs are decided by
//! matching on it rather than on parts of its name.

use std::fmt;

use ddrmpc_online::step::Mode;

use super::climate_computer::{margin_name, LOOP_MARGINS_K};

/// The DDRMPC frontier (ARCHITECTURE §8): ε besides the artifact's own, and
/// the suffix of its name.
pub const FRONTIER_EPSILONS: [(f64, &str); 3] = [(0.10, "e10"), (0.20, "e20"), (0.30, "e30")];
/// RMPC budgets Ω (ARCHITECTURE §4.3).
pub const RMPC_OMEGAS: std::ops::RangeInclusive<u32> = 0..=6;

/// Which data-driven sets a DDRMPC strategy plans with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetFamily {
    /// The paper's joint sets (`DDRMPC`).
    Joint,
    /// Lead-aware prefixes (`DDRMPC_lead`, ARCHITECTURE §4.5).
    Lead,
    /// Lead-aware with clear-sky-unit solar sets (`DDRMPC_lcs`, §4.6).
    ClearSky,
    /// Context-conditioned solar sets (`DDRMPC_reg`, §4.7).
    Regime,
}

impl SetFamily {
    pub const ALL: [SetFamily; 4] = [
        SetFamily::Joint,
        SetFamily::Lead,
        SetFamily::ClearSky,
        SetFamily::Regime,
    ];

    fn prefix(self) -> &'static str {
        match self {
            SetFamily::Joint => "DDRMPC",
            SetFamily::Lead => "DDRMPC_lead",
            SetFamily::ClearSky => "DDRMPC_lcs",
            SetFamily::Regime => "DDRMPC_reg",
        }
    }

    /// The online controller's mode for these sets.
    pub fn mode(self) -> Mode {
        match self {
            SetFamily::Joint => Mode::Ddrmpc,
            SetFamily::Lead => Mode::DdrmpcLead,
            SetFamily::ClearSky => Mode::DdrmpcLeadCs,
            SetFamily::Regime => Mode::DdrmpcRegime,
        }
    }
}

/// Which point of a family's frontier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrontierPoint {
    /// The artifact's own θ (ε = 0.05, 45 calibration samples).
    Fitted,
    /// θ recomputed at this ε from the kept calibration scores.
    Epsilon(f64),
    /// The daily-calibration artifact.
    Wide,
}

/// A strategy of the closed-loop evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StrategyId {
    /// CEMPC with the observed weather as its forecast.
    Pb,
    /// The paper's rule-based controller.
    Rbc,
    Cempc,
    Rmpc {
        omega: u32,
    },
    Ddrmpc {
        family: SetFamily,
        point: FrontierPoint,
    },
    /// The climate computer's loop: `LOOP` (tuned margin, `None`) or
    /// `LOOP_m<margin>` (the sweep, margin in hundredths of a kelvin).
    Loop {
        margin_ck: Option<u32>,
    },
    /// Perfect information deciding inside the hour (`PB_sub`).
    PbSub,
    /// CEMPC deciding every 15 minutes on the hour's forecast (`CEMPC_15m`).
    CempcSub,
    /// An MPC supervising the climate computer's loop (`SUP_<plan>`, ARCHITECTURE
    /// §8.5): the plan's setpoint each decision, the loop at
    /// [`SUP_MARGIN_K`] or `SUP_<plan>_m<margin>`'s margin. A family over
    /// every MPC plan (like `RMPC_<Ω>`), named, not in [`StrategyId::all`].
    Supervised {
        plan: SupervisorPlan,
        margin_ck: Option<u32>,
    },
}

/// The supervised loop's margin above the floor when the name gives none
/// [K]: chosen on the validation seasons (ARCHITECTURE §8.5).
pub const SUP_MARGIN_K: f64 = 0.3;

/// Which MPC supervises the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SupervisorPlan {
    Cempc,
    /// CEMPC deciding every 15 minutes.
    Cempc15m,
    Rmpc {
        omega: u32,
    },
    Ddrmpc {
        family: SetFamily,
        point: FrontierPoint,
    },
}

impl SupervisorPlan {
    /// The plan as a strategy of its own (its name is the plan's part of `SUP_<plan>`).
    pub fn alone(self) -> StrategyId {
        match self {
            SupervisorPlan::Cempc => StrategyId::Cempc,
            SupervisorPlan::Cempc15m => StrategyId::CempcSub,
            SupervisorPlan::Rmpc { omega } => StrategyId::Rmpc { omega },
            SupervisorPlan::Ddrmpc { family, point } => StrategyId::Ddrmpc { family, point },
        }
    }

    fn of(id: StrategyId) -> Option<SupervisorPlan> {
        match id {
            StrategyId::Cempc => Some(SupervisorPlan::Cempc),
            StrategyId::CempcSub => Some(SupervisorPlan::Cempc15m),
            StrategyId::Rmpc { omega } => Some(SupervisorPlan::Rmpc { omega }),
            StrategyId::Ddrmpc { family, point } => Some(SupervisorPlan::Ddrmpc { family, point }),
            _ => None,
        }
    }
}

impl StrategyId {
    /// Every strategy, in report order.
    pub fn all() -> Vec<StrategyId> {
        let mut v = vec![StrategyId::Pb, StrategyId::Rbc, StrategyId::Cempc];
        v.extend(RMPC_OMEGAS.map(|omega| StrategyId::Rmpc { omega }));
        for family in SetFamily::ALL {
            v.push(StrategyId::Ddrmpc {
                family,
                point: FrontierPoint::Fitted,
            });
            v.extend(FRONTIER_EPSILONS.iter().map(|&(eps, _)| StrategyId::Ddrmpc {
                family,
                point: FrontierPoint::Epsilon(eps),
            }));
            v.push(StrategyId::Ddrmpc {
                family,
                point: FrontierPoint::Wide,
            });
        }
        v.push(StrategyId::PbSub);
        v.push(StrategyId::Loop { margin_ck: None });
        v.extend(LOOP_MARGINS_K.iter().map(|m| StrategyId::Loop {
            margin_ck: Some((m * 100.0).round() as u32),
        }));
        v.push(StrategyId::CempcSub);
        v
    }

    /// In the default set: the bounds and baselines, the RMPC sweep, the
    /// paper's DDRMPC, and the clear-sky and regime families whole.
    pub fn is_default(self) -> bool {
        match self {
            StrategyId::CempcSub | StrategyId::Supervised { .. } => false,
            StrategyId::Ddrmpc { family, point } => {
                matches!(family, SetFamily::ClearSky | SetFamily::Regime)
                    || (family == SetFamily::Joint && point == FrontierPoint::Fitted)
            }
            _ => true,
        }
    }

    /// Needs the daily-calibration artifact.
    pub fn needs_wide(self) -> bool {
        matches!(
            self,
            StrategyId::Ddrmpc {
                point: FrontierPoint::Wide,
                ..
            }
        )
    }

    /// Needs an artifact fitted with `--regimes`.
    pub fn needs_regimes(self) -> bool {
        matches!(
            self,
            StrategyId::Ddrmpc {
                family: SetFamily::Regime,
                ..
            }
        )
    }

    /// The name's parse, `None` for a name no strategy has. `RMPC_<Ω>`
    /// takes any whole Ω, not only the sweep's.
    pub fn parse(name: &str) -> Option<StrategyId> {
        if let Some(omega) = name.strip_prefix("RMPC_").and_then(|o| o.parse::<u32>().ok()) {
            return Some(StrategyId::Rmpc { omega });
        }
        if let Some(m) = name.strip_prefix("LOOP_m").and_then(|m| m.parse::<f64>().ok()) {
            let ck = (m * 100.0).round();
            if m.is_finite() && (0.0..=1000.0).contains(&ck) && margin_name(ck / 100.0) == name {
                return Some(StrategyId::Loop {
                    margin_ck: Some(ck as u32),
                });
            }
            return None;
        }
        if let Some(rest) = name.strip_prefix("SUP_") {
            let (plan, margin_ck) = match rest
                .rsplit_once("_m")
                .and_then(|(p, m)| Some((p, m.parse::<f64>().ok()?)))
            {
                Some((p, m)) => {
                    let ck = (m * 100.0).round();
                    if !(m.is_finite() && (0.0..=1000.0).contains(&ck) && format!("{p}_m{:.2}", ck / 100.0) == rest) {
                        return None;
                    }
                    (p, Some(ck as u32))
                }
                None => (rest, None),
            };
            let plan = SupervisorPlan::of(StrategyId::parse(plan)?)?;
            return Some(StrategyId::Supervised { plan, margin_ck });
        }
        StrategyId::all().into_iter().find(|s| s.to_string() == name)
    }
}

impl fmt::Display for StrategyId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StrategyId::Pb => f.write_str("PB"),
            StrategyId::Rbc => f.write_str("RBC"),
            StrategyId::Cempc => f.write_str("CEMPC"),
            StrategyId::Rmpc { omega } => write!(f, "RMPC_{omega}"),
            StrategyId::PbSub => f.write_str("PB_sub"),
            StrategyId::CempcSub => f.write_str("CEMPC_15m"),
            StrategyId::Loop { margin_ck: None } => f.write_str("LOOP"),
            StrategyId::Loop { margin_ck: Some(ck) } => f.write_str(&margin_name(f64::from(*ck) / 100.0)),
            StrategyId::Supervised { plan, margin_ck } => {
                write!(f, "SUP_{}", plan.alone())?;
                match margin_ck {
                    Some(ck) => write!(f, "_m{:.2}", f64::from(*ck) / 100.0),
                    None => Ok(()),
                }
            }
            StrategyId::Ddrmpc { family, point } => {
                f.write_str(family.prefix())?;
                match point {
                    FrontierPoint::Fitted => Ok(()),
                    FrontierPoint::Wide => f.write_str("_wide"),
                    FrontierPoint::Epsilon(eps) => {
                        let suffix = FRONTIER_EPSILONS.iter().find(|(e, _)| e == eps).map_or_else(
                            || format!("e{:02}", (eps * 100.0).round() as u32),
                            |(_, s)| s.to_string(),
                        );
                        write!(f, "_{suffix}")
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_keep_the_report_order() {
        let names: Vec<String> = StrategyId::all().iter().map(ToString::to_string).collect();
        assert_eq!(names.len(), 41);
        assert_eq!(names[40], "CEMPC_15m");
        assert_eq!(&names[30..33], ["PB_sub", "LOOP", "LOOP_m0.00"]);
        assert_eq!(names[39], "LOOP_m1.50");
        assert_eq!(
            StrategyId::parse("LOOP_m0.30"),
            Some(StrategyId::Loop { margin_ck: Some(30) })
        );
        assert_eq!(StrategyId::parse("LOOP_m0.3"), None, "one spelling per margin");
        assert_eq!(StrategyId::parse("LOOP_m-1.00"), None);
        assert_eq!(&names[..4], ["PB", "RBC", "CEMPC", "RMPC_0"]);
        assert_eq!(names[10], "DDRMPC");
        assert_eq!(
            &names[11..15],
            ["DDRMPC_e10", "DDRMPC_e20", "DDRMPC_e30", "DDRMPC_wide"]
        );
        assert_eq!(names[20], "DDRMPC_lcs");
        assert_eq!(names[29], "DDRMPC_reg_wide");
        for (id, name) in StrategyId::all().into_iter().zip(&names) {
            assert_eq!(StrategyId::parse(name), Some(id));
        }
        assert_eq!(StrategyId::parse("RMPC_9"), Some(StrategyId::Rmpc { omega: 9 }));
        assert_eq!(StrategyId::parse("RMPC_x"), None);
        assert_eq!(StrategyId::parse("DDRMPC_lcs_e15"), None);
        let default: Vec<String> = StrategyId::all()
            .into_iter()
            .filter(|s| s.is_default())
            .map(|s| s.to_string())
            .collect();
        assert_eq!(default.len(), 31);
        assert!(default.contains(&"DDRMPC".to_string()) && !default.contains(&"DDRMPC_e10".to_string()));
        assert!(StrategyId::parse("DDRMPC_lead_wide").unwrap().needs_wide());
        assert!(StrategyId::parse("DDRMPC_reg_e20").unwrap().needs_regimes());
        assert!(!StrategyId::parse("DDRMPC_lcs").unwrap().needs_regimes());
    }

    #[test]
    fn supervised_names_round_trip() {
        for name in [
            "SUP_CEMPC",
            "SUP_CEMPC_15m",
            "SUP_RMPC_3",
            "SUP_DDRMPC_lcs_e10",
            "SUP_CEMPC_15m_m0.30",
        ] {
            let id = StrategyId::parse(name).unwrap_or_else(|| panic!("{name} parses"));
            assert_eq!(id.to_string(), name);
        }
        assert_eq!(
            StrategyId::parse("SUP_RMPC_2_m0.10"),
            Some(StrategyId::Supervised {
                plan: SupervisorPlan::Rmpc { omega: 2 },
                margin_ck: Some(10)
            })
        );
        for bad in [
            "SUP_PB",
            "SUP_LOOP",
            "SUP_RMPC_2_m0.1",
            "SUP_",
            "SUP_SUP_CEMPC",
            "SUP_CEMPC_m-1.00",
        ] {
            assert_eq!(StrategyId::parse(bad), None, "{bad}");
        }
    }
}
