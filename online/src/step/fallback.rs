//! The safe rule (ARCHITECTURE §5.7): what the controller decides when the
//! LP fails or the input cannot be used.

use super::controller::Controller;
use super::io::{Status, StepInput, StepOutput, FALLBACK_MARGIN_K};
use crate::model::AIR;
use crate::policy::Policy;

impl Controller {
    /// The safe rule: full power over the whole plan if the air is below its
    /// next floor plus [`FALLBACK_MARGIN_K`]; else the CEMPC plan (robust
    /// modes); if that fails too (or in CEMPC mode), the constant power that
    /// brings the nominal air at t+1 to floor + margin, clipped to [0, u_max].
    /// Invalid input gets full power. Returns the plan (M = 0) and the
    /// iterations spent.
    pub fn fallback(&mut self, input: &StepInput) -> (Policy, u32) {
        let h = self.h;
        if self.check_input(input).is_err() {
            return (Policy::constant(self.u_max_w, h), 0);
        }
        self.nominal(input);
        let air = input.x0_c.get(AIR).copied().unwrap_or(f64::NAN);
        let floor = self.floors_c.first().copied().unwrap_or(f64::NAN);
        if air.is_nan() || floor.is_nan() || air < floor + FALLBACK_MARGIN_K {
            return (Policy::constant(self.u_max_w, h), 0);
        }
        let mut iterations = 0;
        if let Some(cempc) = self.cempc.as_mut() {
            let res = cempc.solve(&self.free_air_c, &self.floors_c, &self.solar_w_m2);
            iterations = res.iterations;
            if res.ok {
                return (Policy::open_loop(cempc.h_w(h)), iterations);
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
        (Policy::constant(u_w, h), iterations)
    }

    /// Output for input the step cannot use: full power (the floor is the
    /// constraint that protects the crop), status `fallback`.
    pub(super) fn invalid_input_output(&self, input: &StepInput) -> StepOutput {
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
            policy: Policy::constant(self.u_max_w, h),
        }
    }
}
