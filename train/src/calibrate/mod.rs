//! Training–calibration split and the order-statistic rule for θ
//! (ARCHITECTURE §4.2): θ = the k*-th smallest of N_calib calibration scores
//! f(w_c), k* = min { k : P(Binomial(N_calib, 1 − ε) ≤ k − 1) ≥ 1 − β }.
//!
//! Then P_D{ P{w ∈ D} ≥ 1 − ε } ≥ 1 − β, D = {u : f(u) ≤ θ}, for any f
//! fitted on other data, provided the calibration errors are independent
//! draws from the distribution of the errors the set will face. Samples
//! are drawn at least 24 h apart because neighbouring hourly windows
//! overlap, and every training window that overlaps a calibration window
//! (|t − t_c| < H) is dropped, so f never saw the calibration data.
//!
//! Requirements on the problem: 0 < ε < 1, 0 < β < 1 and
//! N_calib ≥ log β / log(1 − ε) (otherwise even the maximum score is not
//! enough and the rule refuses); the binomial is evaluated exactly in log
//! space, so any N_calib works.
//!
//! ## Reference
//! L. J. Hong, Z. Huang, H. Lam, "Learning-based robust optimization:
//! procedures and statistical guarantees", Management Science 67 (2021)
//! 3447–3467 (Theorem 1, the order-statistic rule).
//! W.-H. Chen, F. You, "Efficient greenhouse temperature control with
//! data-driven robust model predictive control", Eq. (9) (θ = max score).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Minimum spacing of calibration decision hours [s].
pub const CALIB_SPACING_S: i64 = 24 * 3600;
/// Stride of the `daily` calibration design [s]: 25 h, so samples are more
/// than 24 h apart and the hour of day advances by one each time (every
/// hour of day equally often; one sample on 24 of every 25 days).
pub const DAILY_STRIDE_S: i64 = 25 * 3600;

/// Why calibration cannot proceed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("epsilon = {epsilon} and beta = {beta} must both lie in (0, 1)")]
    BadLevels { epsilon: f64, beta: f64 },
    #[error(
        "N_calib = {n_calib} calibration samples cannot give P(P(w in D) >= 1 - {epsilon}) >= 1 - {beta}: \
         it needs N_calib >= log(beta)/log(1-epsilon) = {needed:.2}"
    )]
    TooFewCalibration {
        n_calib: usize,
        epsilon: f64,
        beta: f64,
        needed: f64,
    },
    #[error(
        "only {found} decision hours at least 24 h apart could be drawn from {available} samples, {wanted} wanted"
    )]
    NotEnoughSpacedSamples {
        wanted: usize,
        found: usize,
        available: usize,
    },
    #[error("no training samples are left after removing the calibration windows")]
    NoTrainingSamples,
}

/// How the calibration samples are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationDesign {
    /// `n` hours drawn at random (seeded), pairwise at least 24 h apart.
    Fixed(usize),
    /// A 25-hour systematic sample from a seeded start (see [`DAILY_STRIDE_S`]).
    Daily,
}

/// Indices (into the season's decision hours) of the two parts, each ascending.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Split {
    pub train: Vec<usize>,
    pub calib: Vec<usize>,
}

/// log(e^a + e^b) without overflow.
fn log_add(a: f64, b: f64) -> f64 {
    if a == f64::NEG_INFINITY {
        return b;
    }
    let (hi, lo) = if a > b { (a, b) } else { (b, a) };
    hi + (lo - hi).exp().ln_1p()
}

/// log P(X ≥ k) for X ~ Binomial(n, p), summed in log space from the top.
pub fn log_binomial_upper_tail(n: usize, p: f64, k: usize) -> f64 {
    if k == 0 {
        return 0.0;
    }
    if k > n {
        return f64::NEG_INFINITY;
    }
    // log pmf(n) = n log p; pmf(i−1)/pmf(i) = i/(n−i+1) · (1−p)/p.
    let ratio = (1.0 - p).ln() - p.ln();
    let mut log_pmf = n as f64 * p.ln();
    let mut tail = log_pmf;
    for i in (k + 1..=n).rev() {
        log_pmf += (i as f64).ln() - ((n - i + 1) as f64).ln() + ratio;
        tail = log_add(tail, log_pmf);
    }
    tail
}

