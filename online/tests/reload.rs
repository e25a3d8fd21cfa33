//! Hot reload, through the real `ddrmpc-online` binary fed one request at a
//! time through a pipe: between two requests the artifact file is replaced
//! (atomically, as `ddrmpc-train` writes it, or in place), and the next
//! answer must come from the new artifact if it is good, from the old one
//! if it is not (with one refusal on stderr per bad file version), and every
//! request gets its answer. The artifacts are real files: the example
//! artifact and variants of it, encoded and written with `write_atomic`.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::thread::JoinHandle;
use std::time::Duration;

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{encode, hex, sha256, write_atomic, HEADER_BYTES};
use ddrmpc_online::protocol::{ServeOptions, Server};
use ddrmpc_online::time::{format_utc, parse_utc};
use serde_json::{json, Value};

const H: usize = 6;
/// Longest wait for one answer: a step takes milliseconds, a reload a few more.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(30);

/// The example artifact with another creation time and ground temperature:
/// a different file of the same length whose plans differ (the floor loses
/// more heat to a colder ground).
fn variant(created_at_utc: &str, ground_c: f64) -> Artifact {
    let mut a = example_artifact(H);
    a.provenance.created_at_utc = created_at_utc.into();
    a.site.ground_c = ground_c;
    a
}

const U_MAX_W: f64 = 300_000.0;

/// The `"artifact"` an answer of the file `bytes` must carry.
fn id_of(bytes: &[u8]) -> String {
    hex(&sha256(bytes))[..16].to_string()
}

/// Request `i`: hour i after 05:00 EST, the whole state given (no estimator
/// history involved), cold enough that the heater works hard.
fn request(i: i64) -> Value {
    let t = parse_utc("2018-01-05T10:00:00Z").unwrap() + 3600 * i;
    json!({
        "id": i,
        "time_utc": format_utc(t),
        "state_c": [15.0, 14.0, 5.0, 4.0],
        "forecast": {"temp_c": [-5.0, -4.5, -4.0, -3.0, -2.0, -1.0], "cloud_okta": [8.0, 7.0, 5.0, 3.0, 2.0, 2.0]},
    })
}

/// The answer a fresh in-process server for `artifact` gives to `req`.
fn fresh_answer(artifact: Artifact, req: &Value) -> Value {
    let mut server = Server::new(
        ddrmpc_online::encoding::validate(artifact).unwrap(),
        ServeOptions::default(),
    );
    serde_json::from_str(&server.respond(&req.to_string())).unwrap()
}

/// The running binary: requests in through a pipe, answers read line by line.
struct Controller {
    child: Child,
    stdin: Option<ChildStdin>,
    answers: Receiver<String>,
    stderr: Option<JoinHandle<String>>,
    asked: usize,
}

