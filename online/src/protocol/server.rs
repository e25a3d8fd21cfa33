//! The server behind the protocol: the artifact and its id, the
//! controllers it has built (one per mode, and per Ω for RMPC), the state
//! estimator, the hand-over to a replacement artifact, and the safe rule
//! when a step panics.

use std::panic::{catch_unwind, AssertUnwindSafe};

use super::answer::ArtifactId;
use crate::artifact::ValidArtifact;
use crate::encoding::{encode, sha256, Loaded};
use crate::estimator::StateEstimator;
use crate::mode::Mode;
use crate::model::{AIR, V_AMBIENT, V_GROUND, V_SOLAR};
use crate::policy::Policy;
use crate::step::{Controller, ControllerOptions, StepInput, StepOutput, FALLBACK_MARGIN_K};

/// Longest request line served [bytes]: an H = 48 request is under 2 KiB.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServeOptions {
    /// Add the policy and the step's inputs to every response.
    pub explain: bool,
    pub controller: ControllerOptions,
    /// Longest line served [bytes].
    pub max_line_bytes: usize,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions {
            explain: false,
            controller: ControllerOptions::default(),
            max_line_bytes: MAX_LINE_BYTES,
        }
    }
}

/// A mode as the cache key of its controller: its name, and Ω by its bits
/// (equal Ω, same LP).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct ModeKey(&'static str, u64);

impl ModeKey {
    pub(super) fn of(mode: Mode) -> ModeKey {
        match mode {
            Mode::Rmpc { omega } => ModeKey(mode.name(), omega.to_bits()),
            _ => ModeKey(mode.name(), 0),
        }
    }
}

/// The controller behind the protocol: the artifact and its id, the
/// controllers built so far, the state estimator and the latest accepted time.
pub struct Server {
    pub(super) artifact: ValidArtifact,
    pub(super) file_sha256: [u8; 32],
    pub(super) id: ArtifactId,
    pub(super) options: ServeOptions,
    pub(super) controllers: Vec<(ModeKey, Controller)>,
    pub(super) estimator: StateEstimator,
    pub(super) latest_utc: Option<i64>,
    pub(super) step_s: i64,
}

impl Server {
    /// A server for `artifact` as [`encode`] writes it: its id is the hash of
    /// those bytes, which is the file's when the file was written by
    /// `ddrmpc-train` (or [`encode`]). For a file read from disk use
    /// [`Server::from_loaded`], which hashes the bytes actually read.
    pub fn new(artifact: ValidArtifact, options: ServeOptions) -> Server {
        let file_sha256 = sha256(&encode(&artifact));
        Server::from_loaded(Loaded { artifact, file_sha256 }, options)
    }

    /// A server for an artifact loaded by [`crate::encoding::load_identified`].
    pub fn from_loaded(loaded: Loaded, options: ServeOptions) -> Server {
        let Loaded { artifact, file_sha256 } = loaded;
        let estimator = StateEstimator::new(&artifact);
        let step_s = artifact.model.dt_s.round() as i64;
        Server {
            id: ArtifactId::new(&file_sha256, &artifact),
            artifact,
            file_sha256,
            options,
            controllers: Vec::new(),
            estimator,
            latest_utc: None,
            step_s,
        }
    }

    /// The artifact being served.
    pub fn artifact(&self) -> &ValidArtifact {
        &self.artifact
    }

    /// Which artifact answers (the `"artifact"` of every line).
    pub fn artifact_id(&self) -> &ArtifactId {
        &self.id
    }

    /// The SHA-256 of the served artifact's file bytes.
    pub fn file_sha256(&self) -> &[u8; 32] {
        &self.file_sha256
    }

    pub fn options(&self) -> &ServeOptions {
        &self.options
    }

