//! The whole pipeline (`ddrmpc-train run`: import → forecast → fit → audit →
//! simulate → report) on a short window of each site, checking the reports'
//! structure and their internal consistency against the trajectories.
//! The full-season runs are the main job, not a test.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// Decision hours of the full `run` per site. The DDRMPC step is built for
/// the release binary; in the unoptimised test profile it takes seconds, and
/// `run` has five DDRMPC strategies, so the full run stays short here while
/// the cheaper strategies get a whole day below.
const HOURS: usize = 3;
/// Decision hours of the `simulate` run with PB, RBC, CEMPC and RMPC_6 (a day: both floors).
const SIM_HOURS: usize = 24;

const STRATEGIES: [&str; 41] = [
    "PB",
    "RBC",
    "CEMPC",
    "RMPC_0",
    "RMPC_1",
    "RMPC_2",
    "RMPC_3",
    "RMPC_4",
    "RMPC_5",
    "RMPC_6",
    "DDRMPC",
    "DDRMPC_e10",
    "DDRMPC_e20",
    "DDRMPC_e30",
    "DDRMPC_wide",
    "DDRMPC_lead",
    "DDRMPC_lead_e10",
    "DDRMPC_lead_e20",
    "DDRMPC_lead_e30",
    "DDRMPC_lead_wide",
    "DDRMPC_lcs",
    "DDRMPC_lcs_e10",
    "DDRMPC_lcs_e20",
    "DDRMPC_lcs_e30",
    "DDRMPC_lcs_wide",
    "DDRMPC_reg",
    "DDRMPC_reg_e10",
    "DDRMPC_reg_e20",
    "DDRMPC_reg_e30",
    "DDRMPC_reg_wide",
    "PB_sub",
    "LOOP",
    "LOOP_m0.00",
    "LOOP_m0.10",
    "LOOP_m0.20",
    "LOOP_m0.30",
    "LOOP_m0.50",
    "LOOP_m0.75",
    "LOOP_m1.00",
    "LOOP_m1.50",
    "CEMPC_15m",
];

/// Days of the training season `run` tunes LOOP on here (the main job: all of it).
const TUNING_DAYS: &str = "3";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn train_bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ddrmpc-train"));
    c.current_dir(root());
    c
}

fn run_ok(mut c: Command) -> String {
    let out = c.output().expect("run ddrmpc-train");
    assert!(
        out.status.success(),
        "{c:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 stdout")
}

/// One row of trajectories.csv.
struct Row {
    floor_c: f64,
    air_c: f64,
    heating_w: f64,
    vented_kwh: f64,
    degree_min: f64,
}

fn trajectories(dir: &Path) -> BTreeMap<String, Vec<Row>> {
    let text = std::fs::read_to_string(dir.join("trajectories.csv")).expect("trajectories.csv");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(
            "strategy,time_utc,checked_time_utc,floor_c,air_c,heating_w,vented_kwh,ambient_c,ghi_w_m2,status,\
             degree_min_below,min_margin_k"
        )
    );
    let mut out: BTreeMap<String, Vec<Row>> = BTreeMap::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 12, "{line}");
        let num = |i: usize| f[i].parse::<f64>().unwrap_or_else(|_| panic!("field {i} of {line}"));
        assert!(
            ["optimal", "soft", "fallback", "rule", "loop"].contains(&f[9]),
            "{line}"
        );
        // The hour's end is one of its sub-steps: a deficit there is a deficit at the sub-steps.
        assert!(num(11) <= num(4) - num(3) + 1e-9, "{line}");
        assert!(num(10) >= 0.0 && (num(10) > 0.0 || num(11) >= -1e-3), "{line}");
        out.entry(f[0].to_string()).or_default().push(Row {
            floor_c: num(3),
            air_c: num(4),
            heating_w: num(5),
            vented_kwh: num(6),
            degree_min: num(10),
        });
    }
    out
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