impl Controller {
    fn start(artifact: &Path, extra: &[&str]) -> Controller {
        let mut child = Command::new(env!("CARGO_BIN_EXE_ddrmpc-online"))
            .arg("--artifact")
            .arg(artifact)
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn ddrmpc-online");
        let stdout = child.stdout.take().unwrap();
        let (tx, answers) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut stderr = child.stderr.take().unwrap();
        let stderr = std::thread::spawn(move || {
            let mut log = String::new();
            let _ = std::io::Read::read_to_string(&mut stderr, &mut log);
            log
        });
        Controller {
            stdin: child.stdin.take(),
            child,
            answers,
            stderr: Some(stderr),
            asked: 0,
        }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Send one line and wait for its answer.
    fn ask_line(&mut self, line: &str) -> Value {
        let stdin = self.stdin.as_mut().expect("stdin open");
        writeln!(stdin, "{line}")
            .and_then(|()| stdin.flush())
            .expect("write a request");
        self.asked += 1;
        let answer = self
            .answers
            .recv_timeout(ANSWER_TIMEOUT)
            .unwrap_or_else(|e| panic!("no answer to request {} ({e}): {line}", self.asked));
        serde_json::from_str(&answer).unwrap_or_else(|e| panic!("answer {answer:?} is not JSON: {e}"))
    }

    fn ask(&mut self, req: &Value) -> Value {
        self.ask_line(&req.to_string())
    }

    /// Close the input; the exit status and everything said on stderr.
    fn finish(mut self) -> (ExitStatus, String) {
        drop(self.stdin.take());
        let status = self.child.wait().expect("wait for ddrmpc-online");
        assert!(
            self.answers.recv_timeout(Duration::from_millis(200)).is_err(),
            "an answer nobody asked for"
        );
        let log = self.stderr.take().unwrap().join().expect("stderr reader");
        (status, log)
    }
}

impl Drop for Controller {
    fn drop(&mut self) {
        // A failed assertion must not leave the child waiting on its input.
        if self.stderr.is_some() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A valid plan (the LP solved, heating within the heater) from the artifact `id`.
fn assert_plan(ans: &Value, id: &str, created_at_utc: &str, ctx: &str) {
    assert!(ans.get("error").is_none(), "{ctx}: {ans}");
    assert_eq!(ans["artifact"]["sha256"], json!(id), "{ctx}: {ans}");
    assert_eq!(ans["artifact"]["created_at_utc"], json!(created_at_utc), "{ctx}: {ans}");
    assert_eq!(ans["status"], json!("optimal"), "{ctx}: {ans}");
    let u = ans["heating_w"].as_f64().expect("heating_w");
    assert!((0.0..=U_MAX_W).contains(&u), "{ctx}: {u} W outside [0, {U_MAX_W}]");
    assert_eq!(ans["predicted_air_c"].as_array().map(Vec::len), Some(H), "{ctx}");
}

/// The stderr lines that contain `what`.
fn lines_with<'a>(log: &'a str, what: &str) -> Vec<&'a str> {
    log.lines().filter(|l| l.contains(what)).collect()
}

/// The stderr lines that start with `ddrmpc-online: ` and then `what`.
fn said<'a>(log: &'a str, what: &str) -> Vec<&'a str> {
    let start = format!("ddrmpc-online: {what}");
    log.lines().filter(|l| l.starts_with(&start)).collect()
}

/// The summary line at end of input: `N answers, M errors`.
fn assert_all_answered(log: &str, answered: usize, errors: usize) {
    assert!(
        log.contains(&format!("end of input: {answered} answers, {errors} errors")),
        "{log}"
    );
}

