//! The controller's modes and their names (ARCHITECTURE §5, §7): [`Mode`]
//! and the one table that spells each mode's protocol name.

use std::fmt;

/// Which uncertainty the step guards against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Data-driven sets D_amb × D_sol (SVC-WGIK), ARCHITECTURE §4.1.
    Ddrmpc,
    /// Lead-aware data-driven sets: a row that depends on the first k leads
    /// is robust over the calibrated sets of the first k leads
    /// (`SvcSet::prefixes`) instead of the projection of the joint set.
    DdrmpcLead,
    /// Lead-aware sets with the solar sets in clear-sky units
    /// (`Sets::solar_clear_sky`): the solar error a row faces scales with
    /// the clear-sky irradiance of each lead's hour (nearly nothing at night).
    DdrmpcLeadCs,
    /// Context-conditioned (Mondrian) clear-sky-unit solar sets
    /// (`Sets::solar_regimes`): each hour the regime of the decision hour
    /// ([`crate::solar::solar_regime`]) picks the lead-aware clear-sky set
    /// fitted and calibrated on that regime; a regime without a set of its
    /// own uses the pooled clear-sky set of `ddrmpc-lead-cs`.
    DdrmpcRegime,
    /// Certainty equivalence: w ≡ 0.
    Cempc,
    /// Budget set W_Ω = {Σ_m |w_m|/σ_m ≤ Ω}, ARCHITECTURE §4.3.
    Rmpc { omega: f64 },
}

/// Every mode with its protocol name, in the order the protocol lists them.
/// The Ω of `rmpc` is a request field of its own; 0 stands in for it here.
const TABLE: [(&str, Mode); 6] = [
    ("ddrmpc", Mode::Ddrmpc),
    ("ddrmpc-lead", Mode::DdrmpcLead),
    ("ddrmpc-lead-cs", Mode::DdrmpcLeadCs),
    ("ddrmpc-regime", Mode::DdrmpcRegime),
    ("cempc", Mode::Cempc),
    ("rmpc", Mode::Rmpc { omega: 0.0 }),
];

impl Mode {
    /// The mode's row in [`TABLE`].
    fn row(&self) -> usize {
        match self {
            Mode::Ddrmpc => 0,
            Mode::DdrmpcLead => 1,
            Mode::DdrmpcLeadCs => 2,
            Mode::DdrmpcRegime => 3,
            Mode::Cempc => 4,
            Mode::Rmpc { .. } => 5,
        }
    }

    /// The mode's protocol name (`"rmpc"` whatever Ω).
    pub fn name(&self) -> &'static str {
        TABLE[self.row()].0
    }

    /// Every protocol name, in the protocol's order.
    pub fn names() -> impl Iterator<Item = &'static str> {
        TABLE.iter().map(|(name, _)| *name)
    }

    /// The mode called `name`; `rmpc` gets the budget `omega`, which the
    /// other modes have no use for.
    pub fn from_name(name: &str, omega: f64) -> Option<Mode> {
        TABLE.iter().find(|(n, _)| *n == name).map(|(_, mode)| match mode {
            Mode::Rmpc { .. } => Mode::Rmpc { omega },
            other => *other,
        })
    }
}

/// The protocol name, with Ω for RMPC: `rmpc (omega 6)`.
impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Mode::Rmpc { omega } => write!(f, "{} (omega {omega})", self.name()),
            _ => f.write_str(self.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_row_is_its_modes_row_and_names_round_trip() {
        for (i, (name, mode)) in TABLE.iter().enumerate() {
            assert_eq!(mode.row(), i, "{name}");
            assert_eq!(mode.name(), *name);
            let back = Mode::from_name(name, 2.5).expect("a table name");
            assert_eq!(back.name(), *name);
        }
        assert_eq!(Mode::from_name("rmpc", 2.5), Some(Mode::Rmpc { omega: 2.5 }));
        assert_eq!(Mode::from_name("RMPC", 2.5), None);
        assert_eq!(Mode::Rmpc { omega: 6.0 }.to_string(), "rmpc (omega 6)");
        assert_eq!(Mode::DdrmpcLeadCs.to_string(), "ddrmpc-lead-cs");
    }
}
