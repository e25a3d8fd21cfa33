//! Coverage of a set on a season's error samples, with a Clopper–Pearson
//! interval, and the check that the data do not contradict 1 − ε.
//!
//! ## Reference
//! C. J. Clopper, E. S. Pearson, "The use of confidence or fiducial limits
//! illustrated in the case of the binomial", Biometrika 26 (1934) 404–413.

use super::{Check, Coverage, COVERAGE_CONFIDENCE};
use crate::calibrate::log_binomial_upper_tail;

impl std::fmt::Display for Coverage {
    /// `inside/samples = fraction (95 % CI low .. high)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}/{} = {:.4} ({:.0} % CI {:.4} .. {:.4})",
            self.inside,
            self.samples,
            self.fraction,
            100.0 * self.confidence,
            self.ci_low,
            self.ci_high
        )
    }
}

/// Smallest and largest p with the binomial tails at (1 − confidence)/2.
pub fn clopper_pearson(inside: usize, n: usize, confidence: f64) -> (f64, f64) {
    let a = 0.5 * (1.0 - confidence);
    let log_a = a.ln();
    let bisect = |f: &dyn Fn(f64) -> bool| {
        // f is false at 0 and true at 1, monotone in p.
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if f(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        0.5 * (lo + hi)
    };
    // Lower: P(X ≥ inside; p) = a; upper: P(X ≤ inside; p) = a ⇔ P(X ≥ inside+1; p) = 1 − a.
    let low = if inside == 0 {
        0.0
    } else {
        bisect(&|p| log_binomial_upper_tail(n, p, inside) >= log_a)
    };
    let high = if inside == n {
        1.0
    } else {
        bisect(&|p| log_binomial_upper_tail(n, p, inside + 1) >= (1.0 - a).ln())
    };
    (low, high)
}

pub(crate) fn coverage(flags: &[bool]) -> Coverage {
    let n = flags.len();
    let inside = flags.iter().filter(|&&b| b).count();
    let (ci_low, ci_high) = if n == 0 {
        (0.0, 1.0)
    } else {
        clopper_pearson(inside, n, COVERAGE_CONFIDENCE)
    };
    Coverage {
        samples: n,
        inside,
        fraction: if n == 0 { f64::NAN } else { inside as f64 / n as f64 },
        ci_low,
        ci_high,
        confidence: COVERAGE_CONFIDENCE,
    }
}

/// The fewest samples with which [`coverage_check`] can fail at all. With
/// all n samples outside the set the interval's upper end is
/// 1 − (α/2)^{1/n} (α = 1 − [`COVERAGE_CONFIDENCE`]), below 1 − ε only when
/// n > log(α/2) / log ε: with fewer samples the data cannot contradict the
/// guarantee whatever the set does, so the check refuses instead of passing.
/// At the 95 % level: 2 samples for ε = 0.05 or 0.1, 1 for ε = 0.01.
pub fn min_testable_samples(epsilon: f64) -> usize {
    let half_alpha = 0.5 * (1.0 - COVERAGE_CONFIDENCE);
    (half_alpha.ln() / epsilon.ln()).floor() as usize + 1
}

/// The data contradict "P{w ∈ D} ≥ 1 − ε" when even the upper end of the
/// coverage interval lies below 1 − ε. Fewer samples than
/// [`min_testable_samples`] fail the check: no evidence is not a pass.
pub(crate) fn coverage_check(what: &str, c: &Coverage, epsilon: f64) -> Check {
    let target = 1.0 - epsilon;
    let name = format!("coverage of {what} does not contradict P >= 1 - epsilon");
    let needed = min_testable_samples(epsilon);
    if c.samples < needed {
        return check(
            &name,
            false,
            format!(
                "not tested: {} samples, at least {needed} needed for the check to be able to fail \
                 against {target:.4}",
                c.samples
            ),
        );
    }
    let contradicted = c.ci_high < target;
    check(
        &name,
        !contradicted,
        format!(
            "{}/{} inside, {:.0} % interval {:.4} .. {:.4} against {target:.4}{}",
            c.inside,
            c.samples,
            100.0 * c.confidence,
            c.ci_low,
            c.ci_high,
            if contradicted {
                ": the data contradict the guarantee"
            } else {
                ""
            }
        ),
    )
}

pub(crate) fn check(name: &str, ok: bool, detail: String) -> Check {
    Check {
        name: name.to_string(),
        ok,
        detail,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_contradicts_only_when_the_whole_interval_is_below_target() {
        // 90/100 inside: the 95 % interval is about 0.824 .. 0.951.
        let c = coverage(&(0..100).map(|i| i < 90).collect::<Vec<_>>());
        assert!(c.ci_high > 0.95 && c.ci_high < 0.96, "{c:?}");
        assert!(coverage_check("x", &c, 0.05).ok);
        assert!(!coverage_check("x", &c, 0.04).ok);
        let all: Vec<bool> = vec![true; 45];
        assert!(coverage_check("x", &coverage(&all), 0.05).ok);
    }

    #[test]
    fn too_few_samples_are_not_a_pass() {
        // No sample, or one inside: nothing was tested.
        for flags in [&[][..], &[true]] {
            let c = coverage_check("x", &coverage(flags), 0.05);
            assert!(!c.ok && c.detail.starts_with("not tested"), "{c:?}");
        }
        // Two: both outside contradicts 1 − ε (upper end 1 − √0.025 ≈ 0.842),
        // both inside does not.
        assert!(!coverage_check("x", &coverage(&[false, false]), 0.05).ok);
        assert!(coverage_check("x", &coverage(&[true, true]), 0.05).ok);
    }

    #[test]
    fn the_testable_minimum_is_where_the_all_outside_interval_drops_below_target() {
        // By hand: log 0.025 / log ε = 1.231 (ε = 0.05), 1.602 (0.1),
        // 0.801 (0.01), 2.661 (0.25).
        for (epsilon, n) in [(0.05, 2), (0.1, 2), (0.01, 1), (0.25, 3)] {
            assert_eq!(min_testable_samples(epsilon), n, "epsilon {epsilon}");
            // The closed form of the upper end with no sample inside.
            let upper = |n: usize| 1.0 - 0.025f64.powf(1.0 / n as f64);
            assert!(upper(n) < 1.0 - epsilon, "epsilon {epsilon}");
            assert!(n == 1 || upper(n - 1) >= 1.0 - epsilon, "epsilon {epsilon}");
            let all_out = coverage(&vec![false; n]);
            assert!(!coverage_check("x", &all_out, epsilon).detail.starts_with("not tested"));
        }
    }

    #[test]
    fn clopper_pearson_matches_closed_forms() {
        // x = 0: upper = 1 − (a)^{1/n}; x = n: lower = a^{1/n}, a = 0.025.
        let n = 45;
        let (lo, hi) = clopper_pearson(0, n, 0.95);
        assert_eq!(lo, 0.0);
        assert!((hi - (1.0 - 0.025f64.powf(1.0 / n as f64))).abs() < 1e-12);
        let (lo, hi) = clopper_pearson(n, n, 0.95);
        assert_eq!(hi, 1.0);
        assert!((lo - 0.025f64.powf(1.0 / n as f64)).abs() < 1e-12);
        // A textbook value: x = 5 of n = 20, 95 %: (0.0866, 0.4910).
        let (lo, hi) = clopper_pearson(5, 20, 0.95);
        assert!((lo - 0.08657).abs() < 1e-4 && (hi - 0.49105).abs() < 1e-4, "{lo} {hi}");
    }
}
