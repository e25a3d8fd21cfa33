//! Identification of a pipe-heated greenhouse (`data/greenhouse-pipes.toml`,
//! ARCHITECTURE §2.1) from a log with the measured pipe water, on plants
//! simulated over the real Chicago O'Hare weather of February 2017: the
//! rail's heat transfer and capacity (and the house's parameters) are
//! recovered from the unperturbed spec, the fit is not stopped by the rail's
//! design check, the predictor of the exact model predicts air and water
//! exactly, and the commands (`log`, `identify`, `model`) write, read
//! and refuse the logs and specs as documented.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use ddrmpc_online::time::parse_utc;
use ddrmpc_train::discretize::GreenhouseModel;
use ddrmpc_train::formats::log::{log_csv_string, parse_log, GreenhouseLog};
use ddrmpc_train::formats::observations::ObservationRow;
use ddrmpc_train::identify::params::{Param, PIPE_PARAMS};
use ddrmpc_train::identify::predict::{plan_windows, Window, WindowRules};
use ddrmpc_train::identify::{default_params, identify, spec_windows, Identification, IdentifyOptions};
use ddrmpc_train::import::{import_site, ImportOptions};
use ddrmpc_train::kalman::NoiseAssumptions;
use ddrmpc_train::plantlog::{design, generate_log, LinearPlant, LogOptions, PlantDesign};
use ddrmpc_train::rc::NodeResolution;
use ddrmpc_train::site::Site;
use ddrmpc_train::spec::GreenhouseSpec;

/// Two weeks of February 2017: the first week fits, the second is held out.
const START: &str = "2017-02-01T00:00:00Z";
const HOURS: usize = 14 * 24;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn pipes_path() -> PathBuf {
    root().join("data/greenhouse-pipes.toml")
}

fn weather() -> &'static [ObservationRow] {
    static W: OnceLock<Vec<ObservationRow>> = OnceLock::new();
    W.get_or_init(|| {
        let site = Site::load(&root().join("data/sites/chicago-ohare.toml")).unwrap();
        import_site(&site, ImportOptions::default()).unwrap().0
    })
}

fn base() -> GreenhouseSpec {
    GreenhouseSpec::load(&pipes_path()).unwrap()
}

fn log_of(d: &PlantDesign, seed: u64) -> GreenhouseLog {
    let plant = LinearPlant::build(d);
    let g = generate_log(
        &plant,
        weather(),
        &LogOptions::new(parse_utc(START).unwrap(), HOURS, seed),
    )
    .unwrap();
    let text = log_csv_string(&g.rows);
    assert!(text.starts_with("time_utc,air_c,heating_w,temp_c,ghi_w_m2,pipe_c\n"));
    parse_log(Path::new(&format!("{}.csv", d.name)), &text).unwrap()
}

/// Print the estimates against the truth and check each within `rel` of it
/// and within 4 standard errors, from a start at least twice as far.
fn check_recovery(id: &Identification, truth: &GreenhouseSpec, rel: f64) {
    for e in &id.estimates {
        let t = e.param.value(truth);
        let err = (e.value - t).abs();
        eprintln!(
            "{:<20} true {:>12.5e} fitted {:>12.5e} ± {:>10.3e} ({:+.2} %, {:.1} std) start {:>12.5e}",
            e.param.name(),
            t,
            e.value,
            e.std,
            100.0 * (e.value / t - 1.0),
            err / e.std,
            e.spec_value
        );
        assert!(e.determined(), "{} not determined: {e:?}", e.param.name());
        assert!(err <= rel * t, "{}: {} vs {t}", e.param.name(), e.value);
        assert!(err <= 4.0 * e.std, "{}: off by {err}, std {}", e.param.name(), e.std);
        if (e.spec_value - t).abs() > 1e-9 * t {
            assert!(
                (e.spec_value - t).abs() > 2.0 * err,
                "{}: the start was not far",
                e.param.name()
            );
        }
    }
}

