//! One variable's per-lead least-squares problem (the normal equations,
//! solved with faer's LU) and its fitting and validation designs.

use super::*;

/// Which issues a design fits on (the others validate).
pub(super) type InFit<'a> = &'a dyn Fn(i64) -> bool;
/// Per-lead fitting and validation designs of one candidate.
pub(super) type ToDesigns<'a, F> = &'a dyn Fn(&[F], InFit<'_>) -> (Vec<Design>, Vec<Design>);

/// One variable's least-squares problem at one lead.
#[derive(Default)]
pub(super) struct Design {
    /// Row-major regressors.
    x: Vec<f64>,
    y: Vec<f64>,
    pub(super) p: usize,
}

impl Design {
    pub(super) fn new(p: usize) -> Design {
        Design { p, ..Design::default() }
    }

    pub(super) fn push(&mut self, x: &[f64], y: f64) {
        self.x.extend_from_slice(x);
        self.y.push(y);
    }

    pub(super) fn len(&self) -> usize {
        self.y.len()
    }

    /// β minimising ‖Xβ − y‖² from the normal equations (a relative ridge of
    /// 1e-10 of the mean diagonal keeps an all-zero column solvable).
    pub(super) fn solve(&self) -> Vec<f64> {
        let p = self.p;
        let mut xtx = Mat::<f64>::zeros(p, p);
        let mut xty = Mat::<f64>::zeros(p, 1);
        for (row, &y) in self.x.chunks_exact(p).zip(&self.y) {
            for i in 0..p {
                xty[(i, 0)] += row[i] * y;
                for j in 0..p {
                    xtx[(i, j)] += row[i] * row[j];
                }
            }
        }
        let trace: f64 = (0..p).map(|i| xtx[(i, i)]).sum();
        let ridge = 1e-10 * (trace / p as f64).max(1e-300);
        for i in 0..p {
            xtx[(i, i)] += ridge;
        }
        let beta = xtx.partial_piv_lu().solve(&xty);
        (0..p).map(|i| beta[(i, 0)]).collect()
    }

    pub(super) fn rmse(&self, beta: &[f64], clip_at_zero: bool) -> f64 {
        if self.y.is_empty() {
            return f64::NAN;
        }
        let sse: f64 = self
            .x
            .chunks_exact(self.p)
            .zip(&self.y)
            .map(|(row, &y)| {
                let f: f64 = row.iter().zip(beta).map(|(a, b)| a * b).sum();
                let f = if clip_at_zero { f.max(0.0) } else { f };
                (y - f).powi(2)
            })
            .sum();
        (sse / self.y.len() as f64).sqrt()
    }
}

/// Which variable a design is for.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Variable {
    Temp,
    Solar,
}

/// Per-lead designs of one variable and candidate, split into fitting and
/// validation hours (`split = None`: everything fits).
pub(super) fn designs(
    issues: &[&Issue],
    variable: Variable,
    temp: &[TempFeature],
    solar: &[SolarFeature],
    options: &MosOptions,
    location: (f64, f64),
    in_fit: InFit<'_>,
) -> (Vec<Design>, Vec<Design>) {
    let h = options.horizon;
    let p = if variable == Variable::Temp {
        temp.len()
    } else {
        solar.len()
    };
    let mut fit: Vec<Design> = (0..h).map(|_| Design::new(p)).collect();
    let mut val: Vec<Design> = (0..h).map(|_| Design::new(p)).collect();
    let mut x = Vec::with_capacity(p);
    for issue in issues {
        let (Some((t_obs, g_obs)), Some(last_t), Some(last_g)) =
            (&issue.truth, issue.measured.temp_c, issue.measured.ghi_w_m2)
        else {
            continue;
        };
        let t = issue.time_utc;
        let target = if in_fit(t) { &mut fit } else { &mut val };
        for k in 0..h {
            match variable {
                Variable::Temp => {
                    temp_regressors(temp, t, k, issue.provider_temp_c[k], last_t, location, &mut x);
                    target[k].push(&x, t_obs[k]);
                }
                Variable::Solar => {
                    // Hours without sun carry all-zero regressors and a zero
                    // forecast: they neither fit nor score.
                    if clear_sky_of_hour(t + k as i64 * HOUR_S, location.0, location.1) <= 0.0 {
                        continue;
                    }
                    let at = SolarLead {
                        time_utc: t,
                        lead: k,
                        provider_w_m2: issue.provider_ghi_w_m2[k],
                        ghi_before_w_m2: last_g,
                    };
                    solar_regressors(solar, at, location, options.floor_w_m2, &mut x);
                    target[k].push(&x, g_obs[k]);
                }
            }
        }
    }
    (fit, val)
}