struct Files {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

fn files() -> Files {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("site.ddrmpc");
    Files { _dir: dir, path }
}

#[test]
fn good_bad_truncated_good_each_answered_by_the_right_artifact() {
    let f = files();
    let (a, b, c) = (
        variant("2018-04-01T00:00:00Z", 18.0),
        variant("2018-05-01T00:00:00Z", 10.0),
        variant("2018-06-01T00:00:00Z", 2.0),
    );
    let (a_bytes, b_bytes, c_bytes) = (encode(&a), encode(&b), encode(&c));
    let (a_id, b_id, c_id) = (id_of(&a_bytes), id_of(&b_bytes), id_of(&c_bytes));
    // The three ground temperatures give three different plans, so an
    // answer shows which artifact decided.
    let fresh: Vec<f64> = [&a, &b, &c]
        .iter()
        .map(|x| fresh_answer((*x).clone(), &request(0))["heating_w"].as_f64().unwrap())
        .collect();
    assert!(
        (fresh[0] - fresh[1]).abs() > 100.0 && (fresh[1] - fresh[2]).abs() > 100.0,
        "the plans must differ: {fresh:?}"
    );
    write_atomic(&f.path, &a_bytes).unwrap();
    let mut ctl = Controller::start(&f.path, &[]);
    let mut i = 0;
    let mut next = || {
        i += 1;
        request(i)
    };

    let ans = ctl.ask(&next());
    assert_plan(&ans, &a_id, "2018-04-01T00:00:00Z", "start");

    // (a) A good, different artifact renamed over the file.
    write_atomic(&f.path, &b_bytes).unwrap();
    let req = next();
    let ans = ctl.ask(&req);
    assert_plan(&ans, &b_id, "2018-05-01T00:00:00Z", "after the good swap");
    // The new artifact decided alone: the answer is a fresh server's.
    let want = fresh_answer(b.clone(), &req);
    assert!(
        (ans["heating_w"].as_f64().unwrap() - want["heating_w"].as_f64().unwrap()).abs() <= 1e-3,
        "{ans} vs a fresh server's {want}"
    );
    assert_eq!(ans["predicted_air_c"], want["predicted_air_c"]);
    // Error answers name the artifact too.
    let err = ctl.ask_line("{\"id\": \"bad\", \"time_utc\": 5}");
    assert!(err["error"].is_string(), "{err}");
    assert_eq!(err["artifact"]["sha256"], json!(b_id), "{err}");

    // (b) A corrupt file: payload bytes flipped (the header's checksum no
    // longer matches). The old artifact keeps answering, said once.
    let mut corrupt = c_bytes.clone();
    for k in [HEADER_BYTES + 10, HEADER_BYTES + 200, corrupt.len() - 3] {
        corrupt[k] ^= 0x5a;
    }
    write_atomic(&f.path, &corrupt).unwrap();
    for n in 0..3 {
        let ans = ctl.ask(&next());
        assert_plan(&ans, &b_id, "2018-05-01T00:00:00Z", &format!("corrupt, request {n}"));
    }

    // (c) A truncated file: refused the same way.
    write_atomic(&f.path, &c_bytes[..c_bytes.len() / 2]).unwrap();
    for n in 0..3 {
        let ans = ctl.ask(&next());
        assert_plan(&ans, &b_id, "2018-05-01T00:00:00Z", &format!("truncated, request {n}"));
    }

    // (d) A good one again: picked up.
    write_atomic(&f.path, &c_bytes).unwrap();
    let req = next();
    let ans = ctl.ask(&req);
    assert_plan(&ans, &c_id, "2018-06-01T00:00:00Z", "good again");
    let want = fresh_answer(c.clone(), &req);
    assert!((ans["heating_w"].as_f64().unwrap() - want["heating_w"].as_f64().unwrap()).abs() <= 1e-3);
    let ans = ctl.ask(&next());
    assert_plan(&ans, &c_id, "2018-06-01T00:00:00Z", "and stays");

    let asked = ctl.asked;
    let (status, log) = ctl.finish();
    assert!(status.success(), "{status:?}\n{log}");
    assert_all_answered(&log, asked - 1, 1);
    let shown = f.path.display().to_string();
    // The startup line names the artifact it serves.
    let start = said(&log, "serving ");
    assert!(
        start.len() == 1 && start[0].contains(&shown) && start[0].contains(&a_id),
        "{log}"
    );
    // Two reloads, each naming the old and the new id.
    let reloaded = said(&log, "reloaded ");
    assert_eq!(reloaded.len(), 2, "{log}");
    assert!(reloaded[0].contains(&b_id) && reloaded[0].contains(&a_id), "{log}");
    assert!(reloaded[1].contains(&c_id) && reloaded[1].contains(&b_id), "{log}");
    // One refusal per bad file version (3 requests each), naming the file,
    // the reason and the artifact still serving.
    let refused = said(&log, "refusing");
    assert_eq!(refused.len(), 2, "{log}");
    assert!(
        refused[0].contains(&shown) && refused[0].contains("checksum mismatch"),
        "{log}"
    );
    assert!(refused[1].contains(&shown) && refused[1].contains("truncated"), "{log}");
    for r in &refused {
        assert!(r.contains(&format!("still serving artifact {b_id}")), "{r}");
    }
}

#[test]
fn incompatible_missing_and_identical_files_keep_the_serving_artifact() {
    let f = files();
    let a = variant("2018-04-01T00:00:00Z", 18.0);
    let a_bytes = encode(&a);
    let a_id = id_of(&a_bytes);
    write_atomic(&f.path, &a_bytes).unwrap();
    let mut ctl = Controller::start(&f.path, &[]);
    let ans = ctl.ask(&request(0));
    assert_plan(&ans, &a_id, "2018-04-01T00:00:00Z", "start");
    // A kept controller of another mode must build from a replacement too.
    let mut rmpc = request(1);
    rmpc["mode"] = json!("rmpc");
    rmpc["omega"] = json!(3);
    assert_plan(&ctl.ask(&rmpc), &a_id, "2018-04-01T00:00:00Z", "rmpc");

    // A valid artifact of another horizon: the clients' requests carry H
    // forecast values, so it cannot take over.
    let mut short = example_artifact(3);
    short.provenance.created_at_utc = "2018-07-01T00:00:00Z".into();
    write_atomic(&f.path, &encode(&short)).unwrap();
    for i in 2..4 {
        assert_plan(&ctl.ask(&request(i)), &a_id, "2018-04-01T00:00:00Z", "other H");
    }
    // The file is gone.
    std::fs::remove_file(&f.path).unwrap();
    for i in 4..6 {
        assert_plan(&ctl.ask(&request(i)), &a_id, "2018-04-01T00:00:00Z", "missing");
    }
    // Not an artifact at all.
    write_atomic(&f.path, b"{\"not\": \"an artifact\"}\n").unwrap();
    assert_plan(&ctl.ask(&request(6)), &a_id, "2018-04-01T00:00:00Z", "bad magic");
    // The same bytes as the serving artifact, in a new file: nothing swaps.
    write_atomic(&f.path, &a_bytes).unwrap();
    for i in 7..9 {
        assert_plan(&ctl.ask(&request(i)), &a_id, "2018-04-01T00:00:00Z", "identical");
    }
    // A good one whose rmpc controller builds: taken.
    let b = variant("2018-05-01T00:00:00Z", 10.0);
    let b_bytes = encode(&b);
    write_atomic(&f.path, &b_bytes).unwrap();
    rmpc["time_utc"] = request(9)["time_utc"].clone();
    assert_plan(
        &ctl.ask(&rmpc),
        &id_of(&b_bytes),
        "2018-05-01T00:00:00Z",
        "rmpc after the swap",
    );
    // Time still never goes back across a swap.
    let back = ctl.ask(&request(3));
    assert!(
        back["error"].as_str().is_some_and(|e| e.contains("goes backwards")),
        "{back}"
    );
    assert_eq!(back["artifact"]["sha256"], json!(id_of(&b_bytes)));

    let asked = ctl.asked;
    let (status, log) = ctl.finish();
    assert!(status.success(), "{status:?}\n{log}");
    assert_all_answered(&log, asked - 1, 1);
    let refused = said(&log, "refusing");
    assert_eq!(refused.len(), 3, "one line per bad version:\n{log}");
    assert!(refused[0].contains("incompatible: horizon H = 3"), "{log}");
    assert!(refused[1].contains("cannot read artifact"), "{log}");
    assert!(refused[2].contains("not a DDRMPC artifact"), "{log}");
    assert_eq!(lines_with(&log, "same bytes").len(), 1, "{log}");
    assert_eq!(said(&log, "reloaded ").len(), 1, "{log}");
}

#[cfg(unix)]
fn sighup(pid: u32) {
    let status = Command::new("kill")
        .args(["-HUP", &pid.to_string()])
        .status()
        .expect("run kill");
    assert!(status.success(), "kill -HUP {pid}: {status:?}");
}

/// A rewrite in place that keeps the length, the inode and the modification
/// time is invisible to the metadata check; SIGHUP makes the next request
/// look anyway. A SIGHUP no longer ends the process.
#[cfg(unix)]
#[test]
fn sighup_forces_the_check_the_metadata_cannot_make() {
    use std::os::unix::fs::MetadataExt;
    let f = files();
    let a = variant("2018-04-01T00:00:00Z", 18.0);
    let b = variant("2018-05-01T00:00:00Z", 10.0);
    let (a_bytes, b_bytes) = (encode(&a), encode(&b));
    assert_eq!(a_bytes.len(), b_bytes.len(), "same-length variants");
    let (a_id, b_id) = (id_of(&a_bytes), id_of(&b_bytes));
    write_atomic(&f.path, &a_bytes).unwrap();
    let mut ctl = Controller::start(&f.path, &[]);
    assert_plan(&ctl.ask(&request(0)), &a_id, "2018-04-01T00:00:00Z", "start");

    let before = std::fs::metadata(&f.path).unwrap();
    std::fs::write(&f.path, &b_bytes).unwrap();
    std::fs::File::options()
        .write(true)
        .open(&f.path)
        .unwrap()
        .set_modified(before.modified().unwrap())
        .unwrap();
    let after = std::fs::metadata(&f.path).unwrap();
    assert_eq!(
        (after.len(), after.ino(), after.modified().unwrap()),
        (before.len(), before.ino(), before.modified().unwrap())
    );
    assert_plan(&ctl.ask(&request(1)), &a_id, "2018-04-01T00:00:00Z", "unseen");

    sighup(ctl.pid());
    assert_plan(&ctl.ask(&request(2)), &b_id, "2018-05-01T00:00:00Z", "after SIGHUP");
    // Nothing changed: the process lives on and says so.
    sighup(ctl.pid());
    assert_plan(&ctl.ask(&request(3)), &b_id, "2018-05-01T00:00:00Z", "second SIGHUP");

    let asked = ctl.asked;
    let (status, log) = ctl.finish();
    assert!(status.success(), "{status:?}\n{log}");
    assert_all_answered(&log, asked, 0);
    assert!(said(&log, "serving ")[0].contains("or on SIGHUP"), "{log}");
    let reloaded = said(&log, "SIGHUP: reloaded ");
    assert_eq!(reloaded.len(), 1, "{log}");
    assert!(reloaded[0].contains(&b_id), "{log}");
    assert_eq!(said(&log, "SIGHUP: ").len(), 2, "{log}");
    assert_eq!(lines_with(&log, "nothing to reload").len(), 1, "{log}");
}

/// `--no-reload` pins the artifact loaded at start-up: a new file and a
/// SIGHUP change nothing, and the process keeps serving.
#[cfg(unix)]
#[test]
fn no_reload_pins_the_startup_artifact() {
    let f = files();
    let a_bytes = encode(&variant("2018-04-01T00:00:00Z", 18.0));
    let a_id = id_of(&a_bytes);
    write_atomic(&f.path, &a_bytes).unwrap();
    let mut ctl = Controller::start(&f.path, &["--no-reload"]);
    assert_plan(&ctl.ask(&request(0)), &a_id, "2018-04-01T00:00:00Z", "start");
    write_atomic(&f.path, &encode(&variant("2018-05-01T00:00:00Z", 10.0))).unwrap();
    assert_plan(&ctl.ask(&request(1)), &a_id, "2018-04-01T00:00:00Z", "new file");
    sighup(ctl.pid());
    assert_plan(&ctl.ask(&request(2)), &a_id, "2018-04-01T00:00:00Z", "SIGHUP");
    let (status, log) = ctl.finish();
    assert!(status.success(), "{status:?}\n{log}");
    assert_all_answered(&log, 3, 0);
    assert!(said(&log, "serving ")[0].contains("pinned by --no-reload"), "{log}");
    assert_eq!(lines_with(&log, "reloading is off").len(), 1, "{log}");
    assert!(said(&log, "reloaded ").is_empty(), "{log}");
}

#[test]
fn a_supervising_client_gets_the_pipe_setpoint_from_a_pipe_artifact_swapped_in() {
    let f = files();
    let air = variant("2018-04-01T00:00:00Z", 18.0);
    write_atomic(&f.path, &encode(&air)).unwrap();
    let mut ctl = Controller::start(&f.path, &[]);
    let supervised = |i| {
        let mut r = request(i);
        r["supervise"] = json!(true);
        r
    };
    let first = ctl.ask(&supervised(0));
    assert_plan(&first, &id_of(&encode(&air)), "2018-04-01T00:00:00Z", "air");
    assert!(
        first.get("pipe_setpoint_c").is_none() && first["air_margin_k"].is_number(),
        "{first}"
    );
    // The same house re-fitted as pipe-heated (its last state the rail's water).
    let mut pipe = variant("2018-05-01T00:00:00Z", 18.0);
    let n = pipe.model.states.len();
    pipe.model.states[n - 1] = "pipe".into();
    let pipe_bytes = encode(&pipe);
    write_atomic(&f.path, &pipe_bytes).unwrap();
    let req = supervised(1);
    let ans = ctl.ask(&req);
    assert_plan(&ans, &id_of(&pipe_bytes), "2018-05-01T00:00:00Z", "pipe");
    let fresh = fresh_answer(pipe, &req);
    assert!(ans["pipe_setpoint_c"].is_number(), "{ans}");
    assert_eq!(ans["pipe_setpoint_c"], fresh["pipe_setpoint_c"], "{ans} vs {fresh}");
    assert_eq!(ans["air_margin_k"], fresh["air_margin_k"]);
    let asked = ctl.asked;
    let (status, log) = ctl.finish();
    assert!(status.success(), "{status:?}\n{log}");
    assert_all_answered(&log, asked, 0);
}
