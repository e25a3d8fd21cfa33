//! The setpoint a climate computer's loop tracks when the controller
//! supervises it (ARCHITECTURE §7, §8.5): the plan's nominal temperature of
//! one node at the end of the coming step,
//!
//!   x₁ = A x₀ + B_u u₀ + B_v v̂₀,
//!
//! with u₀ the step's heating power and v̂₀ the lead-0 forecast (irradiance
//! clipped at 0, as the plan reads it). For a pipe-heated greenhouse the
//! node is the pipe water: the climate computer's boiler loop holds the
//! water at least there, so the heat the plan commits ahead of the weather
//! is in the rail when the weather comes, and its own air loop adds heat
//! when the air falls below the floor plus its margin.

use crate::model::{DiscreteModel, V_AMBIENT, V_GROUND, V_SOLAR};
use crate::step::StepOutput;

/// κ of [`risk_margin_k`]: chosen on the validation seasons (ARCHITECTURE §8.5).
pub const RISK_GAIN: f64 = 0.1;

/// The margin a supervised loop adds to its own for the coming step [K]:
/// `gain` times how far the plan's worst case over the calibrated set falls
/// below its nominal air at the step's end (0 for CEMPC, whose set is {0},
/// and when the worst case could not be computed). Where the set says the
/// weather of the coming hour is uncertain (a sunny day, a front) the loop
/// keeps more in hand; on a still night, almost nothing.
pub fn risk_margin_k(out: &StepOutput, gain: f64) -> f64 {
    match (out.predicted_air_c.first(), out.worst_case_air_c.first()) {
        (Some(p), Some(w)) if out.worst_case_ok && (p - w).is_finite() => gain * (p - w).max(0.0),
        _ => 0.0,
    }
}

/// The nominal temperature of `node` at the end of the step [°C].
pub fn planned_node_c(
    model: &DiscreteModel,
    x0_c: &[f64],
    heating_w: f64,
    (ambient_c, solar_w_m2, ground_c): (f64, f64, f64),
    node: usize,
) -> f64 {
    let mut v = [0.0; 3];
    v[V_SOLAR] = solar_w_m2.max(0.0);
    v[V_AMBIENT] = ambient_c;
    v[V_GROUND] = ground_c;
    model.step(x0_c, heating_w, &v)[node]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_of_a_two_node_model_by_hand() {
        let model = DiscreteModel {
            states: vec!["air".into(), "pipe".into()],
            disturbances: vec!["solar".into(), "ambient".into(), "ground".into()],
            dt_s: 3600.0,
            a: vec![vec![0.5, 0.2], vec![0.1, 0.6]],
            b_u: vec![0.0, 1e-4],
            b_v: vec![vec![0.01, 0.3, 0.0], vec![0.0, 0.0, 0.3]],
            b_w: vec![vec![0.3, 0.01], vec![0.0, 0.0]],
        };
        // pipe: 0.1·20 + 0.6·50 + 1e-4·1e5 + 0.3·10 = 2 + 30 + 10 + 3 = 45.
        let x0 = [20.0, 50.0];
        assert!((planned_node_c(&model, &x0, 1e5, (-5.0, 300.0, 10.0), 1) - 45.0).abs() < 1e-12);
        // air: 0.5·20 + 0.2·50 + 0.01·0 (negative irradiance read as 0) + 0.3·(−5) = 18.5.
        assert!((planned_node_c(&model, &x0, 1e5, (-5.0, -40.0, 10.0), 0) - 18.5).abs() < 1e-12);
    }
}