/// k* (1-based) for `n_calib` scores, or the refusal when no k works.
pub fn order_statistic_k(n_calib: usize, epsilon: f64, beta: f64) -> Result<usize, CalibrationError> {
    if !(epsilon > 0.0 && epsilon < 1.0 && beta > 0.0 && beta < 1.0) {
        return Err(CalibrationError::BadLevels { epsilon, beta });
    }
    let needed = beta.ln() / (1.0 - epsilon).ln();
    let p = 1.0 - epsilon;
    let log_beta = beta.ln();
    // P(X ≤ k−1) ≥ 1−β ⇔ P(X ≥ k) ≤ β; the tail falls with k, so bisect.
    if n_calib == 0 || log_binomial_upper_tail(n_calib, p, n_calib) > log_beta {
        return Err(CalibrationError::TooFewCalibration {
            n_calib,
            epsilon,
            beta,
            needed,
        });
    }
    let (mut lo, mut hi) = (1usize, n_calib);
    while lo < hi {
        let mid = (lo + hi) / 2;
        if log_binomial_upper_tail(n_calib, p, mid) <= log_beta {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    Ok(lo)
}

/// θ and k* for another (ε, β) from the kept, ascending calibration scores.
pub fn theta_for(sorted_scores: &[f64], epsilon: f64, beta: f64) -> Result<(f64, usize), CalibrationError> {
    let k = order_statistic_k(sorted_scores.len(), epsilon, beta)?;
    Ok((sorted_scores[k - 1], k))
}

/// The guarantee of one set, as a sentence for reports.
pub fn guarantee_statement(set: &str, n_calib: usize, k: usize, epsilon: f64, beta: f64) -> String {
    format!(
        "{set}: theta is the {k}-th smallest of {n_calib} calibration scores, so \
         P_D{{ P{{w_{set} in D_{set}}} >= {:.4} }} >= {:.4}",
        1.0 - epsilon,
        1.0 - beta
    )
}

/// The joint statement for D_amb × D_sol by the union bound.
pub fn joint_guarantee_statement(epsilon_amb: f64, epsilon_sol: f64, beta_amb: f64, beta_sol: f64) -> String {
    format!(
        "joint: by the union bound, P{{w in D_ambient x D_solar}} >= {:.4} holds with probability >= {:.4} \
         (each set's guarantee holds separately; nothing is claimed about their dependence)",
        1.0 - epsilon_amb - epsilon_sol,
        (1.0 - beta_amb - beta_sol).max(0.0)
    )
}

/// Uniform integer in [0, n) by rejection (no modulo bias).
fn below(rng: &mut ChaCha8Rng, n: usize) -> usize {
    let n = n as u64;
    let zone = u64::MAX - u64::MAX % n;
    loop {
        let v = rng.next_u64();
        if v < zone {
            return (v % n) as usize;
        }
    }
}

/// Fisher–Yates with [`below`]: fixed by the seed, independent of `rand`'s
/// own shuffle algorithm.
fn shuffle(rng: &mut ChaCha8Rng, v: &mut [usize]) {
    for i in (1..v.len()).rev() {
        let j = below(rng, i + 1);
        v.swap(i, j);
    }
}

/// Split the season's decision hours (ascending Unix s) into training and
/// calibration (ARCHITECTURE §4.2). The same seed gives the same split.
pub fn split(
    hours_utc: &[i64],
    design: CalibrationDesign,
    horizon: usize,
    max_train: usize,
    seed: u64,
) -> Result<Split, CalibrationError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut calib: Vec<usize> = match design {
        CalibrationDesign::Fixed(n) => {
            let mut order: Vec<usize> = (0..hours_utc.len()).collect();
            shuffle(&mut rng, &mut order);
            let mut chosen: Vec<usize> = Vec::with_capacity(n);
            for &i in &order {
                if chosen.len() == n {
                    break;
                }
                if chosen
                    .iter()
                    .all(|&c| (hours_utc[c] - hours_utc[i]).abs() >= CALIB_SPACING_S)
                {
                    chosen.push(i);
                }
            }
            if chosen.len() < n {
                return Err(CalibrationError::NotEnoughSpacedSamples {
                    wanted: n,
                    found: chosen.len(),
                    available: hours_utc.len(),
                });
            }
            chosen
        }
        CalibrationDesign::Daily => {
            let (Some(&first), Some(&last)) = (hours_utc.first(), hours_utc.last()) else {
                return Err(CalibrationError::NotEnoughSpacedSamples {
                    wanted: 1,
                    found: 0,
                    available: 0,
                });
            };
            let mut t = first + 3600 * below(&mut rng, (DAILY_STRIDE_S / 3600) as usize) as i64;
            let mut chosen = Vec::new();
            while t <= last {
                // A missing hour (no forecast or observation) is skipped, not moved.
                if let Ok(i) = hours_utc.binary_search(&t) {
                    chosen.push(i);
                }
                t += DAILY_STRIDE_S;
            }
            chosen
        }
    };
    calib.sort_unstable();
    let h = horizon as i64 * 3600;
    let mut train: Vec<usize> = (0..hours_utc.len())
        .filter(|&i| {
            let t = hours_utc[i];
            // Calibration hours are sorted: only the nearest two can be within H.
            let p = calib.partition_point(|&c| hours_utc[c] < t);
            let near = |c: usize| (hours_utc[c] - t).abs() < h;
            !(p < calib.len() && near(calib[p]) || p > 0 && near(calib[p - 1]))
        })
        .collect();
    if train.is_empty() {
        return Err(CalibrationError::NoTrainingSamples);
    }
    if train.len() > max_train {
        shuffle(&mut rng, &mut train);
        train.truncate(max_train);
        train.sort_unstable();
    }
    Ok(Split { train, calib })
}

#[cfg(test)]
mod tests;