/// Structure and internal consistency of one run's reports.
fn check_reports(dir: &Path, hours: usize, strategies: &[&str]) -> Value {
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary.json")).unwrap();
    for key in ["site", "train_season", "eval_season", "hours", "sets", "strategies"] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(summary["hours"].as_u64(), Some(hours as u64));
    for set in ["ambient", "solar"] {
        for key in ["n_train", "n_calib", "n_sv", "n_bsv", "nu", "theta", "coverage_eval"] {
            assert!(summary["sets"][set].get(key).is_some(), "sets.{set} lacks {key}");
        }
        assert!(summary["sets"][set]["n_sv"].as_u64().unwrap() > 0);
    }
    let traj = trajectories(dir);
    let got: Vec<&str> = summary["strategies"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    let mut want: Vec<&str> = strategies.to_vec();
    want.sort();
    assert_eq!(got, want);
    let table3 = std::fs::read_to_string(dir.join("table3_totals.csv")).unwrap();
    let tables_md = std::fs::read_to_string(dir.join("tables.md")).unwrap();
    for name in strategies {
        let s = &summary["strategies"][*name];
        let rows = &traj[*name];
        assert_eq!(rows.len(), hours, "{name}");
        // Energy = Σ u·Δt; violations recomputed from air against the floor of the checked hour.
        let energy_mwh: f64 = rows.iter().map(|r| r.heating_w * 3600.0 / 3.6e9).sum();
        let deficits: Vec<f64> = rows.iter().map(|r| r.floor_c - r.air_c).filter(|d| *d > 1e-3).collect();
        let vented_mwh: f64 = rows.iter().map(|r| r.vented_kwh / 1e3).sum();
        assert!(
            close(f(s, "energy_mwh"), energy_mwh, 1e-9),
            "{name}: {} vs {energy_mwh}",
            s["energy_mwh"]
        );
        assert!(close(f(s, "violation_kh"), deficits.iter().sum(), 1e-9), "{name}");
        assert!(
            close(
                f(s, "violation_pct"),
                100.0 * deficits.len() as f64 / hours as f64,
                1e-12
            ),
            "{name}"
        );
        assert!(close(f(s, "vented_mwh"), vented_mwh, 1e-9), "{name}");
        let degree_min: f64 = rows.iter().map(|r| r.degree_min).sum();
        assert!(close(f(s, "degree_minutes_below"), degree_min, 1e-9), "{name}");
        assert!(
            rows.iter()
                .all(|r| r.heating_w >= 0.0 && r.heating_w <= 300_000.0 + 1e-6),
            "{name}: heating out of [0, u_max]"
        );
        assert!(
            f(s, "step_ms_p99") >= f(s, "step_ms_p50") && f(s, "step_ms_p50") >= 0.0,
            "{name}"
        );
        // Months add up to the total.
        let months = s["months"].as_object().unwrap();
        assert!(!months.is_empty());
        let month_energy: f64 = months.values().map(|m| f(m, "energy_mwh")).sum();
        assert!(
            close(month_energy, energy_mwh, 1e-9),
            "{name}: months {month_energy} vs {energy_mwh}"
        );
        let month_kh: f64 = months.values().map(|m| f(m, "violation_kh")).sum();
        assert!(close(month_kh, f(s, "violation_kh"), 1e-9), "{name}");
        // Table III carries the same totals.
        let line = table3
            .lines()
            .find(|l| l.split(',').next() == Some(*name))
            .unwrap_or_else(|| panic!("{name} in table III"));
        let e3: f64 = line.split(',').nth(1).unwrap().parse().unwrap();
        assert!(close(e3, energy_mwh, 1e-5), "{name}: table III {e3} vs {energy_mwh}");
        assert!(
            tables_md.contains(&format!("| {name} |")),
            "{name} missing from tables.md"
        );
    }
    if strategies.contains(&"PB") {
        let pb = &summary["strategies"]["PB"];
        assert!(close(f(pb, "extra_energy_pct"), 0.0, 1e-12));
        // PB knows the weather: no hourly MPC that is at least as safe can use less
        // energy (1 % slack for the receding horizon, which is not a full-season
        // optimum). A supervised loop acts every minute: PB, holding the hour, is
        // not its bound.
        for name in strategies
            .iter()
            .filter(|n| n.contains("MPC") && !n.starts_with("SUP_"))
        {
            let s = &summary["strategies"][*name];
            if f(s, "violation_kh") <= f(pb, "violation_kh") + 1e-9 {
                assert!(
                    f(pb, "energy_mwh") <= 1.01 * f(s, "energy_mwh") + 1e-3,
                    "PB {} MWh above {name} {} MWh",
                    pb["energy_mwh"],
                    s["energy_mwh"]
                );
            }
        }
    }
    summary
}

/// `regimes`: `run --regimes`, so the artifacts carry the context-conditioned
/// sets and the DDRMPC_reg family runs (the last five of [`STRATEGIES`]).
fn pipeline(site: &str, name: &str, regimes: bool) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut c = train_bin();
    c.args(["run", "--site", site, "--out"])
        .arg(&out)
        .args(["--hours", &HOURS.to_string(), "--strategies", "all"])
        .args(["--loop-tuning-days", TUNING_DAYS]);
    if regimes {
        c.arg("--regimes");
    }
    let stdout = run_ok(c);
    assert!(stdout.contains("Table I") && stdout.contains("Table III"), "{stdout}");
    for file in [
        "observations.csv",
        "forecasts.csv",
        "artifact.ddrmpc",
        "artifact-wide.ddrmpc",
        "audit.txt",
        "audit.json",
        "table1_energy.md",
        "table1_energy.csv",
        "table2_violation.md",
        "table2_violation.csv",
        "table3_totals.md",
        "frontier.csv",
    ] {
        assert!(out.join(file).is_file(), "{site}: {file} missing");
    }
    let strategies: Vec<&str> = STRATEGIES
        .iter()
        .copied()
        .filter(|n| regimes || !n.starts_with("DDRMPC_reg"))
        .collect();
    assert_eq!(
        strategies.iter().filter(|n| n.starts_with("DDRMPC_reg")).count(),
        if regimes { 5 } else { 0 }
    );
    let summary = check_reports(&out, HOURS, &strategies);
    let tuning = std::fs::read_to_string(out.join("loop_tuning.md")).expect("loop_tuning.md");
    assert!(tuning.contains("LOOP: margin"), "{tuning}");
    let audit_txt = std::fs::read_to_string(out.join("audit.txt")).unwrap();
    assert_eq!(
        audit_txt.contains("solar regime sun, forecast clear"),
        regimes,
        "{audit_txt}"
    );
    assert_eq!(summary["site"].as_str(), Some(name));
    for set in ["ambient", "solar"] {
        assert_eq!(
            summary["sets"][set]["n_calib"].as_u64(),
            Some(45),
            "{set}: the paper's N_calib"
        );
    }

    // `simulate` on the artifact `run` wrote: the paper's plant (no vents) and a finer plant.
    // `simulate` of `hours` hours of `strategies` on the files `run` wrote.
    let simulate = |hours: &str, strategies: &str| {
        let mut c = train_bin();
        c.args(["simulate", "--site", site, "--artifact"])
            .arg(out.join("artifact.ddrmpc"))
            .arg("--observations")
            .arg(out.join("observations.csv"))
            .arg("--forecasts")
            .arg(out.join("forecasts.csv"))
            .args(["--hours", hours, "--strategies", strategies]);
        c
    };
    let sim_out = dir.path().join("sim");
    let mut c = simulate("24", "PB,RBC,CEMPC,RMPC_6");
    c.args(["--no-ventilation", "--plant-nodes-per-layer", "3", "--out"])
        .arg(&sim_out);
    run_ok(c);
    let s = check_reports(&sim_out, SIM_HOURS, &["PB", "RBC", "CEMPC", "RMPC_6"]);
    for name in ["PB", "RBC", "CEMPC", "RMPC_6"] {
        assert_eq!(
            f(&s["strategies"][name], "vented_mwh"),
            0.0,
            "{name} vented without vents"
        );
    }

    // Two hours of `strategies` on the artifact `run` wrote: must fail, naming `expected`.
    let refused = |strategies: &str, expected: &str| {
        let mut c = simulate("2", strategies);
        c.arg("--out").arg(dir.path().join("refused"));
        let o = c.output().unwrap();
        assert!(!o.status.success(), "{strategies} accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(expected), "{strategies}: {err}");
    };
    // A name that is not a strategy is refused, naming it.
    refused("PB,MAGIC", "MAGIC");
    // On the hourly plant the default set leaves out what decides inside the
    // hour; named, PB_sub is refused with the reason.
    let hourly_out = dir.path().join("hourly");
    let mut c = simulate("2", "all");
    c.args(["--substep-s", "3600", "--out"]).arg(&hourly_out);
    run_ok(c);
    let hourly: Value =
        serde_json::from_str(&std::fs::read_to_string(hourly_out.join("summary.json")).unwrap()).unwrap();
    let names: Vec<&String> = hourly["strategies"].as_object().unwrap().keys().collect();
    assert!(names.iter().any(|n| *n == "PB"), "{names:?}");
    assert!(
        names.iter().all(|n| !n.starts_with("LOOP") && *n != "PB_sub"),
        "{names:?}"
    );
    let mut c = simulate("2", "PB,PB_sub");
    c.args(["--substep-s", "3600", "--out"])
        .arg(dir.path().join("refused-hourly"));
    let o = c.output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("plant sub-steps (3600 s)"));
    // Without regimes in the artifact, asking for the family names what is missing.
    if !regimes {
        refused("PB,DDRMPC_reg", "sets.solar_regimes");
    }
}

