//! The closed loop's progress line on stderr: strategy-hours done out of
//! strategies × hours, elapsed time and a linear ETA. Drawn only when stderr
//! is a terminal, and redrawn at most every [`MIN_REDRAW`], so a log or a
//! pipe gets nothing and a terminal is not flooded.

use std::io::{IsTerminal, Write as _};
use std::time::{Duration, Instant};

/// Shortest interval between two redraws.
pub const MIN_REDRAW: Duration = Duration::from_millis(250);

// Keeps a full season's line (5-digit counts) under 80 columns.
const BAR_CELLS: usize = 16;

/// `m:ss`, or `h:mm:ss` from an hour on (whole seconds, rounded down).
pub fn format_duration(d: Duration) -> String {
    let s = d.as_secs();
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

/// Time left if the remaining steps go at the average pace so far; `None` before the first step.
pub fn eta(done: usize, total: usize, elapsed: Duration) -> Option<Duration> {
    if done == 0 {
        return None;
    }
    let left = total.saturating_sub(done) as f64;
    Some(Duration::from_secs_f64(elapsed.as_secs_f64() * left / done as f64))
}

/// The progress line for `done` of `strategies × hours` strategy-hours after `elapsed`:
/// `simulate [####------------]  25 % 12684/50736 (14 × 3624) elapsed 0:20 ETA 1:00`.
pub fn format_progress(done: usize, strategies: usize, hours: usize, elapsed: Duration) -> String {
    let total = strategies * hours;
    let done = done.min(total);
    let frac = if total == 0 { 1.0 } else { done as f64 / total as f64 };
    let full = ((frac * BAR_CELLS as f64).floor() as usize).min(BAR_CELLS);
    let bar = "#".repeat(full) + &"-".repeat(BAR_CELLS - full);
    let eta = eta(done, total, elapsed).map_or_else(|| "--:--".to_string(), format_duration);
    format!(
        "simulate [{bar}] {:3} % {done}/{total} ({strategies} × {hours}) elapsed {} ETA {eta}",
        (100.0 * frac).floor() as usize,
        format_duration(elapsed),
    )
}

/// A progress line on stderr, silent when stderr is not a terminal.
#[derive(Debug)]
pub struct Progress {
    enabled: bool,
    strategies: usize,
    hours: usize,
    started: Instant,
    last_draw: Option<Instant>,
}

impl Progress {
    /// Starts the clock; draws only if stderr is a terminal.
    pub fn stderr(strategies: usize, hours: usize) -> Progress {
        Progress {
            enabled: std::io::stderr().is_terminal(),
            strategies,
            hours,
            started: Instant::now(),
            last_draw: None,
        }
    }

    /// Redraw with `done` strategy-hours finished, unless the last redraw was under [`MIN_REDRAW`] ago.
    pub fn tick(&mut self, done: usize) {
        if !self.enabled {
            return;
        }
        let now = Instant::now();
        if self.last_draw.is_some_and(|t| now.duration_since(t) < MIN_REDRAW) {
            return;
        }
        self.last_draw = Some(now);
        self.draw(done);
    }

    /// Draw the completed line and end it.
    pub fn finish(&mut self) {
        if !self.enabled {
            return;
        }
        self.draw(self.strategies * self.hours);
        eprintln!();
        self.enabled = false;
    }

    fn draw(&self, done: usize) {
        let line = format_progress(done, self.strategies, self.hours, self.started.elapsed());
        let mut e = std::io::stderr().lock();
        // \x1b[K clears what a longer previous line left behind.
        let _ = write!(e, "\r{line}\x1b[K");
        let _ = e.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_and_eta() {
        assert_eq!(format_duration(Duration::from_millis(59_999)), "0:59");
        assert_eq!(format_duration(Duration::from_secs(61)), "1:01");
        assert_eq!(format_duration(Duration::from_secs(3 * 3600 + 5 * 60 + 7)), "3:05:07");
        assert_eq!(eta(0, 10, Duration::from_secs(5)), None);
        // 1/4 done in 10 s → 30 s left.
        assert_eq!(eta(25, 100, Duration::from_secs(10)), Some(Duration::from_secs(30)));
        assert_eq!(eta(100, 100, Duration::from_secs(10)), Some(Duration::ZERO));
    }

    #[test]
    fn progress_line_counts_strategy_hours() {
        // 14 strategies × 3624 h = 50736; a quarter done (12684) after 20 s → ETA 60 s.
        let line = format_progress(12_684, 14, 3624, Duration::from_secs(20));
        assert_eq!(
            line,
            "simulate [####------------]  25 % 12684/50736 (14 × 3624) elapsed 0:20 ETA 1:00"
        );
        assert!(line.chars().count() < 80);
        let start = format_progress(0, 2, 10, Duration::ZERO);
        assert!(start.contains("[----------------]   0 % 0/20 (2 × 10)"), "{start}");
        assert!(start.ends_with("elapsed 0:00 ETA --:--"), "{start}");
        // More done than planned (a final tick) is clamped to the total.
        let end = format_progress(25, 2, 10, Duration::from_secs(75));
        assert!(end.contains("[################] 100 % 20/20"), "{end}");
        assert!(end.ends_with("elapsed 1:15 ETA 0:00"), "{end}");
    }
}
