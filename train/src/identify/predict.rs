//! H-step predictions of the air temperature (and, in a pipe-heated
//! greenhouse, of the pipe water) along a log, with the unmeasured nodes
//! estimated by a steady-state Kalman predictor (`kalman.rs`).
//!
//! Along the log the predictor runs
//! x̂_{t+1|t} = A x̂_{t|t−1} + B_u u_t + B_v v_t + L (y_t − C x̂_{t|t−1}),
//! with v_t the logged weather of hour t and the spec's ground temperature.
//! On an air-heated greenhouse y is the air and L the controller's own gain
//! (the one the online estimator runs). On a pipe-heated one whose log has
//! `pipe_c`, an hour with both readings is corrected with the predictor
//! that measures air and water (`kalman::steady_state_predictor_measuring`),
//! an hour with the air only with the controller's gain (the steady gains
//! stand for the filter's exact ones, which depend on which readings came).
//! The window at decision hour t predicts
//! ŷ_{t+k|t}, k = 1..H, from x̂_{t+1|t} by the model alone, with the logged
//! heating and weather of t..t+H−1 (what the controller's plan sees, with
//! the forecast replaced by the measured weather). The error of lead k is
//! e_k(t) = y_{t+k} − ŷ_{t+k|t}, for the air and for the water; e_1 is the
//! predictor's innovation.
//!
//! Segments. An hour without heating or weather cannot be stepped over: the
//! filter stops there and starts again at the next hour with an air
//! measurement, every other node at its quasi-steady value for that air
//! temperature (and the measured water, when there is one), ambient and
//! ground, no sun (K_oo x_o = −(K_of x_f + E_o v), f the measured nodes).
//! The first `burn_in_h` hours of every segment are no window's decision
//! hour (the floor node's estimate is still settling). An hour without an
//! air measurement is predicted without a correction.
//!
//! Vents. Above `max_air_c` the greenhouse vents, which the RC model does not
//! know: a window whose decision hour or any target hour has air at or above
//! it has no error at those leads (and none after them, for the water
//! either). Along the log, an
//! hour measured at or above it sets the estimate's air node to the
//! measurement without correcting the other nodes (the vents removed heat
//! from the air only), so that the unmeasured floor is not dragged down by
//! the heat the model does not know left.

use ddrmpc_online::model::{AIR, V_AMBIENT, V_GROUND, V_SOLAR};

use crate::discretize::GreenhouseModel;
use crate::formats::log::GreenhouseLog;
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
    /// e_k(t) of the air, k = 1..H.
    pub errors: Vec<Option<f64>>,
    /// Predicted air ŷ_{t+k|t}.
    pub predicted_c: Vec<f64>,
    /// e_k(t) of the pipe water (empty unless the log has `pipe_c`).
    pub pipe_errors: Vec<Option<f64>>,
    /// Predicted water (empty unless the model has a pipe node and the log `pipe_c`).
    pub predicted_pipe_c: Vec<f64>,
}

/// One planned window: its decision hour and the leads with a target.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedWindow {
    pub start: usize,
    /// Leads 1..H whose air is measured (and not vented).
    pub air: Vec<bool>,
    /// Leads whose water is measured (empty unless the log has `pipe_c`).
    pub pipe: Vec<bool>,
}

/// Windows of a log: which decision hours and which leads have an error.
/// Depends on the log and the rules only, never on the model, so that the
/// residual vector of a fit keeps its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowPlan {
    pub windows: Vec<PlannedWindow>,
}

/// The predictor's gains along a log.
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// The air measured alone: L, n (the controller's).
    pub air: Vec<f64>,
    /// Air and water measured: the pipe node and L, n × 2 (columns air, water).
    pub air_and_pipe: Option<(usize, Vec<Vec<f64>>)>,
}

/// Leads of the window at `t` with a target: the air's and (when the log
/// has the column) the water's, cut at the first vented hour.
fn leads(log: &GreenhouseLog, rules: &WindowRules, t: usize) -> (Vec<bool>, Vec<bool>) {
    let h = rules.horizon;
    let with_pipe = log.report.pipe_column.is_some();
    let mut air = vec![false; h];
    let mut pipe = if with_pipe { vec![false; h] } else { Vec::new() };
    for k in 0..h {
        let next = &log.hours[t + k + 1];
        if next.air_c.is_some_and(|y| y >= rules.max_air_c) {
            break;
        }
        air[k] = next.air_c.is_some();
        if with_pipe {
            pipe[k] = next.pipe_c.is_some();
        }
    }
    (air, pipe)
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
        let (air, pipe) = leads(log, rules, t);
        if air.iter().chain(&pipe).any(|&b| b) {
            windows.push(PlannedWindow { start: t, air, pipe });
        }
    }
    WindowPlan { windows }
}

/// Quasi-steady nodes for air `air_c` and, when measured, the water at
/// `pipe` = (node, °C) (those held, no heating, no sun).
fn initial_state(
    model: &GreenhouseModel,
    air_c: f64,
    pipe: Option<(usize, f64)>,
    ambient_c: f64,
    ground_c: f64,
) -> Vec<f64> {
    let c = &model.continuous;
    let n = c.n_states();
    let mut fixed = vec![(AIR, air_c)];
    fixed.extend(pipe);
    let others: Vec<usize> = (0..n).filter(|i| fixed.iter().all(|f| f.0 != *i)).collect();
    let k_oo = faer::Mat::from_fn(others.len(), others.len(), |i, j| c.k[others[i]][others[j]]);
    let rhs = faer::Mat::from_fn(others.len(), 1, |i, _| {
        let o = others[i];
        let held: f64 = fixed.iter().map(|&(f, v)| c.k[o][f] * v).sum();
        -(held + c.e[o][IN_AMBIENT] * ambient_c + c.e[o][IN_GROUND] * ground_c + c.e[o][IN_SOLAR] * 0.0)
    });
    use faer::prelude::Solve;
    let x_o = k_oo.partial_piv_lu().solve(&rhs);
    let mut x = vec![air_c; n];
    for &(f, v) in &fixed {
        x[f] = v;
    }
    for (i, &o) in others.iter().enumerate() {
        x[o] = x_o[(i, 0)];
    }
    x
}

