//! The pipe-heated greenhouse (`data/greenhouse-pipes.toml`, ARCHITECTURE
//! §2.1): the fifth node's capacity, conductances and time constant by hand
//! from the tube's dimensions and the convection and radiation laws, the
//! exact ZOH at the pipe's time scale, the steady energy balance, and the
//! refusals of specs whose rail is wrong or cannot carry the design load.

use std::path::PathBuf;

use ddrmpc_train::discretize::{discretize, greenhouse_model, DT_S};
use ddrmpc_train::rc::{Endpoint, NodeResolution, IN_AMBIENT, IN_GROUND, IN_HEATING};
use ddrmpc_train::spec::GreenhouseSpec;

fn pipes() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/greenhouse-pipes.toml")
}

fn text() -> String {
    std::fs::read_to_string(pipes()).unwrap()
}

#[test]
fn the_pipe_node_by_hand() {
    let gm = greenhouse_model(&pipes(), NodeResolution::PerElement).unwrap();
    let net = &gm.network;
    assert_eq!(net.states, ["air", "floor", "roof", "wall", "pipe"]);
    let p = 4;
    // 51 × 2.25 mm tube, 2.6 m per m² over 520 m²: 1352 m of tube.
    let length = 2.6 * 520.0;
    let (od, id) = (0.051, 0.051 - 2.0 * 0.00225);
    let area = |d: f64| std::f64::consts::PI * d * d / 4.0;
    let c_water = area(id) * 983.0 * 4185.0 * length;
    let c_steel = (area(od) - area(id)) * 7850.0 * 460.0 * length;
    let c = net.capacities_j_per_k[p];
    assert!((c - (c_water + c_steel)).abs() < 1e-9 * c, "{c}");
    assert!((c / 1e6 - 11.13).abs() < 0.01, "about 11.1 MJ/K: {c}");
    // Secant coefficients at 55 °C water, 20 °C air.
    let surface = std::f64::consts::PI * od * length;
    let h_conv = 1.99 * 35f64.powf(0.32);
    let (tp, ta) = (328.15f64, 293.15f64);
    let h_rad = 0.88 * 0.9 * 5.670_374_419e-8 * (tp.powi(4) - ta.powi(4)) / (tp - ta);
    let g_total: f64 = net
        .links
        .iter()
        .filter(|l| l.from == p)
        .map(|l| l.conductance_w_per_k)
        .sum();
    assert!(
        (g_total - (h_conv + h_rad) * surface).abs() < 1e-9 * g_total,
        "{g_total} vs {}",
        (h_conv + h_rad) * surface
    );
    let to_air: f64 = net
        .links
        .iter()
        .filter(|l| l.from == p && l.to == Endpoint::Node(0))
        .map(|l| l.conductance_w_per_k)
        .sum();
    assert!((to_air - (h_conv + 0.427 * h_rad) * surface).abs() < 1e-9 * to_air);
    // Nothing of the pipe's heat leaves the house directly.
    assert!(net
        .links
        .iter()
        .all(|l| l.from != p || matches!(l.to, Endpoint::Node(_))));
    // τ = C / ΣG: the rail's time constant, about 74 minutes (length cancels).
    let tau = net.node_time_constants_s()[p];
    assert!((tau - c / g_total).abs() < 1e-9 * tau);
    assert!((tau / 60.0 - 73.7).abs() < 0.2, "{} min", tau / 60.0);
    // The boiler heats the water only.
    let m = &gm.continuous;
    for i in 0..5 {
        assert_eq!(m.e[i][IN_HEATING], if i == p { 1.0 } else { 0.0 });
    }
}

#[test]
fn a_step_of_the_pipe_alone_decays_with_its_time_constant() {
    // With every other node held (a huge capacity), the water relaxes to them
    // as e^{−t/τ}: the exact ZOH over τ leaves 1/e of the difference.
    let mut gm = greenhouse_model(&pipes(), NodeResolution::PerElement).unwrap();
    let tau = gm.network.node_time_constants_s()[4];
    for i in 0..4 {
        gm.network.capacities_j_per_k[i] *= 1e12;
    }
    let cm = gm.network.continuous();
    let d = discretize(&cm, tau);
    let x0 = [20.0, 20.0, 20.0, 20.0, 80.0];
    let x1 = d.step(&x0, 0.0, &[0.0, 20.0, 20.0]);
    let left = (x1[4] - 20.0) / 60.0;
    assert!((left - (-1.0f64).exp()).abs() < 1e-6, "{left}");
}