#[test]
fn recovers_the_rail_and_the_house_of_a_pipe_heated_plant_with_the_model_structure() {
    // The `params` plant on the pipes spec: UA x0.8, air capacity x1.5,
    // floor capacity x1.3, transmittance 0.70, sun to the air 0.25, and the
    // rail's heat transfer x0.85 and capacity x1.2.
    let d = design("params", &base()).unwrap();
    let truth = &d.spec;
    let p = truth.heater.pipe.as_ref().unwrap();
    assert!((p.heat_transfer_factor - 0.85).abs() < 1e-12 && (p.capacity_factor - 1.2).abs() < 1e-12);
    let log = log_of(&d, 1);
    let options = IdentifyOptions {
        params: default_params(&base()),
        ..IdentifyOptions::default()
    };
    assert_eq!(options.params.len(), 7);
    let id = identify(&base(), &log, &options).unwrap();
    eprintln!(
        "{} iterations ({}), cost {:.1} -> {:.3}, pipe weight {:?}",
        id.iterations, id.termination, id.cost_start, id.cost_end, id.pipe_weight
    );
    check_recovery(&id, truth, 0.05);
    // The rail's two values within 2 % of the truth.
    for e in id.estimates.iter().filter(|e| PIPE_PARAMS.contains(&e.param)) {
        let t = e.param.value(truth);
        assert!(
            (e.value / t - 1.0).abs() <= 0.02,
            "{}: {} vs {t}",
            e.param.name(),
            e.value
        );
    }
    let w = id.pipe_weight.unwrap();
    assert!(w > 0.0 && w < 1.0, "the water's errors weigh less than the air's: {w}");
    // Held out, the identified model predicts air and water at most half as
    // badly as the spec's.
    let v = &id.validation;
    let pv = id.pipe_validation.as_ref().unwrap();
    for (what, spec_h, fit_h) in [
        ("air", v.spec_holdout.h_step.all_k, v.identified_holdout.h_step.all_k),
        (
            "water",
            pv.spec_holdout.h_step.all_k,
            pv.identified_holdout.h_step.all_k,
        ),
    ] {
        eprintln!("held-out 5-step RMSE of the {what}: spec {spec_h:.3} K, identified {fit_h:.3} K");
        assert!(fit_h <= 0.5 * spec_h, "{what}: {fit_h} vs spec {spec_h}");
    }
    // The identified rail carries the design load (UA is lower too): the spec passes its checks.
    GreenhouseModel::from_spec(id.spec.clone(), NodeResolution::PerElement).unwrap();
}

#[test]
fn the_fit_goes_past_the_design_check_to_the_logs_rail() {
    // Only the rail differs from the spec (heat transfer x0.85, capacity x1.2):
    // the house's design load now needs water above the boiler's 95 °C, so the
    // truth fails the design check. The fit starts from the spec and reaches it.
    let mut d = design("spec", &base()).unwrap();
    d.name = "rail".into();
    for (p, f) in [(Param::PipeHeatTransfer, 0.85), (Param::PipeCapacity, 1.2)] {
        let v = p.value(&d.spec);
        p.set(&mut d.spec, f * v);
    }
    let err = GreenhouseModel::from_spec(d.spec.clone(), NodeResolution::PerElement)
        .unwrap_err()
        .to_string();
    assert!(err.contains("heater.pipe.length_per_floor_m2"), "{err}");
    let log = log_of(&d, 2);
    let options = IdentifyOptions {
        params: PIPE_PARAMS.to_vec(),
        ..IdentifyOptions::default()
    };
    let id = identify(&base(), &log, &options).unwrap();
    check_recovery(&id, &d.spec, 0.02);
    let e = GreenhouseModel::from_spec(id.spec.clone(), NodeResolution::PerElement)
        .unwrap_err()
        .to_string();
    assert!(e.contains("the rail cannot carry the design load"), "{e}");
}

