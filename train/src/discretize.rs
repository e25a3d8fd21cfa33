//! exact zero-order-hold discretization $[A, B] = [I, 0] \exp([[A_c, B_c], [0, 0]] \Delta t)$
//!
//! The cover nodes have time constants of minutes and Δt is an hour, so
//! forward Euler would be unstable; the augmented matrix exponential is exact
//! for inputs held constant over the step (ARCHITECTURE §2.2). The exponential uses
//! scaling and squaring with the degree-13 Padé approximant.
//!
//! ## Reference
//! N. J. Higham, "The scaling and squaring method for the matrix exponential
//! revisited", SIAM J. Matrix Anal. Appl. 26(4), 2005, 1179–1193.

use std::path::Path;

use ddrmpc_online::model::{DiscreteModel, V_AMBIENT, V_SOLAR};
use faer::prelude::*;
use faer::{Mat, MatRef, Scale};

use crate::rc::{ContinuousModel, NodeResolution, RcNetwork, IN_AMBIENT, IN_GROUND, IN_HEATING, IN_SOLAR};
use crate::spec::{GreenhouseSpec, SpecError, SpecFile};

/// The controller's sampling time [s].
pub const DT_S: f64 = 3600.0;

/// Disturbance names of v, in `ddrmpc_online::model` order.
pub const DISTURBANCES: [&str; 3] = ["solar", "ambient", "ground"];

/// Higham (2005), Table 2.3: largest ‖A‖₁ for which the [13/13] Padé
/// approximant is accurate to unit roundoff.
const THETA_13: f64 = 5.371_920_351_148_152;

/// Higham (2005), eq. (2.2)–(2.3): numerator coefficients of the [13/13] Padé approximant.
const PADE_13: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Spec(#[from] SpecError),
    #[error("eigenvalues of the discrete A did not converge")]
    Eigen,
    #[error("the discrete model is invalid: {0}")]
    Invalid(String),
}

