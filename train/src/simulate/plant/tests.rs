use super::*;
use crate::discretize::greenhouse_model;
use crate::rc::NodeResolution;
use crate::spec::default_spec_path;
use std::num::NonZeroUsize;

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn toy_model() -> DiscreteModel {
    DiscreteModel {
        states: names(&["air", "floor"]),
        disturbances: names(&["solar", "ambient", "ground"]),
        dt_s: 3600.0,
        a: vec![vec![0.5, 0.2], vec![0.1, 0.8]],
        b_u: vec![1e-5, 2e-6],
        b_v: vec![vec![1e-3, 0.25, 0.05], vec![4e-3, 0.02, 0.08]],
        b_w: vec![vec![0.25, 1e-3], vec![0.02, 4e-3]],
    }
}

#[test]
fn one_step_matches_hand_calculation() {
    let m = toy_model();
    let plant = Plant::new(m.clone(), &[1.0, 1.0], &m.states, 3600.0, None, 18.0).unwrap();
    let mut x = vec![20.0, 16.0];
    let mut scratch = Vec::new();
    let s = plant.step(&mut x, &mut scratch, 100_000.0, 300.0, -5.0, 4.0);
    // air:   0.5·20 + 0.2·16 + 1e-5·1e5 + 1e-3·300 + 0.25·(−5) + 0.05·18
    //      = 10 + 3.2 + 1 + 0.3 − 1.25 + 0.9 = 14.15
    // floor: 0.1·20 + 0.8·16 + 2e-6·1e5 + 4e-3·300 + 0.02·(−5) + 0.08·18
    //      = 2 + 12.8 + 0.2 + 1.2 − 0.1 + 1.44 = 17.54
    assert!((x[0] - 14.15).abs() < 1e-12, "{}", x[0]);
    assert!((x[1] - 17.54).abs() < 1e-12, "{}", x[1]);
    assert_eq!(s.vented_j, 0.0);
    // Same as the online model's own step.
    let y = m.step(&[20.0, 16.0], 100_000.0, &[300.0, -5.0, 18.0]);
    assert!((y[0] - x[0]).abs() < 1e-12 && (y[1] - x[1]).abs() < 1e-12);
}

/// Capacity 1000 J/K and conductance chosen so that e^{−G Δt / C} = 1/2.
fn half_vent() -> Ventilation {
    Ventilation {
        max_air_c: 35.0,
        exchange_w_per_k: 1000.0 * std::f64::consts::LN_2 / 3600.0,
        air_capacity_j_per_k: 1000.0,
    }
}

#[test]
fn vents_cap_exactly_at_35_when_capacity_suffices() {
    let v = half_vent();
    // Air 36, outside 10: capacity (36 − 10)/2 = 13 K ≥ the 1 K excess.
    let out = v.apply(36.0, 10.0, 3600.0);
    assert_eq!(out.air_c, 35.0);
    assert!((out.removed_j - 1000.0).abs() < 1e-9);
    // Below the cap nothing happens.
    let out = v.apply(34.0, 10.0, 3600.0);
    assert_eq!((out.air_c, out.removed_j), (34.0, 0.0));
}

#[test]
fn vents_remove_exactly_the_capacity_when_it_does_not_suffice() {
    let v = half_vent();
    // Air 40, outside 34: capacity (40 − 34)/2 = 3 K < the 5 K excess → 37 °C.
    assert!((v.capacity_drop_k(40.0, 34.0, 3600.0) - 3.0).abs() < 1e-12);
    let out = v.apply(40.0, 34.0, 3600.0);
    assert!((out.air_c - 37.0).abs() < 1e-12, "{}", out.air_c);
    assert!((out.removed_j - 3000.0).abs() < 1e-9);
    // Outside hotter than inside: the vents cannot cool at all.
    let out = v.apply(40.0, 41.0, 3600.0);
    assert_eq!((out.air_c, out.removed_j), (40.0, 0.0));
}

#[test]
fn default_vents_follow_the_spec() {
    let gm = greenhouse_model(&default_spec_path(), NodeResolution::PerElement).unwrap();
    let v = Ventilation::for_model(&gm);
    // ρ c V = 1.2 · 1006 · 2080; G_v = ρcV · 30/3600; C_air = 3 ρcV; G_v Δt / C_air = 10.
    let rho_c_v = 1.2 * 1006.0 * 2080.0;
    assert!((v.exchange_w_per_k - rho_c_v * 30.0 / 3600.0).abs() < 1e-9 * rho_c_v);
    assert!((v.air_capacity_j_per_k - 3.0 * rho_c_v).abs() < 1e-9 * rho_c_v);
    let cap = v.capacity_drop_k(45.0, 35.0, 3600.0);
    assert!((cap - 10.0 * (1.0 - (-10.0f64).exp())).abs() < 1e-12, "{cap}");
    // 10 K above ambient 35 cannot quite be vented down to 35.
    let out = v.apply(45.0, 35.0, 3600.0);
    assert!(out.air_c > 35.0 && out.air_c < 35.001, "{}", out.air_c);
}