    /// A server for `new` that can take over from this one, built and
    /// checked before anything is swapped: `new` must keep what the clients'
    /// requests are shaped by (horizon, number of states, time step), and
    /// every controller this server has built — and the default mode's —
    /// must build from it; they are built here, so the first request after a
    /// swap does not find out. The state estimator restarts (the next `air_c`
    /// request initialises it, as at start-up); the latest accepted time
    /// carries over, so time still never goes back. `Err` says why `new`
    /// cannot serve in this one's place.
    pub fn replacement(&self, new: Loaded) -> Result<Server, String> {
        let (old_a, new_a) = (&self.artifact, &new.artifact);
        if new_a.horizon != old_a.horizon {
            return Err(format!(
                "incompatible: horizon H = {} where the serving artifact has H = {}, so the clients' requests \
                 (H forecast values) would all be refused; restart the controller to change the horizon",
                new_a.horizon, old_a.horizon
            ));
        }
        if new_a.model.n_states() != old_a.model.n_states() {
            return Err(format!(
                "incompatible: the model has {} states where the serving artifact's has {} (the length of \
                 state_c); restart the controller to change the model's structure",
                new_a.model.n_states(),
                old_a.model.n_states()
            ));
        }
        if new_a.model.dt_s != old_a.model.dt_s {
            return Err(format!(
                "incompatible: time step {} s where the serving artifact's is {} s; restart the controller \
                 to change it",
                new_a.model.dt_s, old_a.model.dt_s
            ));
        }
        let mut next = Server::from_loaded(new, self.options);
        let default = ModeKey::of(Mode::Ddrmpc);
        let mut modes: Vec<Mode> = vec![Mode::Ddrmpc];
        modes.extend(
            self.controllers
                .iter()
                .filter(|(k, _)| *k != default)
                .map(|(_, c)| c.mode()),
        );
        for mode in modes {
            next.controller_index(ModeKey::of(mode), mode)?;
        }
        next.latest_utc = self.latest_utc;
        Ok(next)
    }

    /// One step of the mode's controller, built on first use. A panic inside
    /// it becomes the safe rule's answer and drops that controller.
    pub(super) fn step(&mut self, mode: Mode, input: &StepInput) -> Result<StepOutput, String> {
        let key = ModeKey::of(mode);
        let idx = self.controller_index(key, mode)?;
        let result = catch_unwind(AssertUnwindSafe(|| self.controllers[idx].1.step(input)));
        match result {
            Ok(out) => Ok(out),
            Err(_) => {
                eprintln!(
                    "ddrmpc-online: the {} step panicked; answering with the safe rule",
                    mode
                );
                self.controllers.remove(idx);
                Ok(self.safe_rule(mode, input))
            }
        }
    }

    fn controller_index(&mut self, key: ModeKey, mode: Mode) -> Result<usize, String> {
        if let Some(i) = self.controllers.iter().position(|(k, _)| *k == key) {
            return Ok(i);
        }
        let built = catch_unwind(AssertUnwindSafe(|| {
            Controller::new(&self.artifact, mode, self.options.controller)
        }));
        match built {
            Ok(Ok(c)) => {
                self.controllers.push((key, c));
                Ok(self.controllers.len() - 1)
            }
            Ok(Err(e)) => Err(format!("cannot build the {} controller from this artifact: {e}", mode)),
            Err(_) => Err(format!("building the {} controller panicked", mode)),
        }
    }

    /// ARCHITECTURE §5's safe rule when the step itself failed: full power if the
    /// air is below its next floor plus the margin, else the CEMPC decision
    /// (full power if that fails too). Predictions are nominal, with the
    /// decision held over the horizon.
    fn safe_rule(&mut self, mode: Mode, input: &StepInput) -> StepOutput {
        let u_max_w = self.artifact.u_max_w;
        let mut heating_w = u_max_w;
        let mut iterations = 0;
        if input.x0_c[AIR] >= input.floors_c[0] + FALLBACK_MARGIN_K && mode != Mode::Cempc {
            if let Ok(out) = self.step(Mode::Cempc, input) {
                heating_w = out.heating_w;
                iterations = out.iterations;
            }
        }
        let h = self.artifact.horizon;
        let mut x = input.x0_c.to_vec();
        let mut predicted_air_c = Vec::with_capacity(h);
        for k in 0..h {
            let mut v = [0.0; 3];
            v[V_SOLAR] = input.forecast_solar_w_m2[k];
            v[V_AMBIENT] = input.forecast_ambient_c[k];
            v[V_GROUND] = self.artifact.site.ground_c;
            x = self.artifact.model.step(&x, heating_w, &v);
            predicted_air_c.push(x[AIR]);
        }
        StepOutput {
            heating_w,
            status: crate::step::Status::Fallback,
            worst_case_air_c: predicted_air_c.clone(),
            predicted_air_c,
            worst_case_ok: false,
            solve_ms: 0.0,
            iterations,
            max_slack_k: f64::NAN,
            objective_kwh: f64::NAN,
            policy: Policy::constant(heating_w, h),
        }
    }
}
