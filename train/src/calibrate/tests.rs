//! The calibration rule against direct binomial sums and hand counts, and
//! the split's spacing and determinism.

use super::*;

/// P(X ≥ k) by direct summation with exact binomial coefficients (small n).
fn upper_tail_direct(n: usize, p: f64, k: usize) -> f64 {
    let mut total = 0.0;
    for i in k..=n {
        let mut c = 1.0_f64;
        for j in 0..i {
            c = c * (n - j) as f64 / (j + 1) as f64;
        }
        total += c * p.powi(i as i32) * (1.0 - p).powi((n - i) as i32);
    }
    total
}

#[test]
fn log_tail_matches_direct_sum_for_small_n() {
    for &n in &[1usize, 5, 20, 45, 60] {
        for &p in &[0.5, 0.9, 0.95] {
            for k in 0..=n + 1 {
                let direct = upper_tail_direct(n, p, k);
                let ours = log_binomial_upper_tail(n, p, k).exp();
                assert!(
                    (direct - ours).abs() <= 1e-12 * direct.max(1e-300) + 1e-300,
                    "n {n} p {p} k {k}"
                );
            }
        }
    }
}

#[test]
fn paper_setting_uses_the_maximum() {
    // 45 ≥ log 0.1 / log 0.95 = 44.89: P(X ≥ 45) = 0.95^45 = 0.0994 ≤ 0.1.
    assert_eq!(order_statistic_k(45, 0.05, 0.10), Ok(45));
    let err = order_statistic_k(44, 0.05, 0.10).unwrap_err();
    assert!(
        matches!(err, CalibrationError::TooFewCalibration { n_calib: 44, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("44.89"), "{err}");
}

#[test]
fn k_is_the_smallest_satisfying_the_rule_small_n() {
    for &n in &[45usize, 50, 60, 100, 150] {
        for &(eps, beta) in &[(0.05, 0.1), (0.1, 0.1), (0.2, 0.05), (0.3, 0.1)] {
            let k = order_statistic_k(n, eps, beta).unwrap();
            let p = 1.0 - eps;
            // P(X ≤ k−1) = 1 − P(X ≥ k), by direct summation.
            assert!(
                1.0 - upper_tail_direct(n, p, k) >= 1.0 - beta - 1e-12,
                "n {n} eps {eps}"
            );
            if k > 1 {
                assert!(
                    1.0 - upper_tail_direct(n, p, k - 1) < 1.0 - beta,
                    "n {n} eps {eps}: k-1 also works"
                );
            }
        }
    }
}

#[test]
fn large_n_has_no_overflow_and_agrees_with_the_normal_quantile() {
    // n = 5000: the direct binomial coefficients overflow f64 (C(5000, 2500) ~ 1e1503).
    let (n, eps, beta) = (5000usize, 0.05, 0.10);
    let k = order_statistic_k(n, eps, beta).unwrap();
    let p = 1.0 - eps;
    assert!(log_binomial_upper_tail(n, p, k) <= beta.ln());
    assert!(log_binomial_upper_tail(n, p, k - 1) > beta.ln());
    // Normal approximation with continuity correction: k−1 ≈ np + z σ − 0.5, z_{0.9} = 1.2816.
    let sigma = (n as f64 * p * eps).sqrt();
    let approx = n as f64 * p + 1.2816 * sigma + 0.5;
    assert!((k as f64 - approx).abs() <= 3.0, "k {k} vs normal {approx}");
    // Independent formulation: the tail from the lower side in log space.
    let mut log_pmf = n as f64 * eps.ln();
    let mut lower = log_pmf; // log P(X ≤ 0)
    for i in 1..k {
        log_pmf += ((n - i + 1) as f64).ln() - (i as f64).ln() + p.ln() - eps.ln();
        lower = log_add(lower, log_pmf);
    }
    let cdf = lower.exp();
    assert!(cdf >= 1.0 - beta && cdf - (1.0 - beta) < 0.02, "P(X <= k-1) = {cdf}");
}

/// Non-negative integer, little-endian base-2³² limbs: just enough to
/// sum binomial terms exactly (no floating point, no logarithms).
#[derive(Debug, Clone, PartialEq, Eq)]
struct Big(Vec<u32>);

impl Big {
    fn from_u64(v: u64) -> Big {
        let mut b = Big(vec![v as u32, (v >> 32) as u32]);
        b.trim();
        b
    }
    fn trim(&mut self) {
        while self.0.last() == Some(&0) {
            self.0.pop();
        }
    }
    fn mul_small(&self, m: u32) -> Big {
        let mut carry = 0u64;
        let mut out = Vec::with_capacity(self.0.len() + 1);
        for &limb in &self.0 {
            let v = limb as u64 * m as u64 + carry;
            out.push(v as u32);
            carry = v >> 32;
        }
        out.push(carry as u32);
        let mut b = Big(out);
        b.trim();
        b
    }
    /// Quotient and remainder of the division by a small divisor.
    fn div_small(&self, d: u32) -> (Big, u32) {
        let mut rem = 0u64;
        let mut out = vec![0u32; self.0.len()];
        for i in (0..self.0.len()).rev() {
            let cur = (rem << 32) | self.0[i] as u64;
            out[i] = (cur / d as u64) as u32;
            rem = cur % d as u64;
        }
        let mut b = Big(out);
        b.trim();
        (b, rem as u32)
    }
    fn add(&self, other: &Big) -> Big {
        let n = self.0.len().max(other.0.len());
        let mut out = Vec::with_capacity(n + 1);
        let mut carry = 0u64;
        for i in 0..n {
            let v = *self.0.get(i).unwrap_or(&0) as u64 + *other.0.get(i).unwrap_or(&0) as u64 + carry;
            out.push(v as u32);
            carry = v >> 32;
        }
        out.push(carry as u32);
        let mut b = Big(out);
        b.trim();
        b
    }
    fn pow_small(base: u32, e: usize) -> Big {
        (0..e).fold(Big::from_u64(1), |acc, _| acc.mul_small(base))
    }
}

impl PartialOrd for Big {
    fn partial_cmp(&self, other: &Big) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Big {
    fn cmp(&self, other: &Big) -> std::cmp::Ordering {
        self.0
            .len()
            .cmp(&other.0.len())
            .then_with(|| self.0.iter().rev().cmp(other.0.iter().rev()))
    }
}

/// A probability as a ratio of small integers.
#[derive(Debug, Clone, Copy)]
struct Ratio {
    num: u32,
    den: u32,
}

impl Ratio {
    fn value(self) -> f64 {
        self.num as f64 / self.den as f64
    }
}

/// k* by brute force in exact integer arithmetic, independent of the
/// log-space code: with 1 − ε = a/m, ε = b/m and β = r/s,
/// P(X ≥ k) ≤ β ⇔ s · Σ_{i≥k} C(n, i) aⁱ b^{n−i} ≤ r · mⁿ. The terms come
/// from T_n = aⁿ downwards by T_{i−1} = T_i · i · b / ((n − i + 1) · a),
/// each division exact (asserted), and Σ_i T_i = mⁿ is asserted too.
/// `None` when even k = n fails (the rule refuses).
fn k_star_exact(n: usize, eps: Ratio, beta: Ratio) -> Option<usize> {
    let (m, b) = (eps.den, eps.num);
    let a = m - b;
    let mut term = Big::pow_small(a, n);
    let bound = Big::pow_small(m, n).mul_small(beta.num);
    let mut tail = Big::from_u64(0);
    let mut total = Big::from_u64(0);
    let mut k = None;
    for i in (1..=n).rev() {
        tail = tail.add(&term);
        total = total.add(&term);
        // The tail grows as k falls: stop extending k* at the first failure.
        if (k == Some(i + 1) || (k.is_none() && i == n)) && tail.mul_small(beta.den) <= bound {
            k = Some(i);
        }
        // T_{i−1} from T_i.
        let (q, r1) = term.mul_small(i as u32).mul_small(b).div_small((n - i + 1) as u32);
        assert_eq!(r1, 0, "C(n, i) recurrence not exact at n {n} i {i}");
        let (q, r2) = q.div_small(a);
        assert_eq!(r2, 0, "power recurrence not exact at n {n} i {i}");
        term = q;
    }
    // term is now T_0 = bⁿ.
    assert_eq!(term, Big::pow_small(b, n));
    assert_eq!(
        total.add(&term),
        Big::pow_small(m, n),
        "binomial terms do not sum to mⁿ"
    );
    k
}

/// (ε, β) pairs as exact ratios; the first is the paper's (0.05, 0.10).
const LEVELS: [(Ratio, Ratio); 6] = [
    (Ratio { num: 1, den: 20 }, Ratio { num: 1, den: 10 }),
    (Ratio { num: 1, den: 10 }, Ratio { num: 1, den: 20 }),
    (Ratio { num: 1, den: 100 }, Ratio { num: 1, den: 20 }),
    (Ratio { num: 1, den: 5 }, Ratio { num: 1, den: 100 }),
    (Ratio { num: 1, den: 20 }, Ratio { num: 1, den: 100 }),
    (Ratio { num: 3, den: 10 }, Ratio { num: 1, den: 10 }),
];

#[test]
fn order_statistic_matches_exact_integer_brute_force() {
    let mut refused = 0;
    for &n in &[45usize, 46, 100, 1000] {
        for &(eps, beta) in &LEVELS {
            let exact = k_star_exact(n, eps, beta);
            let ours = order_statistic_k(n, eps.value(), beta.value());
            println!(
                "N {n:>4} eps {:.2} beta {:.2}: exact k* {exact:?}, rule {ours:?}",
                eps.value(),
                beta.value()
            );
            match (exact, &ours) {
                (Some(k), Ok(kk)) => assert_eq!(k, *kk, "n {n} eps {eps:?} beta {beta:?}"),
                (None, Err(CalibrationError::TooFewCalibration { n_calib, .. })) => {
                    assert_eq!(*n_calib, n);
                    refused += 1;
                }
                _ => panic!("n {n} eps {eps:?} beta {beta:?}: exact {exact:?}, ours {ours:?}"),
            }
        }
    }
    // (0.01, 0.05) needs 298.07 samples, (0.05, 0.01) needs 89.78: both
    // refuse N = 45 and 46, the first also N = 100.
    assert_eq!(refused, 5);
    // The paper's setting: the maximum for 45 and 46, an inner order statistic after.
    let paper = LEVELS[0];
    assert_eq!(k_star_exact(45, paper.0, paper.1), Some(45));
    assert_eq!(k_star_exact(46, paper.0, paper.1), Some(46));
    assert!(k_star_exact(100, paper.0, paper.1).unwrap() < 100);
    assert!(k_star_exact(1000, paper.0, paper.1).unwrap() < 1000);
}

#[test]
fn refusal_edge_is_log_beta_over_log_one_minus_epsilon() {
    for &(eps, beta) in &LEVELS {
        let needed = beta.value().ln() / (1.0 - eps.value()).ln();
        let first = needed.ceil() as usize;
        // Exactly at the edge: (1−ε)ⁿ ≤ β first holds at n = ⌈needed⌉.
        assert!(k_star_exact(first, eps, beta).is_some(), "{eps:?} {beta:?} at {first}");
        assert!(
            k_star_exact(first - 1, eps, beta).is_none(),
            "{eps:?} {beta:?} at {}",
            first - 1
        );
        assert!(order_statistic_k(first, eps.value(), beta.value()).is_ok());
        match order_statistic_k(first - 1, eps.value(), beta.value()) {
            Err(CalibrationError::TooFewCalibration {
                n_calib,
                needed: reported,
                ..
            }) => {
                assert_eq!(n_calib, first - 1);
                assert!((reported - needed).abs() < 1e-12);
            }
            other => panic!("{eps:?} {beta:?}: N = {} accepted: {other:?}", first - 1),
        }
    }
    assert!(matches!(
        order_statistic_k(0, 0.05, 0.1),
        Err(CalibrationError::TooFewCalibration { .. })
    ));
    assert!(matches!(
        order_statistic_k(45, 0.0, 0.1),
        Err(CalibrationError::BadLevels { .. })
    ));
    assert!(matches!(
        order_statistic_k(45, 0.05, 1.0),
        Err(CalibrationError::BadLevels { .. })
    ));
}

#[test]
fn theta_for_reads_the_order_statistic() {
    let scores: Vec<f64> = (1..=100).map(|v| v as f64).collect();
    let (theta, k) = theta_for(&scores, 0.05, 0.10).unwrap();
    assert_eq!(theta, k as f64);
    let (theta_30, _) = theta_for(&scores, 0.30, 0.10).unwrap();
    assert!(theta_30 < theta);
}

fn season(hours: i64) -> Vec<i64> {
    let t0 = 1_483_228_800; // 2017-01-01T00:00Z
    (0..hours).map(|i| t0 + 3600 * i).collect()
}

#[test]
fn fixed_split_is_spaced_disjoint_and_seeded() {
    let hours = season(181 * 24);
    let s = split(&hours, CalibrationDesign::Fixed(45), 5, 1000, 42).unwrap();
    assert_eq!(s.calib.len(), 45);
    assert_eq!(s.train.len(), 1000);
    for w in s.calib.windows(2) {
        assert!(hours[w[1]] - hours[w[0]] >= CALIB_SPACING_S);
    }
    for &t in &s.train {
        for &c in &s.calib {
            assert!((hours[t] - hours[c]).abs() >= 5 * 3600, "train {t} overlaps calib {c}");
        }
    }
    assert_eq!(s, split(&hours, CalibrationDesign::Fixed(45), 5, 1000, 42).unwrap());
    assert_ne!(s, split(&hours, CalibrationDesign::Fixed(45), 5, 1000, 43).unwrap());
    // Without subsampling: everything except 45 windows of 2H−1 = 9 hours.
    let full = split(&hours, CalibrationDesign::Fixed(45), 5, usize::MAX, 42).unwrap();
    assert_eq!(full.train.len(), hours.len() - 45 * 9);
}

#[test]
fn daily_split_visits_every_hour_of_day() {
    let mut hours = season(181 * 24);
    hours.retain(|t| (t / 3600) % 97 != 0); // some missing hours
    let s = split(&hours, CalibrationDesign::Daily, 5, usize::MAX, 1).unwrap();
    assert!(s.calib.len() > 160, "{}", s.calib.len());
    let mut seen = [0usize; 24];
    for w in s.calib.windows(2) {
        assert!(hours[w[1]] - hours[w[0]] >= CALIB_SPACING_S);
    }
    for &c in &s.calib {
        seen[((hours[c] / 3600) % 24) as usize] += 1;
    }
    assert!(seen.iter().all(|&v| v >= 5), "{seen:?}");
}

#[test]
fn too_dense_request_is_refused() {
    let hours = season(10 * 24);
    let err = split(&hours, CalibrationDesign::Fixed(45), 5, 1000, 0).unwrap_err();
    assert!(matches!(
        err,
        CalibrationError::NotEnoughSpacedSamples { wanted: 45, .. }
    ));
}
