//! The SVC dual solved as a general QP with clarabel: the independent
//! reference the SMO solver is checked against.
//!
//! min ½ αᵀ(2K)α s.t. Σα = 1 (zero cone), α ≥ 0 and C − α ≥ 0 (non-negative
//! cone), with K = c·11ᵀ − D the WGIK Gram matrix. Unlike SMO this uses the
//! offsets: clarabel needs P = 2K positive semidefinite.
//!
//! Requirements on the problem: K positive semidefinite (WGIK offsets above
//! the spread, see [`super::wgik`]); N small (P is dense, N² entries).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// The QP optimum: α and αᵀDα = c − αᵀKα.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    pub alpha: Vec<f64>,
    pub objective: f64,
}

/// Solve the dual with clarabel; `Err` carries the solver status.
pub fn solve_with_clarabel(dist: &[f64], n: usize, c_box: f64, kernel_offset: f64) -> Result<QpSolution, String> {
    // Upper triangle of P = 2K, column by column.
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            nzval.push(2.0 * (kernel_offset - dist[i * n + j]));
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    let q = vec![0.0; n];
    // Rows: [1ᵀ] = 1; [−I] α ≤ 0; [I] α ≤ C.
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        rowval.extend([0, 1 + j, 1 + n + j]);
        nzval.extend([1.0, -1.0, 1.0]);
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(1 + 2 * n, n, colptr, rowval, nzval);
    let mut b = vec![0.0; 1 + 2 * n];
    b[0] = 1.0;
    for v in &mut b[1 + n..] {
        *v = c_box;
    }
    let cones = [SupportedConeT::ZeroConeT(1), SupportedConeT::NonnegativeConeT(2 * n)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .map_err(|e| format!("clarabel settings: {e}"))?;
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| format!("clarabel setup: {e}"))?;
    solver.solve();
    let status = solver.solution.status;
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(format!("clarabel status {status:?}"));
    }
    let alpha = solver.solution.x.clone();
    let objective = (0..n)
        .map(|i| alpha[i] * (0..n).map(|j| dist[i * n + j] * alpha[j]).sum::<f64>())
        .sum();
    Ok(QpSolution { alpha, objective })
}