/// Operator 1-norm: largest absolute column sum.
pub fn norm_1(a: MatRef<'_, f64>) -> f64 {
    (0..a.ncols())
        .map(|j| (0..a.nrows()).map(|i| a[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

fn combine(terms: &[(f64, &Mat<f64>)]) -> Mat<f64> {
    let (r, c) = (terms[0].1.nrows(), terms[0].1.ncols());
    Mat::from_fn(r, c, |i, j| terms.iter().map(|(k, m)| k * m[(i, j)]).sum())
}

/// e^A by scaling and squaring with the [13/13] Padé approximant (Higham 2005, Alg. 2.3
/// with m = 13 always, which is at least as accurate as the lower degrees).
#[track_caller]
pub fn expm(a: MatRef<'_, f64>) -> Mat<f64> {
    let n = a.nrows();
    assert_eq!(n, a.ncols(), "expm needs a square matrix");
    let norm = norm_1(a);
    assert!(norm.is_finite(), "expm of a matrix with non-finite entries");
    let s = if norm > THETA_13 {
        (norm / THETA_13).log2().ceil() as i32
    } else {
        0
    };
    let a = Scale(0.5f64.powi(s)) * a;
    let id = Mat::<f64>::identity(n, n);
    let a2 = &a * &a;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let b = &PADE_13;
    let u_high = combine(&[(b[13], &a6), (b[11], &a4), (b[9], &a2)]);
    let u_low = combine(&[(b[7], &a6), (b[5], &a4), (b[3], &a2), (b[1], &id)]);
    let u = &a * (&a6 * &u_high + u_low);
    let v_high = combine(&[(b[12], &a6), (b[10], &a4), (b[8], &a2)]);
    let v_low = combine(&[(b[6], &a6), (b[4], &a4), (b[2], &a2), (b[0], &id)]);
    let v = &a6 * &v_high + v_low;
    let numerator = &v + &u;
    let denominator = &v - &u;
    let mut r = denominator.partial_piv_lu().solve(&numerator);
    for _ in 0..s {
        r = &r * &r;
    }
    r
}

pub fn to_mat(rows: &[Vec<f64>]) -> Mat<f64> {
    let ncols = rows.first().map_or(0, Vec::len);
    Mat::from_fn(rows.len(), ncols, |i, j| rows[i][j])
}

pub fn to_rows(m: MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// ZOH over `dt_s`: returns (A, B) with B's columns in the order of the
/// continuous inputs (heating, solar, ambient, ground).
pub fn zoh(a_c: MatRef<'_, f64>, b_c: MatRef<'_, f64>, dt_s: f64) -> (Mat<f64>, Mat<f64>) {
    let (n, m) = (a_c.nrows(), b_c.ncols());
    let aug = Mat::from_fn(n + m, n + m, |i, j| {
        if i >= n {
            0.0
        } else if j < n {
            a_c[(i, j)] * dt_s
        } else {
            b_c[(i, j - n)] * dt_s
        }
    });
    let e = expm(aug.as_ref());
    (e.submatrix(0, 0, n, n).to_owned(), e.submatrix(0, n, n, m).to_owned())
}

/// The controller's discrete model: b_u in K per W, b_v columns (solar,
/// ambient, ground), b_w columns (ambient, solar) copied from b_v.
pub fn discretize(model: &ContinuousModel, dt_s: f64) -> DiscreteModel {
    let (a, b) = zoh(to_mat(&model.a_c).as_ref(), to_mat(&model.b_c).as_ref(), dt_s);
    let n = a.nrows();
    let b_v: Vec<Vec<f64>> = (0..n)
        .map(|i| vec![b[(i, IN_SOLAR)], b[(i, IN_AMBIENT)], b[(i, IN_GROUND)]])
        .collect();
    DiscreteModel {
        states: model.states.clone(),
        disturbances: DISTURBANCES.iter().map(|s| s.to_string()).collect(),
        dt_s,
        a: to_rows(a.as_ref()),
        b_u: (0..n).map(|i| b[(i, IN_HEATING)]).collect(),
        b_w: b_v.iter().map(|row| vec![row[V_AMBIENT], row[V_SOLAR]]).collect(),
        b_v,
    }
}

/// max |λ_i(A)|.
pub fn spectral_radius(a: &[Vec<f64>]) -> Result<f64, ModelError> {
    let eig = to_mat(a).eigenvalues().map_err(|_| ModelError::Eigen)?;
    Ok(eig.iter().map(|z| z.re.hypot(z.im)).fold(0.0, f64::max))
}

/// Everything known about one greenhouse model: spec, network, continuous and discrete forms.
#[derive(Debug, Clone)]
pub struct GreenhouseModel {
    pub spec: GreenhouseSpec,
    pub network: RcNetwork,
    pub continuous: ContinuousModel,
    pub discrete: DiscreteModel,
}

impl GreenhouseModel {
    pub fn from_spec(spec: GreenhouseSpec, resolution: NodeResolution) -> Result<GreenhouseModel, ModelError> {
        let model = GreenhouseModel::without_design_check(spec, resolution)?;
        check_pipe_design(&model.spec, &model.network, &model.continuous)?;
        Ok(model)
    }

    /// The model of `spec` without the pipe rail's design-load check: the
    /// trial values of an identification, whose rail may not carry the
    /// design load on the way to (or at) what the log says. A spec the
    /// toolchain runs on goes through [`GreenhouseModel::from_spec`].
    pub fn without_design_check(
        spec: GreenhouseSpec,
        resolution: NodeResolution,
    ) -> Result<GreenhouseModel, ModelError> {
        let network = RcNetwork::build(&spec, resolution);
        let continuous = network.continuous();
        let discrete = discretize(&continuous, DT_S);
        discrete.check().map_err(ModelError::Invalid)?;
        Ok(GreenhouseModel {
            spec,
            network,
            continuous,
            discrete,
        })
    }
}

/// A pipe rail must carry the design load in steady state: the boiler power
/// that holds `design_air_c` at `design_outside_c` without sun must fit the
/// boiler, and the water it needs must stay at or below `max_water_c`.
fn check_pipe_design(spec: &GreenhouseSpec, net: &RcNetwork, m: &ContinuousModel) -> Result<(), ModelError> {
    let (Some(pipe), Some(node)) = (&spec.heater.pipe, net.pipe_node()) else {
        return Ok(());
    };
    let origin = "greenhouse spec".to_string();
    let ground = spec.ground.temp_c;
    let load_w = m.steady_heating_w(pipe.design_air_c, 0.0, pipe.design_outside_c, ground);
    let water_c = m.steady_state(&[load_w, 0.0, pipe.design_outside_c, ground])[node];
    if water_c > pipe.max_water_c {
        return Err(ModelError::Spec(SpecError::Invalid {
            origin,
            key: "heater.pipe.length_per_floor_m2".into(),
            value: pipe.length_per_floor_m2,
            why: format!(
                "the rail cannot carry the design load: holding {} °C air at {} °C outside takes {:.1} kW, \
                 which needs {:.1} °C water, above heater.pipe.max_water_c = {} °C (lay more or thicker pipe)",
                pipe.design_air_c,
                pipe.design_outside_c,
                load_w / 1e3,
                water_c,
                pipe.max_water_c
            ),
        }));
    }
    if load_w > spec.heater.max_power_w {
        return Err(ModelError::Spec(SpecError::Invalid {
            origin,
            key: "heater.max_power_w".into(),
            value: spec.heater.max_power_w,
            why: format!(
                "the boiler cannot carry the design load: holding {} °C air at {} °C outside takes {:.1} kW",
                pipe.design_air_c,
                pipe.design_outside_c,
                load_w / 1e3
            ),
        }));
    }
    Ok(())
}

/// Load `spec_path`, build the RC network at `resolution` and discretize it at [`DT_S`].
/// `GreenhouseModel::discrete` is the controller's model for the default
/// resolution [`NodeResolution::PerElement`].
pub fn greenhouse_model(spec_path: &Path, resolution: NodeResolution) -> Result<GreenhouseModel, ModelError> {
    greenhouse_model_of(&SpecFile::read(spec_path)?, resolution)
}

/// [`greenhouse_model`] of a spec already read.
pub fn greenhouse_model_of(spec: &SpecFile, resolution: NodeResolution) -> Result<GreenhouseModel, ModelError> {
    GreenhouseModel::from_spec(spec.spec.clone(), resolution).map_err(|e| match e {
        ModelError::Spec(SpecError::Invalid { key, value, why, .. }) => ModelError::Spec(SpecError::Invalid {
            origin: spec.file.path.display().to_string(),
            key,
            value,
            why,
        }),
        other => other,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm_of_zero_is_identity_and_of_scalar_is_exp() {
        let z = expm(Mat::<f64>::zeros(3, 3).as_ref());
        for i in 0..3 {
            for j in 0..3 {
                // The Padé solve leaves at most an ulp of rounding on the diagonal.
                assert!((z[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs() <= f64::EPSILON);
            }
        }
        for x in [-40.0, -3.0, 0.25, 7.0] {
            let e = expm(Mat::from_fn(1, 1, |_, _| x).as_ref())[(0, 0)];
            assert!((e - f64::exp(x)).abs() <= 1e-13 * f64::exp(x), "{x}: {e}");
        }
    }

    #[test]
    fn zoh_of_scalar_matches_closed_form() {
        // ẋ = a x + b u: A = e^{aΔt}, B = (e^{aΔt} − 1) b / a.
        let (a, b, dt) = (-1.0 / 900.0, 2.5e-4, 3600.0);
        let (ad, bd) = zoh(
            Mat::from_fn(1, 1, |_, _| a).as_ref(),
            Mat::from_fn(1, 1, |_, _| b).as_ref(),
            dt,
        );
        let ea = f64::exp(a * dt);
        assert!((ad[(0, 0)] - ea).abs() < 1e-14);
        assert!((bd[(0, 0)] - (ea - 1.0) * b / a).abs() < 1e-13 * ((ea - 1.0) * b / a).abs());
    }
}
