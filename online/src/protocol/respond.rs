//! One request line in, one answer line out: parse and check the request,
//! post-process its forecast, fill in the state, step the mode's
//! controller, record the hour with the estimator, and write the answer.

use serde_json::Value;

use super::answer::{forecast_note, Answer, ErrorAnswer, PolicyAnswer};
use super::json::parse_json;
use super::request::{parse_request, StateGiven, PIPE_STATE};
use super::server::{ModeKey, Server};
use crate::estimator::EstimateKind;
use crate::model::{AIR, V_AMBIENT, V_GROUND, V_SOLAR};
use crate::setpoint::{planned_node_c, risk_margin_k, RISK_GAIN};
use crate::step::StepInput;
use crate::time::format_utc;

impl Server {
    /// The response line (without newline) to one request line.
    pub fn respond(&mut self, line: &str) -> String {
        self.reply(line).0
    }

    /// The response line and whether it is an error answer.
    pub(super) fn reply(&mut self, line: &str) -> (String, bool) {
        let value = match parse_json(line) {
            Ok(v) => v,
            Err(msg) => return (self.error_line(None, &msg), true),
        };
        let id = value.as_object().and_then(|o| o.get("id")).cloned();
        match self.answer(&value, id.as_ref()) {
            Ok(line) => (line, false),
            Err(msg) => (self.error_line(id.as_ref(), &msg), true),
        }
    }

    fn answer(&mut self, value: &Value, id: Option<&Value>) -> Result<String, String> {
        let mut req = parse_request(value, &self.artifact)?;
        let forecast_used = self.artifact.post_processing.as_ref().map(|pp| {
            let site = &self.artifact.site;
            let applied = pp.apply(
                req.time_utc,
                (site.latitude_deg, site.longitude_deg),
                req.measured,
                &mut req.forecast_ambient_c,
                &mut req.forecast_solar_w_m2,
            );
            forecast_note(applied)
        });
        if let Some(latest) = self.latest_utc {
            if req.time_utc < latest {
                return Err(format!(
                    "time_utc {} goes backwards: a request for {} was already served",
                    format_utc(req.time_utc),
                    format_utc(latest)
                ));
            }
        }
        let (x0_c, kind) = match &req.state {
            StateGiven::Full(x) => (x.clone(), None),
            StateGiven::Air(air_c) => {
                let e = self.estimator.estimate(req.time_utc, *air_c);
                if e.kind == EstimateKind::Initialised && self.latest_utc.is_some() {
                    eprintln!(
                        "ddrmpc-online: {}: no estimate for the previous hour, state estimate initialised to the measured air",
                        format_utc(req.time_utc)
                    );
                }
                let mut state_c = e.state_c;
                if let Some((i, t)) = req.pipe_c {
                    // A measured node replaces its estimate (ARCHITECTURE §7).
                    state_c[i] = t;
                }
                (state_c, Some((e.kind, e.prior_c)))
            }
        };
        let h = self.artifact.horizon;
        let floors_c = self.floors_c(req.time_utc, h, req.supervise);
        let input = StepInput {
            time_utc: req.time_utc,
            x0_c: &x0_c,
            forecast_ambient_c: &req.forecast_ambient_c,
            forecast_solar_w_m2: &req.forecast_solar_w_m2,
            floors_c: &floors_c,
        };
        let out = self.step(req.mode, &input)?;
        let key = ModeKey::of(req.mode);
        let controller = self.controllers.iter().find(|(k, _)| *k == key).map(|(_, c)| c);
        let regime = controller.and_then(|c| c.last_regime());
        let floor_raise_k: Option<Vec<f64>> = controller
            .map(|c| c.floor_raise_k().to_vec())
            .filter(|r| explain_raise(self.options.explain, r));
        let mut v = [0.0; 3];
        v[V_SOLAR] = req.forecast_solar_w_m2[0];
        v[V_AMBIENT] = req.forecast_ambient_c[0];
        v[V_GROUND] = self.artifact.site.ground_c;
        match &kind {
            Some((_, prior_c)) => self
                .estimator
                .record(req.time_utc, prior_c, x0_c[AIR], out.heating_w, v),
            None => self.estimator.record(req.time_utc, &x0_c, x0_c[AIR], out.heating_w, v),
        }
        self.latest_utc = Some(req.time_utc);
        let pipe_setpoint_c = self.pipe_setpoint_c(&x0_c, out.heating_w, v);
        let explain = self.options.explain;
        let answer = Answer {
            id,
            heating_w: out.heating_w,
            status: out.status.as_str(),
            predicted_air_c: &out.predicted_air_c,
            worst_case_air_c: &out.worst_case_air_c,
            pipe_setpoint_c,
            air_margin_k: req.supervise.then(|| risk_margin_k(&out, RISK_GAIN)),
            solve_ms: out.solve_ms,
            iterations: out.iterations,
            artifact: &self.id,
            estimator: kind.as_ref().map(|(k, _)| k.as_str()),
            forecast: forecast_used,
            regime: regime.map(|(g, _)| g.name()),
            regime_set: regime.map(|(_, own)| if own { "own" } else { "pooled" }),
            policy: explain.then_some(PolicyAnswer {
                h: &out.policy.h_w,
                m: &out.policy.m,
            }),
            state_c: explain.then_some(&x0_c[..]),
            floors_c: explain.then_some(&floors_c[..]),
            floor_raise_k: floor_raise_k.as_deref(),
            forecast_ghi_w_m2: explain.then_some(&req.forecast_solar_w_m2[..]),
        };
        Ok(serde_json::to_string(&answer).expect("a response of numbers and strings serialises"))
    }

    pub(super) fn error_line(&self, id: Option<&Value>, msg: &str) -> String {
        serde_json::to_string(&ErrorAnswer {
            id,
            error: msg,
            artifact: &self.id,
        })
        .expect("an error answer serialises")
    }
}

impl Server {
    /// The floors of leads 1..=h from `t`: at each step's end, or with
    /// `supervise` held over each whole step.
    fn floors_c(&self, t: i64, h: usize, supervise: bool) -> Vec<f64> {
        let schedule = &self.artifact.schedule;
        (1..=h as i64)
            .map(|k| {
                let end = t + k * self.step_s;
                if supervise {
                    schedule.floor_over_step_c(end)
                } else {
                    schedule.floor_c(end)
                }
            })
            .collect()
    }

    /// A pipe-heated model's water at the end of the step under the decision.
    fn pipe_setpoint_c(&self, x0_c: &[f64], heating_w: f64, v: [f64; 3]) -> Option<f64> {
        let model = &self.artifact.model;
        let pipe = model.states.iter().position(|s| s == PIPE_STATE)?;
        Some(planned_node_c(
            model,
            x0_c,
            heating_w,
            (v[V_AMBIENT], v[V_SOLAR], v[V_GROUND]),
            pipe,
        ))
    }
}

/// `--explain` shows the model-residual floor raise when the controller has one.
fn explain_raise(explain: bool, raise_k: &[f64]) -> bool {
    explain && !raise_k.is_empty()
}
