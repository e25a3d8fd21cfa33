//! The closed loop's progress bar on stderr, drawn by `indicatif`:
//! strategy-hours done out of strategies × hours, the rate, the elapsed time
//! and the ETA. indicatif's stderr target draws only when stderr is a
//! terminal and redraws at most 20 times a second, so a log or a pipe (CI)
//! gets nothing and a terminal is not flooded.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// `simulate [####------------]  25 % 12684/50736 (14 × 3624) 634/s 00:00:20 ETA 1m`
/// (`{per_sec:0}`: the rate with 0 decimals).
const TEMPLATE: &str = "simulate [{bar:16}] {percent:>3} % {pos}/{len} ({msg}) {per_sec:0} {elapsed_precise} ETA {eta}";

/// A progress bar on stderr, silent when stderr is not a terminal.
#[derive(Debug)]
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// Starts the clock; draws only if stderr is a terminal.
    pub fn stderr(strategies: usize, hours: usize) -> Progress {
        Progress::with_target(strategies, hours, ProgressDrawTarget::stderr())
    }

    fn with_target(strategies: usize, hours: usize, target: ProgressDrawTarget) -> Progress {
        let style = ProgressStyle::with_template(TEMPLATE)
            .expect("the progress template is valid")
            .progress_chars("##-");
        let bar = ProgressBar::with_draw_target(Some((strategies * hours) as u64), target)
            .with_style(style)
            .with_message(format!("{strategies} × {hours}"));
        Progress { bar }
    }

    /// `done` strategy-hours finished (clamped to the total).
    pub fn tick(&mut self, done: usize) {
        let total = self.bar.length().unwrap_or(0);
        self.bar.set_position((done as u64).min(total));
    }

    /// Draw the completed bar and leave it on its line.
    pub fn finish(&mut self) {
        self.bar.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_strategy_hours_and_finishes_at_the_total() {
        let mut p = Progress::with_target(14, 3624, ProgressDrawTarget::hidden());
        assert_eq!(p.bar.length(), Some(50_736));
        assert_eq!(p.bar.message(), "14 × 3624");
        p.tick(12_684);
        assert_eq!(p.bar.position(), 12_684);
        // More done than planned is clamped to the total.
        p.tick(60_000);
        assert_eq!(p.bar.position(), 50_736);
        p.tick(3);
        p.finish();
        assert!(p.bar.is_finished());
        assert_eq!(p.bar.position(), 50_736);
    }

    #[test]
    fn the_bar_is_hidden_exactly_when_stderr_is_not_a_terminal() {
        // The harness's capture does not change fd 2: under CI (a pipe) this
        // checks the hidden side, run from a terminal the drawn side.
        let terminal = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let p = Progress::stderr(2, 10);
        assert_eq!(p.bar.is_hidden(), !terminal, "stderr is a terminal: {terminal}");
        // A hidden target stays hidden wherever the test runs.
        assert!(Progress::with_target(2, 10, ProgressDrawTarget::hidden())
            .bar
            .is_hidden());
    }
}
