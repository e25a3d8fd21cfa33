//! Mode `ddrmpc-regime` (ARCHITECTURE §4.7): the regime of the decision
//! hour picks a lead-aware clear-sky controller fitted on that regime, or
//! the pooled one for a regime without a set of its own (the switch is
//! built by `build.rs`).

use super::controller::{Controller, RegimeSwitch};
use super::io::StepInput;
use crate::solar::SolarRegime;

impl RegimeSwitch {
    /// Record the regime of the decision hour; its own controller, if it has one.
    pub(super) fn choose(&mut self, input: &StepInput) -> Option<&mut Controller> {
        let g = crate::solar::solar_regime(
            input.time_utc,
            input.forecast_solar_w_m2[0].max(0.0),
            self.latitude_deg,
            self.longitude_deg,
            self.sun_min_w_m2,
            self.clear_index_min,
        );
        self.last = Some(g);
        self.last_used_own_set = self.controllers[g.index()].is_some();
        self.controllers[g.index()].as_mut()
    }
}

impl Controller {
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
}
