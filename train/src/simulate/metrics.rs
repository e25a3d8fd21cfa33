//! Closed-loop metrics (ARCHITECTURE §8), per month and in total.
//!
//! Hour t's decision is charged to the local-standard-time month of t: its
//! energy u_t·Δt over [t, t+1) and the check of x_{t+1} against the floor of
//! hour t+1 (so a season of N decisions has N checked hours). An hour
//! violates when air < floor − 1e-3 K; the violation amount is the sum of
//! (floor − air)·1 h over those hours [K·h] (deficits inside the tolerance
//! count for neither).

use ddrmpc_online::schedule::Schedule;
use ddrmpc_online::time::{civil_from_unix, HOUR_S};

/// Tolerance below the floor before an hour counts as a violation [K].
pub const VIOLATION_TOL_K: f64 = 1e-3;

const J_PER_MWH: f64 = 3.6e9;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Totals {
    pub hours: usize,
    pub energy_mwh: f64,
    pub violation_hours: usize,
    pub violation_kh: f64,
    pub vented_mwh: f64,
    /// Degree-minutes below the floor at the plant's sub-steps [K·min].
    pub degree_minutes_below: f64,
}

impl Totals {
    /// Share of checked hours below the floor [%].
    pub fn violation_pct(&self) -> f64 {
        if self.hours == 0 {
            0.0
        } else {
            100.0 * self.violation_hours as f64 / self.hours as f64
        }
    }

    fn add_hour(&mut self, heating_w: f64, dt_s: f64, deficit_k: f64, vented_j: f64, degree_min: f64) {
        self.hours += 1;
        self.degree_minutes_below += degree_min;
        self.energy_mwh += heating_w * dt_s / J_PER_MWH;
        if deficit_k > VIOLATION_TOL_K {
            self.violation_hours += 1;
            self.violation_kh += deficit_k * dt_s / HOUR_S as f64;
        }
        self.vented_mwh += vented_j / J_PER_MWH;
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct StrategyMetrics {
    pub name: String,
    pub total: Totals,
    /// (`YYYY-MM`, totals), in time order.
    pub months: Vec<(String, Totals)>,
    pub step_ms_p50: f64,
    pub step_ms_p99: f64,
}

/// `YYYY-MM` of the local standard time of `t_utc`.
pub fn local_month(schedule: &Schedule, t_utc: i64) -> String {
    let c = civil_from_unix(t_utc + schedule.utc_offset_h as i64 * HOUR_S);
    format!("{:04}-{:02}", c.year, c.month)
}

/// Nearest-rank percentile q ∈ (0, 100] of `values` (0 when empty).
pub fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((q / 100.0) * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}

/// Metrics of one trajectory; `hours_utc` are its decision hours.
pub fn metrics(traj: &Trajectory, hours_utc: &[i64], schedule: &Schedule, dt_s: f64) -> StrategyMetrics {
    let mut total = Totals::default();
    let mut months: Vec<(String, Totals)> = Vec::new();
    for (i, &t) in hours_utc.iter().enumerate() {
        let floor_c = schedule.floor_c(t + HOUR_S);
        let deficit_k = floor_c - traj.air_c[i];
        let dm = traj.degree_min_below[i];
        total.add_hour(traj.heating_w[i], dt_s, deficit_k, traj.vented_j[i], dm);
        let m = local_month(schedule, t);
        if months.last().is_none_or(|(k, _)| *k != m) {
            months.push((m, Totals::default()));
        }
        if let Some((_, tot)) = months.last_mut() {
            tot.add_hour(traj.heating_w[i], dt_s, deficit_k, traj.vented_j[i], dm);
        }
    }
    StrategyMetrics {
        name: traj.name.clone(),
        total,
        months,
        step_ms_p50: percentile(&traj.step_ms, 50.0),
        step_ms_p99: percentile(&traj.step_ms, 99.0),
    }
}

/// 100 (E − E_PB) / E_PB [%].
pub fn extra_energy_pct(energy_mwh: f64, pb_energy_mwh: f64) -> f64 {
    100.0 * (energy_mwh - pb_energy_mwh) / pb_energy_mwh
}

/// One strategy's closed-loop run, one entry per decision hour t.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub name: String,
    /// u_t [W].
    pub heating_w: Vec<f64>,
    /// Air temperature x_{t+1}[air] after venting [°C].
    pub air_c: Vec<f64>,
    /// Degree-minutes below the floor over the hour's sub-steps [K·min]
    /// (each sub-step's end against the floor in force then, deficits over
    /// the violation tolerance only).
    pub degree_min_below: Vec<f64>,
    /// Lowest air temperature at the hour's sub-steps less the floor then [K].
    pub min_margin_k: Vec<f64>,
    /// Heat vented during [t, t+1) [J].
    pub vented_j: Vec<f64>,
    /// `optimal` | `soft` | `fallback` (MPC), `rule` (RBC).
    pub status: Vec<&'static str>,
    /// Wall time of the decision [ms].
    pub step_ms: Vec<f64>,
    /// Final plant state [°C].
    pub final_state_c: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_counted_metrics() {
        let schedule = Schedule {
            utc_offset_h: -5,
            ..Schedule::default()
        };
        // 2018-01-31T09:00Z = 04:00 EST … four decisions into Feb 1 EST (05:00Z = 00:00 EST).
        let t0 = ddrmpc_online::time::parse_utc("2018-02-01T03:00:00Z").unwrap();
        let hours: Vec<i64> = (0..4).map(|i| t0 + i * HOUR_S).collect();
        // Checked hours t+1 = 04, 05, 06, 07 Z = 23:00, 00:00, 01:00, 02:00 EST: night floor 18.
        let traj = Trajectory {
            name: "X".into(),
            heating_w: vec![100_000.0, 0.0, 50_000.0, 0.0],
            air_c: vec![17.5, 18.0 - 0.5e-3, 16.0, 19.0],
            degree_min_below: vec![30.0, 0.0, 120.0, 0.0],
            min_margin_k: vec![-0.5, -0.5e-3, -2.0, 1.0],
            vented_j: vec![0.0, 3.6e9, 0.0, 0.0],
            status: vec!["rule"; 4],
            step_ms: vec![1.0, 4.0, 2.0, 3.0],
            final_state_c: vec![],
        };
        let m = metrics(&traj, &hours, &schedule, 3600.0);
        assert_eq!(m.total.hours, 4);
        assert!((m.total.energy_mwh - 0.15).abs() < 1e-12);
        assert_eq!(m.total.violation_hours, 2); // 0.5 K and 2 K; 0.5 mK is inside the tolerance
        assert!((m.total.violation_kh - 2.5).abs() < 1e-12);
        assert!((m.total.violation_pct() - 50.0).abs() < 1e-12);
        assert!((m.total.vented_mwh - 1.0).abs() < 1e-12);
        assert_eq!(m.total.degree_minutes_below, 150.0);
        // Decision hours 03:00Z and 04:00Z are Jan 31 EST, 05:00Z and 06:00Z Feb 1.
        assert_eq!(m.months.len(), 2);
        assert_eq!(m.months[0].0, "2018-01");
        assert_eq!(m.months[0].1.violation_hours, 1);
        assert!((m.months[0].1.energy_mwh - 0.1).abs() < 1e-12);
        assert_eq!(m.months[1].0, "2018-02");
        assert_eq!((m.step_ms_p50, m.step_ms_p99), (2.0, 4.0));
        assert!((extra_energy_pct(1.5, 1.0) - 50.0).abs() < 1e-12);
    }
}