#[test]
fn fine_plant_maps_to_element_means() {
    let coarse = greenhouse_model(&default_spec_path(), NodeResolution::PerElement).unwrap();
    let fine = greenhouse_model(
        &default_spec_path(),
        NodeResolution::PerLayer(NonZeroUsize::new(3).unwrap()),
    )
    .unwrap();
    let plant = Plant::new(
        fine.discrete.clone(),
        &fine.continuous.capacities_j_per_k,
        &coarse.discrete.states,
        3600.0,
        None,
        18.0,
    )
    .unwrap();
    let x: Vec<f64> = (0..fine.discrete.n_states()).map(|i| i as f64).collect();
    let mut out = vec![0.0; 4];
    plant.controller_state(&x, &mut out);
    // air = node 0; floor = mean(1, 2, 3); roof = mean(4, 5, 6); wall = mean(7, 8, 9).
    let expect = [0.0, 2.0, 5.0, 8.0];
    for (o, e) in out.iter().zip(expect) {
        assert!((o - e).abs() < 1e-9, "{out:?}");
    }
    // A node that matches no controller state is refused.
    assert!(StateMap::new(&names(&["air", "floorx"]), &[1.0, 1.0], &names(&["air", "floor"])).is_err());
}

fn pipes_path() -> std::path::PathBuf {
    default_spec_path().with_file_name("greenhouse-pipes.toml")
}

#[test]
fn minute_substeps_compose_to_the_hourly_zoh() {
    for spec in [default_spec_path(), pipes_path()] {
        let gm = greenhouse_model(&spec, NodeResolution::PerElement).unwrap();
        let m = &gm.discrete;
        let hourly = Plant::new(
            m.clone(),
            &gm.continuous.capacities_j_per_k,
            &m.states,
            3600.0,
            None,
            18.0,
        )
        .unwrap();
        let minute = hourly.clone().with_substep(&gm.continuous, 60.0).unwrap();
        assert_eq!(minute.substeps_per_hour, 60);
        let mut scratch = Vec::new();
        let x0: Vec<f64> = (0..m.n_states()).map(|i| 15.0 + 3.0 * i as f64).collect();
        let (mut a, mut b) = (x0.clone(), x0);
        hourly.step(&mut a, &mut scratch, 80_000.0, 250.0, -7.0, 3.0);
        let s = minute.step(&mut b, &mut scratch, 80_000.0, 250.0, -7.0, 3.0);
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() < 1e-9, "{}: {a:?} vs {b:?}", spec.display());
        }
        assert!((s.delivered_j - 80_000.0 * 3600.0).abs() < 1e-3);
    }
    let gm = greenhouse_model(&default_spec_path(), NodeResolution::PerElement).unwrap();
    let p = Plant::new(
        gm.discrete.clone(),
        &gm.continuous.capacities_j_per_k,
        &gm.discrete.states,
        3600.0,
        None,
        18.0,
    )
    .unwrap();
    assert!(matches!(
        p.clone().with_substep(&gm.continuous, 7.0),
        Err(PlantError::Substep { .. })
    ));
    assert!(p.with_substep(&gm.continuous, 0.0).is_err());
}

#[test]
fn the_boilers_high_limit_holds_the_water_and_cuts_the_heat() {
    let gm = greenhouse_model(&pipes_path(), NodeResolution::PerElement).unwrap();
    let m = &gm.discrete;
    let pipe = m.states.iter().position(|s| s == "pipe").expect("a pipe node");
    assert_eq!(pipe, 4);
    let mut plant = Plant::new(
        m.clone(),
        &gm.continuous.capacities_j_per_k,
        &m.states,
        3600.0,
        None,
        18.0,
    )
    .unwrap()
    .with_substep(&gm.continuous, 60.0)
    .unwrap();
    plant.water_limit = Some(WaterLimit {
        node: pipe,
        max_c: 95.0,
    });
    let mut x = vec![20.0, 19.0, 5.0, 5.0, 94.9];
    let sm = plant.substep_model.clone();
    let free: f64 = (0..5).map(|j| sm.a[pipe][j] * x[j]).sum::<f64>()
        + sm.b_v[pipe][V_SOLAR] * 0.0
        + sm.b_v[pipe][V_AMBIENT] * -10.0
        + sm.b_v[pipe][V_GROUND] * 18.0;
    let want_w = (95.0 - free) / sm.b_u[pipe];
    let mut scratch = Vec::new();
    let s = plant.substep(&mut x, &mut scratch, 300_000.0, 0.0, -10.0, 8.0);
    assert!((x[pipe] - 95.0).abs() < 1e-9, "{x:?}");
    assert!(
        (s.delivered_w - want_w).abs() < 1e-6 * want_w,
        "{} vs {want_w}",
        s.delivered_w
    );
    assert!(s.delivered_w < 300_000.0 && s.delivered_w > 0.0);
    // Below the limit the boiler gives what it is asked.
    let mut y = vec![20.0, 19.0, 5.0, 5.0, 40.0];
    let s = plant.substep(&mut y, &mut scratch, 100_000.0, 0.0, -10.0, 8.0);
    assert_eq!(s.delivered_w, 100_000.0);
}
