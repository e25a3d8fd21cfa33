//! The climate computer's heating loop, `LOOP` (ARCHITECTURE §8.4): what
//! already runs a grower's greenhouse, and so the baseline a controller has
//! to beat.
//!
//! Every sub-step (a minute by default) the loop reads the air temperature
//! (and, with pipes, the water temperature) through a sensor with Gaussian
//! noise (σ = 0.1 K, a seeded generator) and sets the heater:
//!
//! - setpoint s(τ) = floor(τ) + margin; before the floor rises (06:00) the
//!   setpoint ramps linearly over `ramp_s` to the day value, reached
//!   `lead_s` before the rise; it is never lowered early (it follows the
//!   floor down at 22:00);
//! - air heater: a PI loop, u = K_p e + I, e = s − y, clamped to [0, u_max];
//! - pipe rail: the usual cascade. The outer PI sets the water setpoint
//!   T_ws = base + K_p e + I within [0, max_water_c], base the heating
//!   curve (the steady water temperature that holds s at the measured
//!   outside temperature without sun, the weather compensation of climate
//!   computers) or s itself; the inner PI sets the boiler on the measured
//!   water, u = K_w (T_ws − y_w) + I_w within [0, u_max].
//!
//! Anti-windup by conditional integration: the integral does not move while
//! the output is saturated in the direction the error pushes it.
//!
//! Its gains, margin and ramp are tuned together on the training season
//! ([`tune`]) and then frozen for the evaluation season.

use ddrmpc_online::schedule::Schedule;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::rc::ContinuousModel;

/// Sensor noise of the climate computer's thermometers [K].
pub const SENSOR_NOISE_K: f64 = 0.1;
/// Seed of the sensor noise (every LOOP run sees the same noise).
pub const SENSOR_SEED: u64 = 7;

/// Proportional gain and integral time of one PI loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PiGains {
    /// Air heater: W per K; pipe outer loop: K of water per K of air; inner loop: W per K.
    pub kp: f64,
    /// Integral time [s].
    pub ti_s: f64,
}

/// The climate computer's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSettings {
    /// Above the floor [K].
    pub margin_k: f64,
    /// The air loop (to the heater, or to the water setpoint with pipes).
    pub air: PiGains,
    /// Pipes: the water loop to the boiler.
    pub water: Option<PiGains>,
    /// Pipes: the heating curve as the water setpoint's base.
    pub heating_curve: bool,
    /// The setpoint reaches a higher coming floor this long before it [s].
    pub lead_s: f64,
    /// … ramping linearly over this long before that [s].
    pub ramp_s: f64,
}

/// The steady water temperature that holds the air at `air_c` at `outside_c`
/// without sun: T_w = c_air · air + c_out · outside + c_0 (linear in both).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeatingCurve {
    pub per_air: f64,
    pub per_outside: f64,
    pub offset_c: f64,
}

impl HeatingCurve {
    /// From the controllers' continuous model with its pipe node `pipe`.
    pub fn from_model(model: &ContinuousModel, pipe: usize, ground_c: f64) -> HeatingCurve {
        let water = |air: f64, out: f64| {
            let u = model.steady_heating_w(air, 0.0, out, ground_c);
            model.steady_state(&[u, 0.0, out, ground_c])[pipe]
        };
        let w0 = water(0.0, 0.0);
        HeatingCurve {
            per_air: water(1.0, 0.0) - w0,
            per_outside: water(0.0, 1.0) - w0,
            offset_c: w0,
        }
    }

    pub fn water_c(&self, air_c: f64, outside_c: f64) -> f64 {
        self.per_air * air_c + self.per_outside * outside_c + self.offset_c
    }
}

/// The supervisor's water setpoint for one step (ARCHITECTURE §8.5): from
/// the water measured when the plan was made to the plan's water at the
/// step's end, a linear ramp (climate computers take setpoint ramps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanSetpoint {
    pub start_utc: i64,
    pub end_utc: i64,
    pub from_c: f64,
    pub to_c: f64,
}

