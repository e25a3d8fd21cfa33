//! The log a greenhouse's climate computer would record under a thermostat
//! (see the parent module's docs): setpoint jumps, a PI law with dither,
//! sensor and process noise, one ChaCha8 seed.

use super::*;

/// The heating of a logged greenhouse: a PI law on the measured air, hour by
/// hour, the integral clamped to [0, u_max] (no wind-up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thermostat {
    pub setpoint_c: (f64, f64),
    /// Hours a setpoint is held, drawn uniformly in this range (inclusive).
    pub hold_h: (usize, usize),
    /// Proportional gain [W/K]. The air's hourly response to heating is
    /// about 1/5000 K per W, so a gain well below 5000 W/K keeps the hourly
    /// loop from chattering.
    pub gain_w_per_k: f64,
    /// Integral gain [W/K per hour].
    pub integral_w_per_kh: f64,
    /// Uniform dither added to the law, ± this [W].
    pub dither_w: f64,
}

impl Default for Thermostat {
    fn default() -> Self {
        Thermostat {
            setpoint_c: (12.0, 24.0),
            hold_h: (3, 12),
            gain_w_per_k: 2_500.0,
            integral_w_per_kh: 1_500.0,
            dither_w: 15_000.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogOptions {
    pub start_utc: i64,
    pub hours: usize,
    /// Hours simulated before the log starts (from every node at 15 °C), so
    /// that the floor is in its working range.
    pub warmup_h: usize,
    pub seed: u64,
    pub measurement_std_k: f64,
    pub process_std_air_k: f64,
    /// Pipe-water sensor noise std [K] (a pipe-heated plant's `pipe_c`).
    pub pipe_measurement_std_k: f64,
    pub thermostat: Thermostat,
}

impl LogOptions {
    pub fn new(start_utc: i64, hours: usize, seed: u64) -> LogOptions {
        LogOptions {
            start_utc,
            hours,
            warmup_h: 168,
            seed,
            measurement_std_k: 0.1,
            process_std_air_k: 0.05,
            pipe_measurement_std_k: 0.3,
            thermostat: Thermostat::default(),
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlantLogError {
    #[error("the weather has no hour {0} (the log and its {1} h warm-up must lie in the imported seasons)")]
    NoWeather(String, usize),
    #[error("option {0}: {1}")]
    BadOption(&'static str, String),
}

/// A generated log and what the plant did.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedLog {
    pub rows: Vec<LogRow>,
    /// True air temperature at the start of each logged hour [°C].
    pub true_air_c: Vec<f64>,
    /// Hours the boiler's high limit held the heating below the thermostat's.
    pub water_limited_hours: usize,
    pub vented_hours: usize,
}

/// Simulate `plant` under the thermostat over the observed `weather`.
pub fn generate_log(
    plant: &LinearPlant,
    weather: &[ObservationRow],
    options: &LogOptions,
) -> Result<GeneratedLog, PlantLogError> {
    let t = &options.thermostat;
    if !(t.setpoint_c.0 <= t.setpoint_c.1 && t.hold_h.0 >= 1 && t.hold_h.0 <= t.hold_h.1) {
        return Err(PlantLogError::BadOption(
            "thermostat",
            format!(
                "setpoint range {:?} and hold range {:?} must be ordered, holds ≥ 1 h",
                t.setpoint_c, t.hold_h
            ),
        ));
    }
    if options.hours == 0 {
        return Err(PlantLogError::BadOption("hours", "must be at least 1".into()));
    }
    let first = options.start_utc - options.warmup_h as i64 * HOUR_S;
    let at = weather.partition_point(|r| r.time_utc < first);
    let total = options.warmup_h + options.hours;
    for i in 0..total {
        let want = first + i as i64 * HOUR_S;
        if weather.get(at + i).map(|r| r.time_utc) != Some(want) {
            return Err(PlantLogError::NoWeather(format_utc(want), options.warmup_h));
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut x = vec![15.0; plant.n_states()];
    let mut setpoint = t.setpoint_c.0;
    let mut hold_left = 0usize;
    let mut integral_w = 0.0f64;
    let mut out = GeneratedLog {
        rows: Vec::with_capacity(options.hours),
        true_air_c: Vec::with_capacity(options.hours),
        water_limited_hours: 0,
        vented_hours: 0,
    };
    for i in 0..total {
        let w = &weather[at + i];
        if hold_left == 0 {
            setpoint = t.setpoint_c.0 + (t.setpoint_c.1 - t.setpoint_c.0) * rng.random::<f64>();
            hold_left = rng.random_range(t.hold_h.0..=t.hold_h.1);
        }
        hold_left -= 1;
        let measured = x[AIR] + options.measurement_std_k * rng.sample::<f64, _>(StandardNormal);
        let dither = t.dither_w * (2.0 * rng.random::<f64>() - 1.0);
        let error_k = setpoint - measured;
        integral_w = (integral_w + t.integral_w_per_kh * error_k).clamp(0.0, plant.max_power_w);
        let wanted = (t.gain_w_per_k * error_k + integral_w + dither).clamp(0.0, plant.max_power_w);
        let u = wanted.min(plant.max_heating_w(&x, w));
        // Drawn on pipe plants only: an air plant's log keeps its random stream.
        let pipe_c = plant
            .pipe
            .map(|(node, _)| x[node] + options.pipe_measurement_std_k * rng.sample::<f64, _>(StandardNormal));
        if i >= options.warmup_h {
            out.rows.push(LogRow {
                time_utc: w.time_utc,
                air_c: Some(measured),
                heating_w: Some(u),
                temp_c: Some(w.temp_c),
                ghi_w_m2: Some(w.ghi_w_m2),
                pipe_c,
            });
            out.true_air_c.push(x[AIR]);
            if u < wanted {
                out.water_limited_hours += 1;
            }
        }
        let vented = plant.step(&mut x, u, w);
        x[AIR] += options.process_std_air_k * rng.sample::<f64, _>(StandardNormal);
        if vented > 0.0 && i >= options.warmup_h {
            out.vented_hours += 1;
        }
    }
    Ok(out)
}
