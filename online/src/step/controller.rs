//! The controller's state: its LPs, worst case and buffers, what it tells
//! about itself, and the hour's input checked and made nominal.

use super::clear_sky::ClearSkyScale;
use super::io::{StepError, StepInput};
use super::solve::SolvedLp;
use crate::lp::horizon::Horizon;
use crate::mode::Mode;
use crate::sets::WScale;
use crate::solar::SolarRegime;
use crate::worst_case::{WorstCase, WorstCaseReport};

/// A frozen controller: one artifact, one mode, LPs built once.
pub struct Controller {
    pub(super) mode: Mode,
    pub(super) h: usize,
    pub(super) n: usize,
    pub(super) u_max_w: f64,
    pub(super) horizon: Horizon,
    pub(super) scale: WScale,
    /// Mode `ddrmpc-lead-cs`: what turns the decision hour into this step's
    /// solar scale.
    pub(super) clear_sky: Option<ClearSkyScale>,
    /// Mode `ddrmpc-regime`: the per-regime controllers.
    pub(super) regimes: Option<Box<RegimeSwitch>>,
    pub(super) main: SolvedLp,
    /// The CEMPC LP the fallback of a robust mode uses.
    pub(super) cempc: Option<SolvedLp>,
    pub(super) worst: WorstCase,
    pub(super) worst_case_report: bool,
    /// The hour's air without heating for w = 0 ([`Controller::nominal`]).
    pub(super) free_air_c: Vec<f64>,
    /// The hour's solar forecast, clipped at 0.
    pub(super) solar_w_m2: Vec<f64>,
    /// δ_k of the artifact's model residual (robust modes; empty: none).
    pub(super) floor_raise_k: Vec<f64>,
    /// The hour's floors the plan must keep: the request's, raised by δ_k.
    pub(super) floors_c: Vec<f64>,
    pub(super) report: WorstCaseReport,
}

impl Controller {
    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn horizon(&self) -> usize {
        self.h
    }

    /// (variables, rows, nonzeros of A) of the mode's LP.
    pub fn lp_dims(&self) -> (usize, usize, usize) {
        self.main.lp.dims()
    }

    /// [`Formulation::Generated`](crate::lp::Formulation::Generated): (slot
    /// LP solves, whether the full piece LP decided) of the last step; `None`
    /// for other formulations and modes.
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

    pub(super) fn check_input(&self, input: &StepInput) -> Result<(), StepError> {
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

    /// δ_k by which this controller raises the floor of lead k (the
    /// artifact's model residual, robust modes only; empty: none).
    pub fn floor_raise_k(&self) -> &[f64] {
        &self.floor_raise_k
    }

    /// The hour's nominal data: the solar forecast into `solar_w_m2`
    /// (irradiance is never negative; a negative forecast is read as 0),
    /// the air without heating for w = 0 into `free_air_c`, and the floors
    /// raised by the model residual into `floors_c`.
    pub(super) fn nominal(&mut self, input: &StepInput) {
        for (o, &v) in self.solar_w_m2.iter_mut().zip(input.forecast_solar_w_m2) {
            *o = v.max(0.0);
        }
        self.floors_c.clear();
        self.floors_c.extend_from_slice(input.floors_c);
        for (f, d) in self.floors_c.iter_mut().zip(&self.floor_raise_k) {
            *f += d;
        }
        self.horizon.free_air(
            input.x0_c,
            input.forecast_ambient_c,
            &self.solar_w_m2,
            &mut self.free_air_c,
        );
        if let Some(l) = &self.horizon.limit {
            self.main.set_limit_free(&l.free_c);
            if let Some(c) = self.cempc.as_mut() {
                c.set_limit_free(&l.free_c);
            }
        }
    }
}

/// Mode `ddrmpc-regime`: the regime rule and one controller per regime
/// that has a set of its own (`None`: the pooled clear-sky controller that
/// holds this switch decides).
pub(super) struct RegimeSwitch {
    pub(super) latitude_deg: f64,
    pub(super) longitude_deg: f64,
    pub(super) sun_min_w_m2: f64,
    pub(super) clear_index_min: f64,
    pub(super) controllers: Vec<Option<Controller>>,
    pub(super) last: Option<SolarRegime>,
    pub(super) last_used_own_set: bool,
}
