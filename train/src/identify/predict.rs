//! H-step predictions of the air temperature along a log, with the
//! unmeasured nodes estimated by the controller's own steady-state Kalman
//! predictor (`kalman.rs`, the one the online estimator runs).
//!
//! Along the log the predictor runs
//! x̂_{t+1|t} = A x̂_{t|t−1} + B_u u_t + B_v v_t + L (y_t − x̂_air),
//! with v_t the logged weather of hour t and the spec's ground temperature. The window at decision hour t predicts
//! ŷ_{t+k|t}, k = 1..H, from x̂_{t+1|t} by the model alone, with the logged
//! heating and weather of t..t+H−1 (what the controller's plan sees, with
//! the forecast replaced by the measured weather). The error of lead k is
//! e_k(t) = y_{t+k} − ŷ_{t+k|t}; e_1 is the predictor's innovation.
//!
//! Segments. An hour without heating or weather cannot be stepped over: the
//! filter stops there and starts again at the next hour with an air
//! measurement, every other node at its quasi-steady value for that air
//! temperature, ambient and ground, no sun (K_oo x_o = −(K_oa y + E_o v)).
//! The first `burn_in_h` hours of every segment are no window's decision
//! hour (the floor node's estimate is still settling). An hour without an
//! air measurement is predicted without a correction.
//!
//! Vents. Above `max_air_c` the greenhouse vents, which the RC model does not
//! know: a window whose decision hour or any target hour has air at or above
//! it has no error at those leads (and none after them). Along the log, an
//! hour measured at or above it sets the estimate's air node to the
//! measurement without correcting the other nodes (the vents removed heat
//! from the air only), so that the unmeasured floor is not dragged down by
//! the heat the model does not know left.

use ddrmpc_online::model::{AIR, V_AMBIENT, V_GROUND, V_SOLAR};

use super::log::GreenhouseLog;
use crate::discretize::GreenhouseModel;
use crate::rc::{IN_AMBIENT, IN_GROUND, IN_SOLAR};

/// How windows are cut from a log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowRules {
    /// H [h].
    pub horizon: usize,
    /// Hours at the start of each segment that are no decision hour.
    pub burn_in_h: usize,
    /// Air at or above this is a vented hour [°C].
    pub max_air_c: f64,
    /// Ground temperature [°C] (the spec's).
    pub ground_c: f64,
}

/// The errors of one window; `None`: no measurement, or vented.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    /// Index of the decision hour t in the log.
    pub start: usize,
    /// e_k(t), k = 1..H.
    pub errors: Vec<Option<f64>>,
    /// Predicted air ŷ_{t+k|t}.
    pub predicted_c: Vec<f64>,
}

/// Windows of a log: which decision hours and which leads have an error.
/// Depends on the log and the rules only, never on the model, so that the
/// residual vector of a fit keeps its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowPlan {
    /// (decision hour, leads with a target).
    pub windows: Vec<(usize, Vec<bool>)>,
}

/// Decision hours and target leads of `log` under `rules`.
pub fn plan_windows(log: &GreenhouseLog, rules: &WindowRules) -> WindowPlan {
    let hours = &log.hours;
    let n = hours.len();
    let h = rules.horizon;
    let mut windows = Vec::new();
    let mut since_start: Option<usize> = None;
    for t in 0..n {
        // The filter runs through t when it has an air reading to start from or is already running.
        since_start = match (since_start, hours[t].inputs()) {
            (_, None) => None,
            (None, Some(_)) if hours[t].air_c.is_some() => Some(0),
            (None, Some(_)) => None,
            (Some(s), Some(_)) => Some(s + 1),
        };
        let Some(s) = since_start else { continue };
        let Some(y0) = hours[t].air_c else { continue };
        if s < rules.burn_in_h || y0 >= rules.max_air_c || t + h >= n {
            continue;
        }
        if (t..t + h).any(|j| hours[j].inputs().is_none()) {
            continue;
        }
        let mut leads = vec![false; h];
        for (k, lead) in leads.iter_mut().enumerate() {
            match hours[t + k + 1].air_c {
                Some(y) if y < rules.max_air_c => *lead = true,
                Some(_) => break,
                None => {}
            }
        }
        if leads.iter().any(|&b| b) {
            windows.push((t, leads));
        }
    }
    WindowPlan { windows }
}

