//! The spec reader against the shipped spec and every refusal.

use super::*;

fn default_text() -> String {
    std::fs::read_to_string(default_spec_path()).expect("data/greenhouse.toml is readable")
}

/// The default spec with the first line starting `key =` after `[table]` replaced.
fn with_value(table: &str, key: &str, value: &str) -> String {
    let text = default_text();
    let mut out = String::new();
    let mut in_table = false;
    let mut done = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            in_table = t == table;
        }
        if in_table && !done && t.starts_with(&format!("{key} =")) {
            out.push_str(&format!("{key} = {value}\n"));
            done = true;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    assert!(done, "{table} {key} not found in the default spec");
    out
}

fn refused(text: &str) -> SpecError {
    GreenhouseSpec::parse(text, "test.toml").expect_err("the spec must be refused")
}

fn assert_names(err: &SpecError, key: &str) {
    let msg = err.to_string();
    assert!(msg.contains(key), "message `{msg}` does not name `{key}`");
    assert!(msg.starts_with("test.toml"), "message `{msg}` does not name the file");
}

#[test]
fn default_spec_parses_with_paper_figures() {
    let spec = GreenhouseSpec::load(&default_spec_path()).unwrap();
    assert_eq!(spec.geometry.footprint_m2(), 520.0);
    assert_eq!(spec.geometry.volume_m3(), 2080.0);
    assert_eq!(spec.elements.roof.area_m2, 520.0);
    assert_eq!(spec.elements.walls.area_m2, 424.0);
    assert_eq!(spec.elements.floor.area_m2, 520.0);
    assert_eq!(spec.heater.max_power_w, 300_000.0);
    assert_eq!(spec.ground.temp_c, 18.0);
    assert_eq!(spec.infiltration.air_changes_per_h, 0.75);
    let l = &spec.elements.roof.layers[0];
    // Areal mass 1.7 kg/m² and U ≈ 3.0 W/m²K incl. films (data sheets).
    assert!((l.density_kg_per_m3 * l.thickness_m - 1.7).abs() < 1e-12);
    let u = 1.0
        / (1.0 / spec.elements.roof.inside_surface_w_per_m2k
            + l.thickness_m / l.conductivity_w_per_mk
            + 1.0 / spec.elements.roof.outside_surface_w_per_m2k);
    assert!((u - 3.0).abs() < 0.02, "U = {u}");
}

#[test]
fn refuses_unknown_key() {
    let text = default_text().replace("[elements.roof]\n", "[elements.roof]\ncolour_rgb = 3\n");
    let e = refused(&text);
    assert!(e.to_string().contains("colour_rgb"), "{e}");
    assert!(e.to_string().contains("unknown field"), "{e}");
}

#[test]
fn refuses_unknown_element() {
    let text = format!("{}\n[elements.door]\narea_m2 = 2.0\n", default_text());
    let e = refused(&text);
    assert!(e.to_string().contains("door"), "{e}");
}

#[test]
fn refuses_unknown_top_level_table() {
    let text = format!("{}\n[ventilation]\nrate = 1.0\n", default_text());
    let e = refused(&text);
    assert!(e.to_string().contains("ventilation"), "{e}");
}

#[test]
fn refuses_missing_elements() {
    for element in ["roof", "walls", "floor"] {
        let text = default_text();
        // Drop the element table and its layers.
        let start = text.find(&format!("[elements.{element}]")).unwrap();
        let rest = &text[start + 1..];
        let next = ["[elements.roof]", "[elements.walls]", "[elements.floor]"]
            .iter()
            .filter_map(|t| rest.find(t).map(|p| p + start + 1))
            .min()
            .unwrap_or(text.len());
        let cut = format!("{}{}", &text[..start], &text[next..]);
        let e = refused(&cut);
        assert_names(&e, &format!("elements.{element}"));
        assert_eq!(e.key(), Some(format!("elements.{element}").as_str()));
    }
}

#[test]
fn refuses_non_positive_layer_figures() {
    for (element, field) in [
        ("roof", "thickness_m"),
        ("roof", "conductivity_w_per_mk"),
        ("walls", "density_kg_per_m3"),
        ("floor", "thickness_m"),
        ("floor", "specific_heat_j_per_kgk"),
        ("floor", "conductivity_w_per_mk"),
    ] {
        for bad in ["0.0", "-0.01"] {
            let text = with_value(&format!("[[elements.{element}.layers]]"), field, bad);
            let e = refused(&text);
            let key = format!("elements.{element}.layers[0].{field}");
            assert_names(&e, &key);
            assert_eq!(e.key(), Some(key.as_str()));
        }
    }
}

