//! The one dense matrix product the controller needs (the Riccati iteration
//! of [`crate::estimator`]; the example artifact's model uses it too).

/// A B for row-major `a` (n × k) and `b` (k × m), each entry summed over
/// l = 0..k in order.
pub(crate) fn mat_mul(a: &[Vec<f64>], b: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let (n, k, m) = (a.len(), b.len(), b.first().map_or(0, Vec::len));
    (0..n)
        .map(|i| (0..m).map(|j| (0..k).map(|l| a[i][l] * b[l][j]).sum()).collect())
        .collect()
}