impl PlanSetpoint {
    /// The ramp's value at `t_utc`, held at its ends.
    pub fn at(&self, t_utc: i64) -> f64 {
        let span = (self.end_utc - self.start_utc).max(1) as f64;
        let f = ((t_utc - self.start_utc) as f64 / span).clamp(0.0, 1.0);
        self.from_c + (self.to_c - self.from_c) * f
    }
}

/// What a supervising MPC gives the loop for its decision step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Supervision {
    /// Pipes: the plan's water, the outer loop's base.
    Water(PlanSetpoint),
    /// Air heater: the plan's heating power [W], the PI's base.
    Power(f64),
}

/// One PI loop with conditional integration.
#[derive(Debug, Clone, Copy)]
struct Pi {
    gains: PiGains,
    integral: f64,
}

impl Pi {
    fn new(gains: PiGains) -> Pi {
        Pi { gains, integral: 0.0 }
    }

    /// Output within [lo, hi] for error `e` (after `base`), integrating over `dt_s`.
    fn update(&mut self, e: f64, base: f64, lo: f64, hi: f64, dt_s: f64) -> f64 {
        let raw = base + self.gains.kp * e + self.integral;
        let out = raw.clamp(lo, hi);
        let saturated_up = raw >= hi && e > 0.0;
        let saturated_down = raw <= lo && e < 0.0;
        if !(saturated_up || saturated_down) {
            self.integral += self.gains.kp * e * dt_s / self.gains.ti_s;
        }
        out
    }
}

/// The pipe rail the cascade controls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipeLoop {
    /// Index of the water node in the plant state.
    pub node: usize,
    pub max_water_c: f64,
    pub curve: HeatingCurve,
}

/// A running climate computer.
#[derive(Debug, Clone)]
pub struct ClimateComputer {
    settings: LoopSettings,
    schedule: Schedule,
    u_max_w: f64,
    pipe: Option<PipeLoop>,
    air_pi: Pi,
    water_pi: Option<Pi>,
    rng: ChaCha8Rng,
    noise: Normal<f64>,
}

impl ClimateComputer {
    /// `pipe` must be given exactly when `settings.water` is.
    pub fn new(settings: LoopSettings, schedule: Schedule, u_max_w: f64, pipe: Option<PipeLoop>) -> ClimateComputer {
        assert_eq!(
            settings.water.is_some(),
            pipe.is_some(),
            "a pipe plant needs the water loop, an air heater none"
        );
        ClimateComputer {
            settings,
            schedule,
            u_max_w,
            pipe,
            air_pi: Pi::new(settings.air),
            water_pi: settings.water.map(Pi::new),
            rng: ChaCha8Rng::seed_from_u64(SENSOR_SEED),
            noise: Normal::new(0.0, SENSOR_NOISE_K).expect("the sensor noise is a positive finite σ"),
        }
    }

    /// A supervisor's margin for the coming decision step [K].
    pub fn set_margin_k(&mut self, margin_k: f64) {
        self.settings.margin_k = margin_k;
    }

    /// The setpoint at `t_utc` [°C] (module docs).
    pub fn setpoint_c(&self, t_utc: i64) -> f64 {
        let s = &self.schedule;
        let m = self.settings.margin_k;
        let now = s.floor_c(t_utc) + m;
        let day = s.day_floor_c + m;
        if day <= now {
            return now;
        }
        // The next rise: the local day start after t.
        let off = s.utc_offset_h as i64 * 3600;
        let local = t_utc + off;
        let mut rise = local.div_euclid(86_400) * 86_400 + s.day_start_h as i64 * 3600 - off;
        if rise <= t_utc {
            rise += 86_400;
        }
        let to_rise = (rise - t_utc) as f64;
        let lead = self.settings.lead_s;
        let ramp = self.settings.ramp_s;
        if to_rise <= lead {
            day
        } else if ramp > 0.0 && to_rise < lead + ramp {
            now + (day - now) * (lead + ramp - to_rise) / ramp
        } else {
            now
        }
    }