/// The pipe-heated greenhouse: a five-node model, the water limit, LOOP's cascade.
#[test]
fn nyc_pipes_short_window() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let names = [
        "PB",
        "PB_sub",
        "CEMPC",
        "RMPC_3",
        "DDRMPC_lcs",
        "LOOP",
        "LOOP_m1.00",
        "SUP_CEMPC",
        "SUP_RMPC_3_m0.00",
        "SUP_RMPC_3_m1.00",
    ];
    let mut c = train_bin();
    c.args([
        "run",
        "--site",
        "data/sites/nyc-jfk.toml",
        "--spec",
        "data/greenhouse-pipes.toml",
        "--out",
    ])
    .arg(&out)
    .args([
        "--hours",
        "4",
        "--strategies",
        &names.join(","),
        "--loop-tuning-days",
        TUNING_DAYS,
    ]);
    run_ok(c);
    let summary = check_reports(&out, 4, &names);
    let tuning = std::fs::read_to_string(out.join("loop_tuning.md")).expect("loop_tuning.md");
    assert!(tuning.contains("water loop"), "the pipe loop is a cascade: {tuning}");
    // The supervised loop under the same plan: a higher margin holds the air higher.
    let energy = |name: &str| f(&summary["strategies"][name], "energy_mwh");
    assert!(
        energy("SUP_RMPC_3_m1.00") > energy("SUP_RMPC_3_m0.00"),
        "{} vs {}",
        energy("SUP_RMPC_3_m1.00"),
        energy("SUP_RMPC_3_m0.00")
    );
    the_pipe_artifact_keeps_its_water_limit(&out.join("artifact.ddrmpc"));
}