#[test]
fn predictions_of_the_exact_pipe_model_match_an_independent_plant_simulation() {
    // A noiseless log of the pipes spec's own plant (plantlog's matrices, vents
    // and boiler limit): once settled, the predictor measuring air and water
    // predicts both exactly, at every lead.
    let d = design("spec", &base()).unwrap();
    let plant = LinearPlant::build(&d);
    let mut o = LogOptions::new(parse_utc(START).unwrap(), HOURS, 3);
    o.measurement_std_k = 0.0;
    o.process_std_air_k = 0.0;
    o.pipe_measurement_std_k = 0.0;
    let g = generate_log(&plant, weather(), &o).unwrap();
    let log = parse_log(Path::new("exact.csv"), log_csv_string(&g.rows)).unwrap();
    let rules = WindowRules {
        horizon: 5,
        burn_in_h: 150,
        max_air_c: 34.5,
        ground_c: 18.0,
    };
    let plan = plan_windows(&log, &rules);
    assert!(plan.windows.len() > 60 && plan.windows.iter().all(|w| w.pipe.len() == 5));
    let windows = spec_windows(&base(), &log, &rules, &plan, &NoiseAssumptions::default()).unwrap();
    let worst = |f: fn(&Window) -> &Vec<Option<f64>>| {
        windows
            .iter()
            .flat_map(|w| f(w).iter().flatten())
            .fold(0.0f64, |m, e| m.max(e.abs()))
    };
    let (air, water) = (worst(|w| &w.errors), worst(|w| &w.pipe_errors));
    assert!(
        air < 1e-3 && water < 1e-3,
        "largest errors: air {air} K, water {water} K"
    );
    let leads: usize = windows.iter().map(|w| w.pipe_errors.iter().flatten().count()).sum();
    assert!(leads > 300, "{leads} water targets");
    // A rail 15 % weaker than the plant's predicts the water worse by far.
    let mut weak = base();
    let v = Param::PipeHeatTransfer.value(&weak);
    Param::PipeHeatTransfer.set(&mut weak, 0.85 * v);
    let off = spec_windows(&weak, &log, &rules, &plan, &NoiseAssumptions::default()).unwrap();
    let off_water = off
        .iter()
        .flat_map(|w| w.pipe_errors.iter().flatten())
        .fold(0.0f64, |m, e| m.max(e.abs()));
    assert!(off_water > 0.5, "{off_water}");
}

fn train_bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ddrmpc-train"));
    c.current_dir(root());
    c
}