    /// The heating power [W] for the coming sub-step of `dt_s` at `t_utc`,
    /// from the true air (and water) temperature, which the sensors read
    /// with noise, and the measured outside temperature.
    pub fn control(&mut self, t_utc: i64, dt_s: f64, air_c: f64, water_c: Option<f64>, outside_c: f64) -> f64 {
        self.control_supervised(t_utc, dt_s, (air_c, water_c, outside_c), None)
    }

    /// [`ClimateComputer::control`] under a supervisor's plan (ARCHITECTURE
    /// §8.5), the plan the feed-forward and the loop's PI the feedback
    /// around it: with pipes the plan's water ramp is the outer loop's base
    /// (in place of the heating curve), with an air heater the plan's power
    /// is the PI's base.
    pub fn control_supervised(
        &mut self,
        t_utc: i64,
        dt_s: f64,
        (air_c, water_c, outside_c): (f64, Option<f64>, f64),
        plan: Option<&Supervision>,
    ) -> f64 {
        let sp = self.setpoint_c(t_utc);
        let y = air_c + self.noise.sample(&mut self.rng);
        let e = sp - y;
        match (self.pipe, self.water_pi.as_mut()) {
            (Some(pipe), Some(water_pi)) => {
                let base = match plan {
                    Some(Supervision::Water(p)) => p.at(t_utc + dt_s.round() as i64),
                    _ if self.settings.heating_curve => pipe.curve.water_c(sp, outside_c).max(sp),
                    _ => sp,
                };
                let ws = self.air_pi.update(e, base, 0.0, pipe.max_water_c, dt_s);
                let yw =
                    water_c.expect("a pipe plant reports its water temperature") + self.noise.sample(&mut self.rng);
                water_pi.update(ws - yw, 0.0, 0.0, self.u_max_w, dt_s)
            }
            _ => {
                let base = match plan {
                    Some(Supervision::Power(w)) => *w,
                    _ => 0.0,
                };
                self.air_pi.update(e, base, 0.0, self.u_max_w, dt_s)
            }
        }
    }
}

/// The margins of the `LOOP_m<margin>` sweep [K].
pub const LOOP_MARGINS_K: [f64; 8] = [0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5];

/// `LOOP_m0.30` for 0.3 K.
pub fn margin_name(margin_k: f64) -> String {
    format!("LOOP_m{margin_k:.2}")
}

/// The tuning rule's safety: no checked hour below the floor, and at most
/// this many degree-minutes below the floor per day of the season.
pub const TUNING_DEGREE_MIN_PER_DAY: f64 = 1.0;

/// One candidate of the tuning and what it did on the training season.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub settings: LoopSettings,
    pub energy_mwh: f64,
    pub violation_hours: usize,
    pub degree_minutes: f64,
}

impl Candidate {
    pub fn safe(&self, days: f64) -> bool {
        self.violation_hours == 0 && self.degree_minutes <= TUNING_DEGREE_MIN_PER_DAY * days
    }
}

