use super::*;

/// P(Bin(n, p) ≤ m) by direct summation in f64 (small n only).
fn cdf(n: usize, p: f64, m: usize) -> f64 {
    let mut c = 1.0f64;
    let mut total = 0.0;
    for j in 0..=m {
        if j > 0 {
            c = c * (n - j + 1) as f64 / j as f64;
        }
        total += c * p.powi(j as i32) * (1.0 - p).powi((n - j) as i32);
    }
    total
}

#[test]
fn frontier_theta_is_the_order_statistic_of_direct_binomial_sums() {
    let scores: Vec<f64> = (1..=45).map(|i| i as f64 * 0.5).collect();
    // The paper's setting: N = 45, ε = 0.05, β = 0.10 → the maximum (k* = 45),
    // since 1 − 0.95^45 = 0.9006 ≥ 0.9.
    assert_eq!(theta_for(&scores, 0.05, 0.10).unwrap(), (22.5, 45));
    for eps in [0.10, 0.20, 0.30] {
        let (theta, k) = theta_for(&scores, eps, 0.10).unwrap();
        assert_eq!(theta, scores[k - 1]);
        assert!(cdf(45, 1.0 - eps, k - 1) >= 0.9, "ε {eps}: k {k}");
        assert!(
            k == 1 || cdf(45, 1.0 - eps, k - 2) < 0.9,
            "ε {eps}: k {k} not the smallest"
        );
    }
    let mut set = SvcSet {
        q: vec![vec![1.0]],
        support_vectors: vec![vec![0.0]],
        alpha: vec![1.0],
        theta: 22.5,
        nu: 0.05,
        l: vec![1.0],
        n_train: 100,
        n_bsv: 1,
        n_calib: 45,
        epsilon: 0.05,
        beta: 0.10,
        calibration_scores: scores.clone(),
        order_statistic_k: 45,
        train_hours_utc: vec![],
        calib_hours_utc: vec![],
        prefixes: vec![],
    };
    retheta(&mut set, "ambient", 0.20).unwrap();
    assert!(set.theta < 22.5 && set.epsilon == 0.20 && set.theta == scores[set.order_statistic_k - 1]);
    set.calibration_scores.swap(0, 1);
    assert!(retheta(&mut set, "ambient", 0.20).is_err());
}

#[test]
fn names_are_the_summary_keys() {
    let n = all_names();
    assert_eq!(n.len(), 41);
    assert_eq!(n[3], "RMPC_0");
    assert_eq!(n[9], "RMPC_6");
    assert_eq!(n[14], "DDRMPC_wide");
    assert_eq!(n[15], "DDRMPC_lead");
    assert_eq!(n[18], "DDRMPC_lead_e30");
    assert_eq!(n[19], "DDRMPC_lead_wide");
    assert_eq!(n[20], "DDRMPC_lcs");
    assert_eq!(n[23], "DDRMPC_lcs_e30");
    assert_eq!(n[24], "DDRMPC_lcs_wide");
    assert_eq!(n[25], "DDRMPC_reg");
    assert_eq!(n[29], "DDRMPC_reg_wide");
    assert_eq!(n.iter().filter(|s| needs_wide(s)).count(), 4);
    assert_eq!(n.iter().filter(|s| needs_regimes(s)).count(), 5);
    let d = default_names();
    let without_regimes: Vec<&String> = d.iter().filter(|s| !needs_regimes(s)).collect();
    assert_eq!(without_regimes.len(), 26, "{d:?}");
    assert!(d.contains(&"DDRMPC".to_string()) && d.contains(&"DDRMPC_lcs_wide".to_string()));
    assert!(d
        .iter()
        .all(|s| !s.starts_with("DDRMPC_lead") && !s.starts_with("DDRMPC_e")));
    assert!(d.iter().all(|s| n.contains(s)));
}