/// The fitted pipe artifact carries the boiler's limit (`node_limit`,
/// ARCHITECTURE §5.1), and a controller built from it without options
/// keeps the planned water at or below it where a plan without it would not.
fn the_pipe_artifact_keeps_its_water_limit(path: &Path) {
    use ddrmpc_online::step::{Controller, ControllerOptions, Mode, NodeLimit, StepInput};
    let art = ddrmpc_online::encoding::load(path).expect("the pipe artifact loads");
    let spec = ddrmpc_train::spec::GreenhouseSpec::load(&root().join("data/greenhouse-pipes.toml")).unwrap();
    let max_c = spec.heater.pipe.as_ref().unwrap().max_water_c;
    let limit = art.node_limit.clone().expect("a pipe artifact carries the water limit");
    assert_eq!((limit.state.as_str(), limit.max_c), ("pipe", max_c));
    let (node, _) = art.node_limit().unwrap();
    let h = art.horizon;
    let mut x0 = vec![10.0; art.model.n_states()];
    x0[node] = max_c - 0.5;
    let (ambient, solar, floors) = (vec![-10.0; h], vec![0.0; h], vec![25.0; h]);
    let input = StepInput {
        time_utc: 1_515_000_000,
        x0_c: &x0,
        forecast_ambient_c: &ambient,
        forecast_solar_w_m2: &solar,
        floors_c: &floors,
    };
    let water = |h_w: &[f64]| -> Vec<f64> {
        let mut x = x0.clone();
        (0..h)
            .map(|k| {
                x = art.model.step(&x, h_w[k], &[solar[k], ambient[k], art.site.ground_c]);
                x[node]
            })
            .collect()
    };
    let free = ControllerOptions {
        node_limit: Some(NodeLimit { node, max_c: 1e6 }),
        ..ControllerOptions::default()
    };
    for mode in [Mode::Cempc, Mode::DdrmpcLeadCs] {
        let unlimited = Controller::new(&art, mode, free).unwrap().step(&input);
        let w = water(&unlimited.policy.h_w);
        assert!(
            w.iter().any(|t| *t > max_c + 0.1),
            "{mode:?}: the unlimited plan overheats: {w:?}"
        );
        let out = Controller::new(&art, mode, ControllerOptions::default())
            .unwrap()
            .step(&input);
        let w = water(&out.policy.h_w);
        assert!(w.iter().all(|t| *t <= max_c + 1e-6), "{mode:?}: {w:?} above {max_c}");
    }
}

#[test]
fn chicago_pipeline_short_window() {
    pipeline("data/sites/chicago-ohare.toml", "chicago-ohare", true);
}

#[test]
fn nyc_pipeline_short_window() {
    pipeline("data/sites/nyc-jfk.toml", "nyc-jfk", false);
}

/// An unknown strategy name is refused before anything is imported or fitted.
#[test]
fn run_refuses_an_unknown_strategy_before_the_fit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut c = train_bin();
    c.args(["run", "--site", "data/sites/nyc-jfk.toml", "--out"])
        .arg(&out)
        .args(["--strategies", "PB,MAGIC"]);
    let o = c.output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("unknown strategy `MAGIC`"), "{err}");
    assert!(!out.exists(), "nothing written before the refusal");
}