fn ok(c: &mut Command) -> String {
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "{:?} failed:\n{}\n{}",
        c,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn refused(c: &mut Command) -> String {
    let out = c.output().unwrap();
    assert!(!out.status.success(), "{c:?} should fail");
    String::from_utf8(out.stderr).unwrap()
}

/// `log` of the `params` plant on `spec` into `out`, 14 days from 1 February 2017.
fn log_command(spec: &str, out: &Path, truth: Option<&Path>) -> String {
    let mut c = train_bin();
    c.args(["log", "--plant", "params", "--site", "data/sites/chicago-ohare.toml"])
        .args(["--spec", spec, "--start", "2017-02-01", "--days", "14"])
        .args(["-o", out.to_str().unwrap()]);
    if let Some(t) = truth {
        c.args(["--truth", t.to_str().unwrap()]);
    }
    ok(&mut c)
}

#[test]
fn commands_log_and_identify_a_pipe_heated_greenhouse_and_refuse_mismatched_logs() {
    let dir = tempfile::tempdir().unwrap();
    let (log, truth, out) = (
        dir.path().join("pipes-log.csv"),
        dir.path().join("truth.toml"),
        dir.path().join("identified.toml"),
    );
    let text = log_command("data/greenhouse-pipes.toml", &log, Some(&truth));
    assert!(text.contains("pipe_heat_transfer") && text.contains("pipe_c"), "{text}");
    let header = std::fs::read_to_string(&log).unwrap();
    assert!(header.starts_with("time_utc,air_c,heating_w,temp_c,ghi_w_m2,pipe_c\n"));
    // The truth is a pipe spec with the plant's rail.
    let t = GreenhouseSpec::load(&truth).unwrap();
    let tp = t.heater.pipe.as_ref().expect("the truth keeps the rail");
    assert!((tp.heat_transfer_factor - 0.85).abs() < 1e-12 && (tp.capacity_factor - 1.2).abs() < 1e-12);

    let report = ok(train_bin()
        .args([
            "identify",
            "--log",
            log.to_str().unwrap(),
            "--spec",
            "data/greenhouse-pipes.toml",
        ])
        .args(["-o", out.to_str().unwrap()]));
    assert!(
        report.contains("| pipe_heat_transfer |") && report.contains("| pipe water RMSE [K] |"),
        "{report}"
    );
    let spec = GreenhouseSpec::load(&out).unwrap();
    let rec = spec.identification.as_ref().unwrap();
    assert_eq!(rec.parameters.len(), 7);
    assert_eq!(rec.rmse.len(), 16);
    assert!(rec.pipe_residual_weight.is_some_and(|w| w > 0.0));
    for p in &rec.parameters {
        let param = Param::from_name(&p.name).unwrap();
        let truth_value = param.value(&t);
        assert!(
            p.determined && (p.value / truth_value - 1.0).abs() < 0.05,
            "{p:?} vs {truth_value}"
        );
    }
    let written = std::fs::read_to_string(&out).unwrap();
    assert!(written.contains("kind = \"pipe\"") && written.contains("# identified: pipe_capacity = "));
    // `model` takes it: the identified rail and its design check.
    let json = ok(train_bin().args(["model", "--json", "--spec", out.to_str().unwrap()]));
    let m: serde_json::Value = serde_json::from_str(&json).unwrap();
    let g = m["pipe"]["conductance_w_per_k"].as_f64().unwrap();
    assert!((g - Param::PipeHeatTransfer.value(&spec)).abs() < 1e-6 * g);
    assert!(m["pipe"]["design_water_c"].as_f64().unwrap() <= 95.0);

    // The log of an air-heated plant lacks the water: the pipe spec refuses it.
    let air_log = dir.path().join("air-log.csv");
    log_command("data/greenhouse.toml", &air_log, None);
    assert!(std::fs::read_to_string(&air_log)
        .unwrap()
        .starts_with("time_utc,air_c,heating_w,temp_c,ghi_w_m2\n"));
    let e = refused(
        train_bin()
            .args([
                "identify",
                "--log",
                air_log.to_str().unwrap(),
                "--spec",
                "data/greenhouse-pipes.toml",
            ])
            .args(["-o", out.to_str().unwrap()]),
    );
    assert!(
        e.contains("air-log.csv: line 1: the header lacks column `pipe_c`"),
        "{e}"
    );
    // The pipe log on the air-heated spec: refused naming the column.
    let e = refused(train_bin().args(["identify", "--log", log.to_str().unwrap(), "-o", out.to_str().unwrap()]));
    assert!(
        e.contains("pipes-log.csv: line 1: column 6 `pipe_c`") && e.contains("heater.kind = \"air\""),
        "{e}"
    );
    // A bad water reading names its file, line and column.
    let bad = dir.path().join("bad.csv");
    let mut lines: Vec<String> = header.lines().map(String::from).collect();
    let row = lines[7].rsplit_once(',').unwrap().0.to_string();
    lines[7] = format!("{row},121.5");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let e = refused(
        train_bin()
            .args([
                "identify",
                "--log",
                bad.to_str().unwrap(),
                "--spec",
                "data/greenhouse-pipes.toml",
            ])
            .args(["-o", out.to_str().unwrap()]),
    );
    assert!(e.contains("bad.csv: line 8: column `pipe_c`"), "{e}");
}