#[test]
fn refuses_empty_construction() {
    let text = default_text();
    let start = text.find("[[elements.walls.layers]]").unwrap();
    let end = text.find("[elements.floor]").unwrap();
    let cut = format!("{}layers = []\n{}", &text[..start], &text[end..]);
    let e = refused(&cut);
    assert_names(&e, "elements.walls.layers");
}

#[test]
fn refuses_non_positive_sizes_and_areas() {
    for (table, key, full) in [
        ("[geometry]", "length_m", "geometry.length_m"),
        ("[geometry]", "width_m", "geometry.width_m"),
        ("[geometry]", "height_m", "geometry.height_m"),
        ("[elements.roof]", "area_m2", "elements.roof.area_m2"),
        ("[elements.walls]", "area_m2", "elements.walls.area_m2"),
        ("[elements.floor]", "area_m2", "elements.floor.area_m2"),
        (
            "[elements.roof]",
            "inside_surface_w_per_m2k",
            "elements.roof.inside_surface_w_per_m2k",
        ),
        (
            "[elements.walls]",
            "outside_surface_w_per_m2k",
            "elements.walls.outside_surface_w_per_m2k",
        ),
        (
            "[elements.floor]",
            "inside_surface_w_per_m2k",
            "elements.floor.inside_surface_w_per_m2k",
        ),
        ("[air]", "density_kg_per_m3", "air.density_kg_per_m3"),
        ("[air]", "specific_heat_j_per_kgk", "air.specific_heat_j_per_kgk"),
    ] {
        for bad in ["0.0", "-1.0"] {
            let e = refused(&with_value(table, key, bad));
            assert_names(&e, full);
            assert_eq!(e.key(), Some(full));
        }
    }
}

#[test]
fn refuses_negative_rates_and_resistances() {
    let e = refused(&with_value("[infiltration]", "air_changes_per_h", "-0.5"));
    assert_names(&e, "infiltration.air_changes_per_h");
    let e = refused(&with_value("[ground]", "slab_to_ground_resistance_m2k_per_w", "-0.1"));
    assert_names(&e, "ground.slab_to_ground_resistance_m2k_per_w");
    let e = refused(&with_value("[air]", "internal_mass_multiplier", "0.5"));
    assert_names(&e, "air.internal_mass_multiplier");
}

#[test]
fn refuses_zero_heater() {
    let e = refused(&with_value("[heater]", "max_power_w", "0.0"));
    assert_names(&e, "heater.max_power_w");
    let e = refused(&with_value("[heater]", "max_power_w", "-300000.0"));
    assert_names(&e, "heater.max_power_w");
}

#[test]
fn refuses_cover_passing_and_absorbing_more_than_it_receives() {
    let e = refused(&with_value("[solar]", "absorptance", "0.25"));
    assert_names(&e, "solar.absorptance");
    assert!(e.to_string().contains("solar.transmittance + solar.absorptance"), "{e}");
}

#[test]
fn refuses_fractions_outside_unit_interval() {
    for (key, bad) in [
        ("transmittance", "1.2"),
        ("transmittance", "-0.1"),
        ("absorptance", "-0.05"),
        ("to_floor_fraction", "1.5"),
        ("to_air_fraction", "-0.4"),
    ] {
        let e = refused(&with_value("[solar]", key, bad));
        assert_names(&e, &format!("solar.{key}"));
    }
}

#[test]
fn refuses_solar_split_not_summing_to_one() {
    let e = refused(&with_value("[solar]", "to_air_fraction", "0.30"));
    assert_names(&e, "solar.to_air_fraction");
    assert!(
        e.to_string()
            .contains("solar.to_floor_fraction + solar.to_air_fraction"),
        "{e}"
    );
}

#[test]
fn refuses_non_finite_numbers() {
    for (table, key, full, bad) in [
        ("[ground]", "temp_c", "ground.temp_c", "nan"),
        ("[geometry]", "length_m", "geometry.length_m", "inf"),
        (
            "[[elements.floor.layers]]",
            "density_kg_per_m3",
            "elements.floor.layers[0].density_kg_per_m3",
            "nan",
        ),
        ("[solar]", "transmittance", "solar.transmittance", "nan"),
        (
            "[air]",
            "internal_mass_multiplier",
            "air.internal_mass_multiplier",
            "inf",
        ),
    ] {
        let e = refused(&with_value(table, key, bad));
        assert_names(&e, full);
        assert!(e.to_string().contains("finite"), "{e}");
    }
}

#[test]
fn refuses_missing_field_naming_it() {
    let text = default_text().replace("height_m = 4.0\n", "");
    let e = refused(&text);
    assert!(e.to_string().contains("height_m"), "{e}");
}

#[test]
fn names_the_file_it_cannot_read() {
    let e = GreenhouseSpec::load(Path::new("/nonexistent/greenhouse.toml")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/greenhouse.toml"), "{e}");
}
