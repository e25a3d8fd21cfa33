//! Every number of an artifact must be finite: the first one that is not
//! is named by its field path (`sets.solar.alpha[3]`). The first of
//! [`super::validate`]'s checks, so that every later one may compare numbers.

use crate::artifact::{Artifact, ClearSkySet, Sets};
use crate::encoding::ArtifactError;

/// The first non-finite number of `a`, by field.
pub(super) fn check_finite(a: &Artifact) -> Result<(), ArtifactError> {
    let mut walk = FiniteWalk(Ok(()));
    walk.scalar("u_max_w", a.u_max_w);
    walk.scalar("model.dt_s", a.model.dt_s);
    walk.matrix("model.a", &a.model.a);
    walk.vector("model.b_u", &a.model.b_u);
    walk.matrix("model.b_v", &a.model.b_v);
    walk.matrix("model.b_w", &a.model.b_w);
    walk.scalar("schedule.day_floor_c", a.schedule.day_floor_c);
    walk.scalar("schedule.night_floor_c", a.schedule.night_floor_c);
    walk.scalar("site.latitude_deg", a.site.latitude_deg);
    walk.scalar("site.longitude_deg", a.site.longitude_deg);
    walk.scalar("site.ground_c", a.site.ground_c);
    walk.scalar("cost.penalty_kwh_per_k", a.cost.penalty_kwh_per_k);
    walk.sets(&a.sets);
    walk.vector("rmpc_sigma", &a.rmpc_sigma);
    walk.vector("estimator.gain", &a.estimator.gain);
    walk.vector("estimator.process_noise_k2", &a.estimator.process_noise_k2);
    walk.scalar("estimator.measurement_noise_k2", a.estimator.measurement_noise_k2);
    if let Some(pp) = &a.post_processing {
        for (field, v) in pp.numbers() {
            walk.scalar(&field, v);
        }
    }
    if let Some(r) = &a.model_residual {
        walk.vector("model_residual.floor_raise_k", &r.floor_raise_k);
        walk.vector("model_residual.scale_k", &r.scale_k);
        walk.scalar("model_residual.theta", r.theta);
        walk.scalar("model_residual.epsilon", r.epsilon);
        walk.scalar("model_residual.beta", r.beta);
        walk.vector("model_residual.calibration_scores", &r.calibration_scores);
    }
    if let Some(l) = &a.node_limit {
        walk.scalar("node_limit.max_c", l.max_c);
    }
    walk.0
}

/// Remembers the first non-finite number met.
struct FiniteWalk(Result<(), ArtifactError>);

impl FiniteWalk {
    /// Every set, with its clear-sky and regime variants.
    fn sets(&mut self, a_sets: &Sets) {
        let walk = self;
        let mut sets = vec![
            ("sets.ambient".to_string(), &a_sets.ambient),
            ("sets.solar".to_string(), &a_sets.solar),
        ];
        let mut clear_sky: Vec<(String, &ClearSkySet)> = Vec::new();
        if let Some(cs) = &a_sets.solar_clear_sky {
            clear_sky.push(("sets.solar_clear_sky".to_string(), cs));
        }
        if let Some(r) = &a_sets.solar_regimes {
            walk.scalar("sets.solar_regimes.sun_min_w_m2", r.sun_min_w_m2);
            walk.scalar("sets.solar_regimes.clear_index_min", r.clear_index_min);
            for (i, g) in r.regimes.iter().enumerate() {
                if let Some(cs) = &g.set {
                    clear_sky.push((format!("sets.solar_regimes.regimes[{i}].set"), cs));
                }
            }
        }
        for (name, cs) in clear_sky {
            walk.scalar(&format!("{name}.floor_w_m2"), cs.floor_w_m2);
            walk.vector(&format!("{name}.scale"), &cs.scale);
            sets.push((format!("{name}.set"), &cs.set));
        }
        for (name, s) in sets {
            walk.matrix(&format!("{name}.q"), &s.q);
            walk.matrix(&format!("{name}.support_vectors"), &s.support_vectors);
            walk.vector(&format!("{name}.alpha"), &s.alpha);
            walk.scalar(&format!("{name}.theta"), s.theta);
            walk.scalar(&format!("{name}.nu"), s.nu);
            walk.vector(&format!("{name}.l"), &s.l);
            walk.scalar(&format!("{name}.epsilon"), s.epsilon);
            walk.scalar(&format!("{name}.beta"), s.beta);
            walk.vector(&format!("{name}.calibration_scores"), &s.calibration_scores);
            for (i, p) in s.prefixes.iter().enumerate() {
                walk.matrix(&format!("{name}.prefixes[{i}].q"), &p.q);
                walk.scalar(&format!("{name}.prefixes[{i}].theta"), p.theta);
                walk.vector(
                    &format!("{name}.prefixes[{i}].calibration_scores"),
                    &p.calibration_scores,
                );
            }
        }
    }

    fn scalar(&mut self, field: &str, v: f64) {
        if self.0.is_ok() && !v.is_finite() {
            self.0 = Err(ArtifactError::NonFinite {
                field: field.to_string(),
                value: v,
            });
        }
    }

    fn vector(&mut self, field: &str, v: &[f64]) {
        if self.0.is_ok() {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                self.scalar(&format!("{field}[{i}]"), v[i]);
            }
        }
    }

    fn matrix(&mut self, field: &str, m: &[Vec<f64>]) {
        for (i, row) in m.iter().enumerate() {
            self.vector(&format!("{field}[{i}]"), row);
        }
    }
}
