//! The identification as argmin sees it: the parameters' coordinates →
//! the stacked 1..H-step air-temperature errors of every planned window
//! (then, on a pipe-heated greenhouse, its 1..H-step water errors times the
//! pipe weight), their half sum of squares, its gradient and the
//! Gauss–Newton Hessian.

use super::*;

/// The last Jacobian: (z, residuals, J rows).
pub(super) type JacobianAt = (Vec<f64>, Vec<f64>, Vec<Vec<f64>>);

pub(super) struct FitProblem<'a> {
    pub(super) base: &'a GreenhouseSpec,
    pub(super) params: &'a [Param],
    pub(super) log: &'a GreenhouseLog,
    pub(super) rules: WindowRules,
    pub(super) plan: &'a WindowPlan,
    pub(super) noise: NoiseAssumptions,
    /// Weight of the water's errors (the crate docs: the ratio of the air's
    /// and the water's innovation std at the start spec); unused without `pipe_c`.
    pub(super) pipe_weight: f64,
    pub(super) cache: Mutex<Option<JacobianAt>>,
}

impl FitProblem<'_> {
    /// Residuals, window by window: H of the air, then (with `pipe_c`) H of
    /// the water times the pipe weight; 0 where a lead has no target.
    pub(super) fn residuals(&self, z: &[f64]) -> Result<Vec<f64>, IdentifyError> {
        let spec = spec_at(self.base, self.params, z);
        let windows = spec_windows(&spec, self.log, &self.rules, self.plan, &self.noise)?;
        debug_assert_eq!(windows.len(), self.plan.windows.len());
        Ok(windows
            .iter()
            .flat_map(|w| {
                let air = w.errors.iter().map(|e| e.unwrap_or(0.0));
                air.chain(w.pipe_errors.iter().map(|e| self.pipe_weight * e.unwrap_or(0.0)))
            })
            .collect())
    }

    /// Residuals and Jacobian rows (one per residual) at `z`.
    pub(super) fn jacobian(&self, z: &[f64]) -> Result<(Vec<f64>, Vec<Vec<f64>>), IdentifyError> {
        if let Some((cz, r, j)) = &*self.cache.lock().expect("cache lock") {
            if cz.as_slice() == z {
                return Ok((r.clone(), j.clone()));
            }
        }
        let r = self.residuals(z)?;
        let p = z.len();
        let mut j = vec![vec![0.0; p]; r.len()];
        for c in 0..p {
            let mut zp = z.to_vec();
            let mut zm = z.to_vec();
            zp[c] += FD_STEP;
            zm[c] -= FD_STEP;
            let rp = self.residuals(&zp)?;
            let rm = self.residuals(&zm)?;
            for (row, (a, b)) in j.iter_mut().zip(rp.iter().zip(&rm)) {
                row[c] = (a - b) / (2.0 * FD_STEP);
            }
        }
        *self.cache.lock().expect("cache lock") = Some((z.to_vec(), r.clone(), j.clone()));
        Ok((r, j))
    }
}

pub(super) fn half_sum_sq(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

impl CostFunction for FitProblem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, z: &Self::Param) -> Result<f64, argmin::core::Error> {
        // A step into parameters that give no model is a step the trust region rejects.
        Ok(self.residuals(z).map_or(f64::INFINITY, |r| half_sum_sq(&r)))
    }
}

impl Gradient for FitProblem<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, z: &Self::Param) -> Result<Vec<f64>, argmin::core::Error> {
        let (r, j) = self.jacobian(z)?;
        let mut g = vec![0.0; z.len()];
        for (ri, row) in r.iter().zip(&j) {
            for (gc, jc) in g.iter_mut().zip(row) {
                *gc += jc * ri;
            }
        }
        Ok(g)
    }
}

impl Hessian for FitProblem<'_> {
    type Param = Vec<f64>;
    type Hessian = Vec<Vec<f64>>;

    fn hessian(&self, z: &Self::Param) -> Result<Vec<Vec<f64>>, argmin::core::Error> {
        let (_, j) = self.jacobian(z)?;
        Ok(gram(&j))
    }
}