/// The gains the tuning tries, per heater kind (at a 0.5 K margin; [`tune`]
/// tries each at every margin of the sweep). Pipes: the outer loop's gain
/// and integral time, with or without the heating curve, four ramps; the
/// water loop fixed at 50 kW/K and 10 min (the rail's water follows its
/// setpoint within minutes at that gain, the outer loop is the slow one).
/// Air heater: gain and integral time, four ramps.
pub fn gain_grid(pipe: bool) -> Vec<LoopSettings> {
    let mut out = Vec::new();
    let base = LoopSettings {
        margin_k: 0.5,
        air: PiGains { kp: 0.0, ti_s: 0.0 },
        water: None,
        heating_curve: false,
        lead_s: 0.0,
        ramp_s: 0.0,
    };
    if pipe {
        for kp in [10.0, 20.0, 40.0, 80.0] {
            for ti_min in [30.0, 60.0, 120.0, 240.0] {
                for heating_curve in [false, true] {
                    for (lead_s, ramp_s) in [(900.0, 1800.0), (1800.0, 1800.0), (1800.0, 3600.0), (3600.0, 3600.0)] {
                        out.push(LoopSettings {
                            air: PiGains {
                                kp,
                                ti_s: ti_min * 60.0,
                            },
                            water: Some(PiGains {
                                kp: 50_000.0,
                                ti_s: 600.0,
                            }),
                            heating_curve,
                            lead_s,
                            ramp_s,
                            ..base
                        });
                    }
                }
            }
        }
    } else {
        for kp_kw in [25.0, 50.0, 100.0, 200.0] {
            for ti_min in [2.0, 5.0, 15.0, 30.0] {
                for (lead_s, ramp_s) in [(0.0, 900.0), (300.0, 900.0), (900.0, 900.0), (300.0, 1800.0)] {
                    out.push(LoopSettings {
                        air: PiGains {
                            kp: kp_kw * 1e3,
                            ti_s: ti_min * 60.0,
                        },
                        lead_s,
                        ramp_s,
                        ..base
                    });
                }
            }
        }
    }
    out
}

/// What the tuning chose, and every candidate it tried.
#[derive(Debug, Clone, PartialEq)]
pub struct Tuning {
    /// `LOOP`: the least energy among the safe candidates on the training season.
    pub chosen: LoopSettings,
    /// Every candidate: the gain grid at every margin of [`LOOP_MARGINS_K`].
    pub candidates: Vec<Candidate>,
    pub train_days: f64,
}

impl Tuning {
    /// The chosen gains at every margin of the sweep (the `LOOP_m<margin>` strategies).
    pub fn margin_sweep(&self) -> Vec<&Candidate> {
        self.candidates
            .iter()
            .filter(|c| {
                LoopSettings {
                    margin_k: self.chosen.margin_k,
                    ..c.settings
                } == self.chosen
            })
            .collect()
    }
}