#[test]
fn the_steady_boiler_power_leaves_through_the_envelope() {
    let gm = greenhouse_model(&pipes(), NodeResolution::PerElement).unwrap();
    let m = &gm.continuous;
    let (out, ground) = (-10.0, 18.0);
    let u = m.steady_heating_w(25.0, 0.0, out, ground);
    let x = m.steady_state(&[u, 0.0, out, ground]);
    assert!((x[0] - 25.0).abs() < 1e-9);
    // Energy balance: what enters from the boiler leaves to ambient and ground.
    let lost: f64 = (0..5)
        .map(|i| m.e[i][IN_AMBIENT] * (x[i] - out) + m.e[i][IN_GROUND] * (x[i] - ground))
        .sum();
    assert!((lost - u).abs() < 1e-6 * u, "{lost} vs {u}");
    // The hourly model is the exact ZOH: one hour of that power keeps the steady state.
    let y = gm.discrete.step(&x, u, &[0.0, out, ground]);
    for (a, b) in x.iter().zip(&y) {
        assert!((a - b).abs() < 1e-9, "{x:?} → {y:?}");
    }
    assert_eq!(gm.discrete.dt_s, DT_S);
    // The water the design load needs is below the high limit (the spec's sizing).
    let design_u = m.steady_heating_w(25.0, 0.0, -20.0, ground);
    let water = m.steady_state(&[design_u, 0.0, -20.0, ground])[4];
    assert!(water <= 95.0 && water > 90.0, "{water}");
}

fn refusal(edit: impl Fn(String) -> String) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("spec.toml");
    std::fs::write(&path, edit(text())).unwrap();
    match greenhouse_model(&path, NodeResolution::PerElement) {
        Ok(_) => panic!("accepted"),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains(&path.display().to_string()), "names the file: {msg}");
            msg
        }
    }
}

#[test]
fn specs_that_cannot_heat_are_refused_naming_the_field() {
    let short = refusal(|t| t.replace("length_per_floor_m2 = 2.6", "length_per_floor_m2 = 2.5"));
    assert!(
        short.contains("heater.pipe.length_per_floor_m2") && short.contains("97.3 °C"),
        "{short}"
    );
    let small_boiler = refusal(|t| t.replace("max_power_w = 300000.0", "max_power_w = 100000.0"));
    assert!(small_boiler.contains("heater.max_power_w"), "{small_boiler}");
    let fractions = refusal(|t| {
        t.replace(
            "radiation_to_cover_fraction = 0.073",
            "radiation_to_cover_fraction = 0.2",
        )
    });
    assert!(
        fractions.contains("heater.pipe.radiation_to_cover_fraction"),
        "{fractions}"
    );
    let no_bore = refusal(|t| t.replace("wall_thickness_m = 0.00225", "wall_thickness_m = 0.03"));
    assert!(no_bore.contains("heater.pipe.wall_thickness_m"), "{no_bore}");
    let hot = refusal(|t| t.replace("max_water_c = 95.0", "max_water_c = 150.0"));
    assert!(hot.contains("heater.pipe.max_water_c"), "{hot}");
    // The identified factors (absent: 1) must be positive.
    for key in ["heat_transfer_factor", "capacity_factor"] {
        let zero = refusal(|t| {
            t.replace(
                "design_outside_c = -20.0",
                &format!("design_outside_c = -20.0\n{key} = 0.0"),
            )
        });
        assert!(zero.contains(&format!("heater.pipe.{key}")), "{zero}");
    }
    let air_kind = refusal(|t| t.replace("kind = \"pipe\"", "kind = \"air\""));
    assert!(air_kind.contains("heater.kind"), "{air_kind}");
    let unknown = refusal(|t| t.replace("kind = \"pipe\"", "kind = \"steam\""));
    assert!(unknown.contains("steam"), "{unknown}");
    let no_rail = GreenhouseSpec::parse(
        &text().replace("[heater.pipe]", "[heater.pipes_elsewhere]"),
        "spec.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(
        no_rail.contains("pipes_elsewhere") || no_rail.contains("heater.pipe"),
        "{no_rail}"
    );
    let t = text();
    let without_rail = format!(
        "{}{}",
        &t[..t.find("[heater.pipe]").unwrap()],
        &t[t.find("[ground]").unwrap()..]
    );
    let missing = GreenhouseSpec::parse(&without_rail, "spec.toml").unwrap_err();
    assert_eq!(missing.key(), Some("heater.pipe"), "{missing}");
}

#[test]
fn the_air_heater_spec_is_unchanged_by_the_kind() {
    // `kind` defaults to air: the default spec and the same spec with `kind = "air"` build one model.
    let default = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/greenhouse.toml");
    let a = greenhouse_model(&default, NodeResolution::PerElement).unwrap();
    let text = std::fs::read_to_string(&default)
        .unwrap()
        .replace("[heater]\n", "[heater]\nkind = \"air\"\n");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("air.toml");
    std::fs::write(&path, text).unwrap();
    let b = greenhouse_model(&path, NodeResolution::PerElement).unwrap();
    assert_eq!(a.discrete, b.discrete);
    assert_eq!(a.discrete.n_states(), 4);
}

#[test]
fn model_prints_the_rail_and_its_design_check() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ddrmpc-train"))
        .args(["model", "--json", "--spec"])
        .arg(pipes())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let p = &v["pipe"];
    let gm = greenhouse_model(&pipes(), NodeResolution::PerElement).unwrap();
    let tau = gm.network.node_time_constants_s()[4];
    assert!((p["time_constant_s"].as_f64().unwrap() - tau).abs() < 1e-6 * tau);
    let water = p["design_water_c"].as_f64().unwrap();
    assert!(water <= p["max_water_c"].as_f64().unwrap(), "{p}");
    assert_eq!(v["states"].as_array().unwrap().len(), 5);
}
