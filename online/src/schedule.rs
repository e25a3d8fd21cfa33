//! The temperature floor schedule (ARCHITECTURE §0, §8): `day_floor_c` while the
//! local standard-time hour is in [day_start_h, day_end_h), else `night_floor_c`.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// Local standard time = UTC + `utc_offset_h` (no daylight saving).
    pub utc_offset_h: i32,
    pub day_start_h: u32,
    pub day_end_h: u32,
    pub day_floor_c: f64,
    pub night_floor_c: f64,
}

impl Default for Schedule {
    /// Tomatoes (Chen & You): 25 °C from 06:00 to 22:00, 18 °C otherwise.
    fn default() -> Self {
        Schedule {
            utc_offset_h: 0,
            day_start_h: 6,
            day_end_h: 22,
            day_floor_c: 25.0,
            night_floor_c: 18.0,
        }
    }
}

impl Schedule {
    /// Local standard-time hour of day of a UTC instant.
    pub fn local_hour(&self, t_utc: i64) -> u32 {
        ((t_utc + self.utc_offset_h as i64 * 3600).rem_euclid(86_400) / 3600) as u32
    }

    /// The floor [°C] in force during the hour starting at `t_utc`.
    pub fn floor_c(&self, t_utc: i64) -> f64 {
        let h = self.local_hour(t_utc);
        if h >= self.day_start_h && h < self.day_end_h {
            self.day_floor_c
        } else {
            self.night_floor_c
        }
    }

    /// The floor a decision step ending at `end_utc` must hold at every
    /// minute: the higher of the floor in force just before its end and the
    /// one from its end on (the floors change on the hour, so a step that
    /// ends on a fall still holds the day floor to its end).
    pub fn floor_over_step_c(&self, end_utc: i64) -> f64 {
        self.floor_c(end_utc).max(self.floor_c(end_utc - 1))
    }

    pub fn check(&self) -> Result<(), String> {
        if !(-14..=14).contains(&self.utc_offset_h) {
            return Err(format!(
                "schedule.utc_offset_h = {} is outside [-14, 14]",
                self.utc_offset_h
            ));
        }
        if self.day_start_h > 24 || self.day_end_h > 24 || self.day_start_h > self.day_end_h {
            return Err(format!(
                "schedule day hours [{}, {}) are not 0 <= start <= end <= 24",
                self.day_start_h, self.day_end_h
            ));
        }
        for (k, v) in [("day_floor_c", self.day_floor_c), ("night_floor_c", self.night_floor_c)] {
            if !v.is_finite() {
                return Err(format!("schedule.{k} is not finite"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_follows_local_standard_time() {
        let s = Schedule {
            utc_offset_h: -5,
            ..Schedule::default()
        };
        let day0 = crate::time::parse_utc("2018-01-01T00:00:00Z").unwrap();
        // 11:00 UTC = 06:00 EST: first day hour; 03:00 UTC = 22:00 EST: night.
        assert_eq!(s.floor_c(day0 + 11 * 3600), 25.0);
        assert_eq!(s.floor_c(day0 + 10 * 3600), 18.0);
        assert_eq!(s.floor_c(day0 + 3 * 3600), 18.0);
        assert_eq!(s.floor_c(day0 + 2 * 3600), 25.0);
    }
}