/// Tune on the training season: `run(settings)` simulates the loop over it.
/// Every gain setting of [`gain_grid`] (gains, ramp, heating curve) at every
/// margin of [`LOOP_MARGINS_K`]; `LOOP` is the candidate with the least
/// energy among the safe ones ([`Candidate::safe`]); if none is safe, the
/// one with the fewest degree-minutes.
pub fn tune(pipe: bool, train_days: f64, mut run: impl FnMut(&[LoopSettings]) -> Vec<Candidate>) -> Tuning {
    let grid: Vec<LoopSettings> = gain_grid(pipe)
        .into_iter()
        .flat_map(|g| {
            LOOP_MARGINS_K
                .iter()
                .map(move |&margin_k| LoopSettings { margin_k, ..g })
        })
        .collect();
    let candidates = run(&grid);
    let chosen = candidates
        .iter()
        .filter(|c| c.safe(train_days))
        .min_by(|a, b| a.energy_mwh.total_cmp(&b.energy_mwh))
        .or_else(|| {
            candidates
                .iter()
                .min_by(|a, b| a.degree_minutes.total_cmp(&b.degree_minutes))
        })
        .map(|c| c.settings)
        .expect("the tuning grid is not empty");
    Tuning {
        chosen,
        candidates,
        train_days,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schedule() -> Schedule {
        Schedule {
            utc_offset_h: -5,
            ..Schedule::default()
        }
    }

    fn settings(lead_s: f64, ramp_s: f64) -> LoopSettings {
        LoopSettings {
            margin_k: 0.5,
            air: PiGains {
                kp: 50_000.0,
                ti_s: 900.0,
            },
            water: None,
            heating_curve: false,
            lead_s,
            ramp_s,
        }
    }

    #[test]
    fn the_setpoint_ramps_before_the_day_floor_and_follows_it_down() {
        let s = schedule();
        let cc = ClimateComputer::new(settings(900.0, 1800.0), s.clone(), 3e5, None);
        // 06:00 EST = 11:00Z. The day value is reached at 05:45 EST after a
        // 30-min ramp from 05:15 EST; before that the night floor 18 + 0.5.
        let six = ddrmpc_online::time::parse_utc("2018-01-10T11:00:00Z").unwrap();
        let night = s.night_floor_c + 0.5;
        let day = s.day_floor_c + 0.5;
        assert_eq!(cc.setpoint_c(six - 3 * 3600), night);
        assert_eq!(cc.setpoint_c(six - 2700), night);
        // Half way through the ramp (05:30 EST): half way between the floors.
        assert!((cc.setpoint_c(six - 1800) - (night + day) / 2.0).abs() < 1e-12);
        assert!((cc.setpoint_c(six - 2400) - (night + (day - night) / 6.0)).abs() < 1e-12);
        assert_eq!(cc.setpoint_c(six - 900), day);
        assert_eq!(cc.setpoint_c(six - 1), day);
        assert_eq!(cc.setpoint_c(six + 3600), day);
        // 22:00 EST = 03:00Z next day: down at the fall, not before.
        let ten = six + 16 * 3600;
        assert_eq!(cc.setpoint_c(ten - 60), day);
        assert_eq!(cc.setpoint_c(ten), night);
    }

    #[test]
    fn pi_with_conditional_integration_by_hand() {
        let mut pi = Pi::new(PiGains { kp: 2.0, ti_s: 100.0 });
        // e = 1: out = 2; integral += 2·1·10/100 = 0.2.
        assert_eq!(pi.update(1.0, 0.0, 0.0, 10.0, 10.0), 2.0);
        assert!((pi.integral - 0.2).abs() < 1e-15);
        // Saturated high with e > 0: the output clamps and the integral holds.
        assert_eq!(pi.update(100.0, 0.0, 0.0, 10.0, 10.0), 10.0);
        assert!((pi.integral - 0.2).abs() < 1e-15);
        // Saturated low with e < 0: holds too.
        assert_eq!(pi.update(-5.0, 0.0, 0.0, 10.0, 10.0), 0.0);
        assert!((pi.integral - 0.2).abs() < 1e-15);
        // Unsaturated negative error winds it back: 0.2 + 2·(−0.05)·10/100 = 0.19.
        let out = pi.update(-0.05, 0.0, 0.0, 10.0, 10.0);
        assert!((out - (-0.1 + 0.2)).abs() < 1e-12 && (pi.integral - 0.19).abs() < 1e-15);
    }

    #[test]
    fn the_plan_ramp_by_hand() {
        let ramp = PlanSetpoint {
            start_utc: 0,
            end_utc: 3600,
            from_c: 40.0,
            to_c: 52.0,
        };
        assert_eq!(ramp.at(-60), 40.0);
        assert!((ramp.at(900) - 43.0).abs() < 1e-12);
        assert_eq!(ramp.at(7200), 52.0);
    }

    #[test]
    fn tuning_takes_the_cheapest_safe_candidate() {
        let days = 10.0;
        // Energy falls with kp; safety needs kp ≥ 50 kW/K at 0.5 K, and margin ≥ 0.3 K.
        let tuning = tune(false, days, |list| {
            list.iter()
                .map(|s| {
                    let safe = s.air.kp >= 50_000.0 && s.margin_k >= 0.3;
                    Candidate {
                        settings: *s,
                        energy_mwh: 100.0 - s.air.kp / 1e4 + s.margin_k + s.air.ti_s / 1e4 + s.lead_s / 1e5,
                        violation_hours: usize::from(!safe),
                        degree_minutes: 0.0,
                    }
                })
                .collect()
        });
        assert_eq!(tuning.chosen.air.kp, 200_000.0);
        assert_eq!(tuning.chosen.air.ti_s, 120.0);
        assert_eq!(tuning.chosen.lead_s, 0.0);
        assert_eq!(tuning.chosen.margin_k, 0.3);
        let sweep = tuning.margin_sweep();
        assert_eq!(sweep.len(), LOOP_MARGINS_K.len());
        assert!(sweep.iter().all(|c| c.settings.air == tuning.chosen.air));
    }
}