/// Quasi-steady nodes for air `air_c` (air held, no heating, no sun).
fn initial_state(model: &GreenhouseModel, air_c: f64, ambient_c: f64, ground_c: f64) -> Vec<f64> {
    let c = &model.continuous;
    let n = c.n_states();
    let others: Vec<usize> = (0..n).filter(|&i| i != AIR).collect();
    let k_oo = faer::Mat::from_fn(others.len(), others.len(), |i, j| c.k[others[i]][others[j]]);
    let rhs = faer::Mat::from_fn(others.len(), 1, |i, _| {
        let o = others[i];
        -(c.k[o][AIR] * air_c + c.e[o][IN_AMBIENT] * ambient_c + c.e[o][IN_GROUND] * ground_c + c.e[o][IN_SOLAR] * 0.0)
    });
    use faer::prelude::Solve;
    let x_o = k_oo.partial_piv_lu().solve(&rhs);
    let mut x = vec![air_c; n];
    for (i, &o) in others.iter().enumerate() {
        x[o] = x_o[(i, 0)];
    }
    x
}

/// Run the predictor along `log` and evaluate every planned window.
pub fn predict_windows(
    model: &GreenhouseModel,
    gain: &[f64],
    log: &GreenhouseLog,
    rules: &WindowRules,
    plan: &WindowPlan,
) -> Vec<Window> {
    let d = &model.discrete;
    let n = d.n_states();
    let hours = &log.hours;
    let h = rules.horizon;
    let v_of = |ghi: f64, amb: f64| {
        let mut v = [0.0; 3];
        v[V_SOLAR] = ghi;
        v[V_AMBIENT] = amb;
        v[V_GROUND] = rules.ground_c;
        v
    };
    // x̂_{t+1|t} for every hour t the filter ran through.
    let mut next: Vec<Option<Vec<f64>>> = vec![None; hours.len()];
    let mut x: Option<Vec<f64>> = None;
    for (t, row) in hours.iter().enumerate() {
        let Some((u, ghi, amb)) = row.inputs() else {
            x = None;
            continue;
        };
        let mut prior = match x.take() {
            Some(p) => p,
            None => match row.air_c {
                Some(y) => initial_state(model, y, amb, rules.ground_c),
                None => continue,
            },
        };
        // The vents held the air at what was measured: the air node is reset
        // to it (as the vents reset the plant's), the other nodes are left.
        if let Some(y) = row.air_c.filter(|y| *y >= rules.max_air_c) {
            prior[AIR] = y;
        }
        let mut post = d.step(&prior, u, &v_of(ghi, amb));
        if let Some(y) = row.air_c {
            let innovation = y - prior[AIR];
            for (p, l) in post.iter_mut().zip(gain) {
                *p += l * innovation;
            }
        }
        next[t] = Some(post.clone());
        x = Some(post);
    }
    let mut out = Vec::with_capacity(plan.windows.len());
    let mut z = vec![0.0; n];
    for (t, leads) in &plan.windows {
        let t = *t;
        let Some(start) = &next[t] else { continue };
        z.copy_from_slice(start);
        let mut errors = Vec::with_capacity(h);
        let mut predicted_c = Vec::with_capacity(h);
        for (k, &has) in leads.iter().enumerate() {
            if k > 0 {
                let (u, ghi, amb) = hours[t + k].inputs().expect("planned windows have inputs");
                z = d.step(&z, u, &v_of(ghi, amb));
            }
            predicted_c.push(z[AIR]);
            errors.push(if has {
                hours[t + k + 1].air_c.map(|y| y - z[AIR])
            } else {
                None
            });
        }
        out.push(Window {
            start: t,
            errors,
            predicted_c,
        });
    }
    out
}

/// Root mean square of the errors at one lead, by class of hour.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LeadRmse {
    pub all_k: f64,
    pub night_k: f64,
    pub sunlit_k: f64,
    pub n_all: usize,
    pub n_night: usize,
    pub n_sunlit: usize,
}

/// RMSE of lead `k` (1-based) over `windows`. The error of lead k is
/// sunlit when the hour before its target (t + k − 1, the last hour the
/// prediction steps over) has GHI > 0, else night.
pub fn lead_rmse(windows: &[&Window], log: &GreenhouseLog, k: usize) -> LeadRmse {
    let (mut s, mut sn, mut ss) = (0.0, 0.0, 0.0);
    let mut r = LeadRmse::default();
    for w in windows {
        let Some(e) = w.errors.get(k - 1).copied().flatten() else {
            continue;
        };
        let sunlit = log.hours[w.start + k - 1].ghi_w_m2.is_some_and(|g| g > 0.0);
        s += e * e;
        r.n_all += 1;
        if sunlit {
            ss += e * e;
            r.n_sunlit += 1;
        } else {
            sn += e * e;
            r.n_night += 1;
        }
    }
    let rms = |sum: f64, n: usize| if n == 0 { f64::NAN } else { (sum / n as f64).sqrt() };
    r.all_k = rms(s, r.n_all);
    r.night_k = rms(sn, r.n_night);
    r.sunlit_k = rms(ss, r.n_sunlit);
    r
}