/// The measurement update of `post` from the readings of `row` against `prior`.
fn correct(post: &mut [f64], prior: &[f64], row: &crate::formats::log::LogRow, gains: &Gains) {
    match (row.air_c, row.pipe_c, &gains.air_and_pipe) {
        (Some(y), Some(w), Some((node, l))) => {
            let innovation = [y - prior[AIR], w - prior[*node]];
            for (p, li) in post.iter_mut().zip(l) {
                *p += li[0] * innovation[0] + li[1] * innovation[1];
            }
        }
        (Some(y), _, _) => {
            let innovation = y - prior[AIR];
            for (p, l) in post.iter_mut().zip(&gains.air) {
                *p += l * innovation;
            }
        }
        _ => {}
    }
}

/// x̂_{t+1|t} for every hour t the filter ran through.
fn filter(model: &GreenhouseModel, gains: &Gains, log: &GreenhouseLog, rules: &WindowRules) -> Vec<Option<Vec<f64>>> {
    let d = &model.discrete;
    let pipe_node = gains.air_and_pipe.as_ref().map(|g| g.0);
    let mut next: Vec<Option<Vec<f64>>> = vec![None; log.hours.len()];
    let mut x: Option<Vec<f64>> = None;
    for (t, row) in log.hours.iter().enumerate() {
        let Some((u, ghi, amb)) = row.inputs() else {
            x = None;
            continue;
        };
        let mut prior = match x.take() {
            Some(p) => p,
            None => match row.air_c {
                Some(y) => {
                    let pipe = pipe_node.zip(row.pipe_c);
                    initial_state(model, y, pipe, amb, rules.ground_c)
                }
                None => continue,
            },
        };
        // The vents held the air at what was measured: the air node is reset
        // to it (as the vents reset the plant's), the other nodes are left.
        if let Some(y) = row.air_c.filter(|y| *y >= rules.max_air_c) {
            prior[AIR] = y;
        }
        let mut post = d.step(&prior, u, &weather(ghi, amb, rules.ground_c));
        correct(&mut post, &prior, row, gains);
        next[t] = Some(post.clone());
        x = Some(post);
    }
    next
}

fn weather(ghi: f64, amb: f64, ground_c: f64) -> [f64; 3] {
    let mut v = [0.0; 3];
    v[V_SOLAR] = ghi;
    v[V_AMBIENT] = amb;
    v[V_GROUND] = ground_c;
    v
}

/// Run the predictor along `log` and evaluate every planned window.
pub fn predict_windows(
    model: &GreenhouseModel,
    gains: &Gains,
    log: &GreenhouseLog,
    rules: &WindowRules,
    plan: &WindowPlan,
) -> Vec<Window> {
    let d = &model.discrete;
    let hours = &log.hours;
    let h = rules.horizon;
    let next = filter(model, gains, log, rules);
    let pipe_node = model.network.pipe_node();
    let mut out = Vec::with_capacity(plan.windows.len());
    for pw in &plan.windows {
        let t = pw.start;
        let Some(start) = &next[t] else { continue };
        let mut z = start.clone();
        let mut w = Window {
            start: t,
            errors: Vec::with_capacity(h),
            predicted_c: Vec::with_capacity(h),
            pipe_errors: Vec::with_capacity(pw.pipe.len()),
            predicted_pipe_c: Vec::new(),
        };
        for k in 0..h {
            if k > 0 {
                let (u, ghi, amb) = hours[t + k].inputs().expect("planned windows have inputs");
                z = d.step(&z, u, &weather(ghi, amb, rules.ground_c));
            }
            w.predicted_c.push(z[AIR]);
            let target = &hours[t + k + 1];
            w.errors.push(if pw.air[k] {
                target.air_c.map(|y| y - z[AIR])
            } else {
                None
            });
            if let Some(&has) = pw.pipe.get(k) {
                if let Some(p) = pipe_node {
                    w.predicted_pipe_c.push(z[p]);
                }
                let e = pipe_node.filter(|_| has).and_then(|p| target.pipe_c.map(|y| y - z[p]));
                w.pipe_errors.push(e);
            }
        }
        out.push(w);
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

/// RMSE of the air's lead `k` (1-based) over `windows`. The error of lead k is
/// sunlit when the hour before its target (t + k − 1, the last hour the
/// prediction steps over) has GHI > 0, else night.
pub fn lead_rmse(windows: &[&Window], log: &GreenhouseLog, k: usize) -> LeadRmse {
    rmse_of(windows, log, k, |w| &w.errors)
}

/// [`lead_rmse`] of the pipe water.
pub fn pipe_lead_rmse(windows: &[&Window], log: &GreenhouseLog, k: usize) -> LeadRmse {
    rmse_of(windows, log, k, |w| &w.pipe_errors)
}

fn rmse_of(windows: &[&Window], log: &GreenhouseLog, k: usize, errors: fn(&Window) -> &Vec<Option<f64>>) -> LeadRmse {
    let (mut s, mut sn, mut ss) = (0.0, 0.0, 0.0);
    let mut r = LeadRmse::default();
    for w in windows {
        let Some(e) = errors(w).get(k - 1).copied().flatten() else {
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
