//! One hour: solve the mode's LP with the hour's data, read the plan off,
//! fall back if the solve failed, and check the plan's worst case.

use std::time::Instant;

use super::controller::Controller;
use super::io::{Status, StepError, StepInput, StepOutput, SLACK_TOL_K};
use crate::policy::Policy;

impl Controller {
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
        if let Some(c) = self.regimes.as_deref_mut().and_then(|sw| sw.choose(input)) {
            return c.try_step(input);
        }
        let h = self.h;
        self.nominal(input);
        let start = Instant::now();
        if let Some(cs) = self.clear_sky.as_mut() {
            cs.update(input.time_utc);
            cs.write_scale(&mut self.scale.s[h..]);
            self.main.set_solar_scale(&self.scale.s[h..]);
            self.worst.set_solar_gain(&cs.normaliser);
        }
        let res = self.main.solve(&self.free_air_c, &self.floors_c, &self.solar_w_m2);
        let (policy, status, iterations, max_slack_k, objective) = if res.ok {
            let (policy, slack) = self.main.policy(h, &self.scale);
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
        let (worst_case_air_c, worst_case_ok) = self.worst_case_air(input, &policy, &predicted_air_c);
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

    /// `worst_case_air_c` and `worst_case_ok` of the plan: the independent
    /// worst case, or (report off, or its LP failed) the predicted air.
    fn worst_case_air(&mut self, input: &StepInput, policy: &Policy, predicted_air_c: &[f64]) -> (Vec<f64>, bool) {
        if !self.worst_case_report {
            return (predicted_air_c.to_vec(), false);
        }
        match self.worst.evaluate(
            input.x0_c,
            input.forecast_ambient_c,
            &self.solar_w_m2,
            policy,
            false,
            &mut self.report,
        ) {
            Ok(()) => (self.report.air_min_c.clone(), true),
            Err(_) => (predicted_air_c.to_vec(), false),
        }
    }
}
