//! The `[identification]` table of an identified spec, and the spec writer.
//!
//! `ddrmpc-train identify` writes a complete spec (every key of
//! `data/greenhouse.toml`, the fitted values in place) followed by
//!
//! ```toml
//! [identification]
//! log = "greenhouse-log.csv"
//! log_sha256 = "…"
//! start_spec = "data/greenhouse.toml"
//! start_spec_sha256 = "…"
//! horizon_h = 5
//! …
//! [[identification.parameters]]
//! name = "envelope_ua"
//! unit = "W/K"
//! spec_value = 3342.4
//! value = 2702.9
//! std = 31.5
//! determined = true
//! [[identification.rmse]]
//! model = "identified"
//! part = "holdout"
//! lead_h = 5
//! all_k = 0.41
//! …
//! ```
//!
//! On a pipe-heated spec the table also holds `pipe_measurement_std_k`,
//! `pipe_residual_weight` (the water errors' weight in the cost) and
//! `[[identification.rmse]]` entries with `output = "pipe"` (the water's
//! RMSE; entries without `output` are the air's).
//!
//! The table is optional in a spec. When present, serde refuses unknown keys
//! and [`IdentificationRecord::check`] refuses non-finite numbers, unknown
//! parameter names and a record whose fitted values are not the spec's own
//! (a spec edited after identification must drop or redo its record).

use std::fmt::Write as _;

use serde::Deserialize;

use super::params::Param;
use crate::spec::{CoverElement, GreenhouseSpec, Heater, HeaterKind, Layer, Solar, SpecError};

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterRecord {
    pub name: String,
    pub unit: String,
    pub spec_value: f64,
    pub value: f64,
    /// Absent when the data do not bound it (singular information matrix).
    pub std: Option<f64>,
    pub determined: bool,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RmseRecord {
    /// `pipe` for the pipe water's RMSE; absent for the air's.
    pub output: Option<String>,
    /// `spec` or `identified`.
    pub model: String,
    /// `fit` or `holdout`.
    pub part: String,
    pub lead_h: usize,
    pub n_all: usize,
    pub n_night: usize,
    pub n_sunlit: usize,
    /// Absent when the class has no error samples.
    pub all_k: Option<f64>,
    pub night_k: Option<f64>,
    pub sunlit_k: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentificationRecord {
    pub log: String,
    pub log_sha256: String,
    pub start_spec: String,
    pub start_spec_sha256: String,
    pub horizon_h: usize,
    pub fit_start_utc: String,
    pub holdout_start_utc: String,
    pub end_utc: String,
    pub windows_fit: usize,
    pub windows_holdout: usize,
    pub optimiser: String,
    pub iterations: u64,
    pub termination: String,
    pub cost_start: f64,
    pub cost_end: f64,
    pub process_std_air_k: f64,
    pub process_std_other_k: f64,
    pub measurement_std_k: f64,
    /// A pipe-heated greenhouse: the water sensor's assumed std [K] and the
    /// weight of the water's errors in the cost.
    pub pipe_measurement_std_k: Option<f64>,
    pub pipe_residual_weight: Option<f64>,
    pub parameters: Vec<ParameterRecord>,
    pub rmse: Vec<RmseRecord>,
}

/// The spec error for `key` = `value` of the record in `origin`.
fn invalid_key(origin: &str, key: String, value: f64, why: &str) -> SpecError {
    SpecError::Invalid {
        origin: origin.to_string(),
        key,
        value,
        why: why.to_string(),
    }
}

/// Refuse a value of the record that is not a finite number.
fn finite_key(origin: &str, key: String, v: f64) -> Result<(), SpecError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid_key(origin, key, v, "must be a finite number"))
    }
}

/// Relative tolerance between a record's value and the spec's.
const VALUE_MATCH_REL_TOL: f64 = 1e-9;

impl IdentificationRecord {
    /// Check the record against the validated `spec` it came with.
    pub fn check(&self, origin: &str, spec: &GreenhouseSpec) -> Result<(), SpecError> {
        let invalid = |key: String, value: f64, why: &str| invalid_key(origin, key, value, why);
        let finite = |key: String, v: f64| finite_key(origin, key, v);
        for (key, v) in [
            ("cost_start", self.cost_start),
            ("cost_end", self.cost_end),
            ("process_std_air_k", self.process_std_air_k),
            ("process_std_other_k", self.process_std_other_k),
            ("measurement_std_k", self.measurement_std_k),
            ("pipe_measurement_std_k", self.pipe_measurement_std_k.unwrap_or(0.0)),
            ("pipe_residual_weight", self.pipe_residual_weight.unwrap_or(0.0)),
        ] {
            finite(format!("identification.{key}"), v)?;
        }
        if self.horizon_h == 0 {
            return Err(invalid("identification.horizon_h".into(), 0.0, "must be at least 1"));
        }
        for (i, p) in self.parameters.iter().enumerate() {
            let key = |f: &str| format!("identification.parameters[{i}].{f}");
            let param = Param::from_name(&p.name).ok_or_else(|| SpecError::Parse {
                origin: origin.to_string(),
                message: format!(
                    "{}: unknown parameter {:?} (known: {})",
                    key("name"),
                    p.name,
                    super::params::ALL.map(|p| p.name()).join(", ")
                ),
            })?;
            if !param.applies(spec) {
                return Err(SpecError::Parse {
                    origin: origin.to_string(),
                    message: format!(
                        "{}: parameter {:?} describes a pipe rail, and the spec heats the air (heater.kind = \"air\")",
                        key("name"),
                        p.name
                    ),
                });
            }
            finite(key("spec_value"), p.spec_value)?;
            finite(key("value"), p.value)?;
            if let Some(s) = p.std {
                finite(key("std"), s)?;
                if s < 0.0 {
                    return Err(invalid(key("std"), s, "must not be negative"));
                }
            }
            let actual = param.value(spec);
            if (actual - p.value).abs() > VALUE_MATCH_REL_TOL * actual.abs().max(1e-300) {
                return Err(invalid(
                    key("value"),
                    p.value,
                    &format!(
                        "the spec's own {} is {actual}: the record does not describe this spec (drop or redo the \
                         [identification] table after editing)",
                        p.name
                    ),
                ));
            }
        }
        self.check_rmse(origin)
    }

    /// The `[[identification.rmse]]` entries: known model, part and output, RMSE finite and not negative.
    fn check_rmse(&self, origin: &str) -> Result<(), SpecError> {
        let invalid = |key: String, value: f64, why: &str| invalid_key(origin, key, value, why);
        let finite = |key: String, v: f64| finite_key(origin, key, v);
        for (i, r) in self.rmse.iter().enumerate() {
            let key = |f: &str| format!("identification.rmse[{i}].{f}");
            if !matches!(r.model.as_str(), "spec" | "identified") || !matches!(r.part.as_str(), "fit" | "holdout") {
                return Err(SpecError::Parse {
                    origin: origin.to_string(),
                    message: format!(
                        "{}/{}: model must be `spec` or `identified`, part `fit` or `holdout` (got {:?}, {:?})",
                        key("model"),
                        key("part"),
                        r.model,
                        r.part
                    ),
                });
            }
            if r.output.as_deref().is_some_and(|o| o != "pipe") {
                return Err(SpecError::Parse {
                    origin: origin.to_string(),
                    message: format!(
                        "{}: must be `pipe` (the water's RMSE) or absent (the air's), got {:?}",
                        key("output"),
                        r.output
                    ),
                });
            }
            for (f, v) in [("all_k", r.all_k), ("night_k", r.night_k), ("sunlit_k", r.sunlit_k)] {
                if let Some(v) = v {
                    finite(key(f), v)?;
                    if v < 0.0 {
                        return Err(invalid(key(f), v, "must not be negative"));
                    }
                }
            }
        }
        Ok(())
    }
}

/// TOML of a float: shortest round-trip form, always with a decimal point or exponent.
fn num(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains(['.', 'e', 'E']) || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

fn string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// Per-key comments: `key` → comment lines (without `#`).
pub type Notes = std::collections::BTreeMap<String, String>;

fn line(out: &mut String, notes: &Notes, key_path: &str, key: &str, value: String) {
    if let Some(n) = notes.get(key_path) {
        for l in n.lines() {
            let _ = writeln!(out, "# {l}");
        }
    }
    let _ = writeln!(out, "{key} = {value}");
}

fn layers(out: &mut String, notes: &Notes, element: &str, ls: &[Layer]) {
    for (i, l) in ls.iter().enumerate() {
        let _ = writeln!(out, "\n[[elements.{element}.layers]]");
        let p = |k: &str| format!("elements.{element}.layers[{i}].{k}");
        line(out, notes, &p("material"), "material", string(&l.material));
        line(out, notes, &p("thickness_m"), "thickness_m", num(l.thickness_m));
        line(
            out,
            notes,
            &p("conductivity_w_per_mk"),
            "conductivity_w_per_mk",
            num(l.conductivity_w_per_mk),
        );
        line(
            out,
            notes,
            &p("density_kg_per_m3"),
            "density_kg_per_m3",
            num(l.density_kg_per_m3),
        );
        line(
            out,
            notes,
            &p("specific_heat_j_per_kgk"),
            "specific_heat_j_per_kgk",
            num(l.specific_heat_j_per_kgk),
        );
    }
}

fn cover(out: &mut String, notes: &Notes, name: &str, e: &CoverElement) {
    let _ = writeln!(out, "\n[elements.{name}]");
    let p = |k: &str| format!("elements.{name}.{k}");
    line(out, notes, &p("construction"), "construction", string(&e.construction));
    line(out, notes, &p("area_m2"), "area_m2", num(e.area_m2));
    line(
        out,
        notes,
        &p("inside_surface_w_per_m2k"),
        "inside_surface_w_per_m2k",
        num(e.inside_surface_w_per_m2k),
    );
    line(
        out,
        notes,
        &p("outside_surface_w_per_m2k"),
        "outside_surface_w_per_m2k",
        num(e.outside_surface_w_per_m2k),
    );
    layers(out, notes, name, &e.layers);
}

/// `[solar]`.
fn solar(out: &mut String, notes: &Notes, s: &Solar) {
    let _ = writeln!(out, "\n[solar]");
    for (key, v) in [
        ("transmittance", s.transmittance),
        ("absorptance", s.absorptance),
        ("to_floor_fraction", s.to_floor_fraction),
        ("to_air_fraction", s.to_air_fraction),
    ] {
        line(out, notes, &format!("solar.{key}"), key, num(v));
    }
}

/// `[heater]` and, with a pipe rail, `kind = "pipe"` and `[heater.pipe]`.
fn heater(out: &mut String, notes: &Notes, h: &Heater) {
    let _ = writeln!(out, "\n[heater]");
    if h.kind == HeaterKind::Pipe {
        line(out, notes, "heater.kind", "kind", string("pipe"));
    }
    line(out, notes, "heater.max_power_w", "max_power_w", num(h.max_power_w));
    let Some(p) = &h.pipe else { return };
    let _ = writeln!(out, "\n[heater.pipe]");
    for (key, v) in [
        ("outer_diameter_m", p.outer_diameter_m),
        ("wall_thickness_m", p.wall_thickness_m),
        ("length_per_floor_m2", p.length_per_floor_m2),
        ("water_density_kg_per_m3", p.water_density_kg_per_m3),
        ("water_specific_heat_j_per_kgk", p.water_specific_heat_j_per_kgk),
        ("steel_density_kg_per_m3", p.steel_density_kg_per_m3),
        ("steel_specific_heat_j_per_kgk", p.steel_specific_heat_j_per_kgk),
        ("emissivity", p.emissivity),
        ("receiver_emissivity", p.receiver_emissivity),
        ("radiation_to_air_fraction", p.radiation_to_air_fraction),
        ("radiation_to_floor_fraction", p.radiation_to_floor_fraction),
        ("radiation_to_cover_fraction", p.radiation_to_cover_fraction),
        ("operating_pipe_c", p.operating_pipe_c),
        ("operating_air_c", p.operating_air_c),
        ("max_water_c", p.max_water_c),
        ("design_air_c", p.design_air_c),
        ("design_outside_c", p.design_outside_c),
        ("heat_transfer_factor", p.heat_transfer_factor),
        ("capacity_factor", p.capacity_factor),
    ] {
        line(out, notes, &format!("heater.pipe.{key}"), key, num(v));
    }
}

/// The complete spec as TOML (`header` as leading comment lines, `notes`
/// before their keys), then `record` as the `[identification]` table.
pub fn spec_toml(spec: &GreenhouseSpec, header: &str, notes: &Notes, record: Option<&IdentificationRecord>) -> String {
    let mut out = String::new();
    for l in header.lines() {
        let _ = writeln!(out, "# {l}");
    }
    let g = &spec.geometry;
    let _ = writeln!(out, "\n[geometry]");
    line(&mut out, notes, "geometry.length_m", "length_m", num(g.length_m));
    line(&mut out, notes, "geometry.width_m", "width_m", num(g.width_m));
    line(&mut out, notes, "geometry.height_m", "height_m", num(g.height_m));
    let a = &spec.air;
    let _ = writeln!(out, "\n[air]");
    line(
        &mut out,
        notes,
        "air.density_kg_per_m3",
        "density_kg_per_m3",
        num(a.density_kg_per_m3),
    );
    line(
        &mut out,
        notes,
        "air.specific_heat_j_per_kgk",
        "specific_heat_j_per_kgk",
        num(a.specific_heat_j_per_kgk),
    );
    line(
        &mut out,
        notes,
        "air.internal_mass_multiplier",
        "internal_mass_multiplier",
        num(a.internal_mass_multiplier),
    );
    let _ = writeln!(out, "\n[infiltration]");
    line(
        &mut out,
        notes,
        "infiltration.air_changes_per_h",
        "air_changes_per_h",
        num(spec.infiltration.air_changes_per_h),
    );
    solar(&mut out, notes, &spec.solar);
    heater(&mut out, notes, &spec.heater);
    let _ = writeln!(out, "\n[ground]");
    line(&mut out, notes, "ground.temp_c", "temp_c", num(spec.ground.temp_c));
    line(
        &mut out,
        notes,
        "ground.slab_to_ground_resistance_m2k_per_w",
        "slab_to_ground_resistance_m2k_per_w",
        num(spec.ground.slab_to_ground_resistance_m2k_per_w),
    );
    let e = &spec.elements;
    cover(&mut out, notes, "roof", &e.roof);
    cover(&mut out, notes, "walls", &e.walls);
    let _ = writeln!(out, "\n[elements.floor]");
    line(
        &mut out,
        notes,
        "elements.floor.construction",
        "construction",
        string(&e.floor.construction),
    );
    line(
        &mut out,
        notes,
        "elements.floor.area_m2",
        "area_m2",
        num(e.floor.area_m2),
    );
    line(
        &mut out,
        notes,
        "elements.floor.inside_surface_w_per_m2k",
        "inside_surface_w_per_m2k",
        num(e.floor.inside_surface_w_per_m2k),
    );
    layers(&mut out, notes, "floor", &e.floor.layers);
    if let Some(r) = record {
        record_toml(&mut out, r);
    }
    out
}

fn record_toml(out: &mut String, r: &IdentificationRecord) {
    let _ = writeln!(out, "\n[identification]");
    for (k, v) in [
        ("log", &r.log),
        ("log_sha256", &r.log_sha256),
        ("start_spec", &r.start_spec),
        ("start_spec_sha256", &r.start_spec_sha256),
    ] {
        let _ = writeln!(out, "{k} = {}", string(v));
    }
    let _ = writeln!(out, "horizon_h = {}", r.horizon_h);
    for (k, v) in [
        ("fit_start_utc", &r.fit_start_utc),
        ("holdout_start_utc", &r.holdout_start_utc),
        ("end_utc", &r.end_utc),
    ] {
        let _ = writeln!(out, "{k} = {}", string(v));
    }
    let _ = writeln!(out, "windows_fit = {}", r.windows_fit);
    let _ = writeln!(out, "windows_holdout = {}", r.windows_holdout);
    let _ = writeln!(out, "optimiser = {}", string(&r.optimiser));
    let _ = writeln!(out, "iterations = {}", r.iterations);
    let _ = writeln!(out, "termination = {}", string(&r.termination));
    let _ = writeln!(out, "cost_start = {}", num(r.cost_start));
    let _ = writeln!(out, "cost_end = {}", num(r.cost_end));
    let _ = writeln!(out, "process_std_air_k = {}", num(r.process_std_air_k));
    let _ = writeln!(out, "process_std_other_k = {}", num(r.process_std_other_k));
    let _ = writeln!(out, "measurement_std_k = {}", num(r.measurement_std_k));
    for (k, v) in [
        ("pipe_measurement_std_k", r.pipe_measurement_std_k),
        ("pipe_residual_weight", r.pipe_residual_weight),
    ] {
        if let Some(v) = v {
            let _ = writeln!(out, "{k} = {}", num(v));
        }
    }
    for p in &r.parameters {
        let _ = writeln!(out, "\n[[identification.parameters]]");
        let _ = writeln!(out, "name = {}", string(&p.name));
        let _ = writeln!(out, "unit = {}", string(&p.unit));
        let _ = writeln!(out, "spec_value = {}", num(p.spec_value));
        let _ = writeln!(out, "value = {}", num(p.value));
        if let Some(s) = p.std {
            let _ = writeln!(out, "std = {}", num(s));
        }
        let _ = writeln!(out, "determined = {}", p.determined);
    }
    for m in &r.rmse {
        let _ = writeln!(out, "\n[[identification.rmse]]");
        if let Some(o) = &m.output {
            let _ = writeln!(out, "output = {}", string(o));
        }
        let _ = writeln!(out, "model = {}", string(&m.model));
        let _ = writeln!(out, "part = {}", string(&m.part));
        let _ = writeln!(out, "lead_h = {}", m.lead_h);
        let _ = writeln!(out, "n_all = {}", m.n_all);
        let _ = writeln!(out, "n_night = {}", m.n_night);
        let _ = writeln!(out, "n_sunlit = {}", m.n_sunlit);
        for (k, v) in [("all_k", m.all_k), ("night_k", m.night_k), ("sunlit_k", m.sunlit_k)] {
            if let Some(v) = v {
                let _ = writeln!(out, "{k} = {}", num(v));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::default_spec_path;

    #[test]
    fn the_written_spec_reads_back_as_the_spec_air_and_pipe_heated() {
        let air = default_spec_path();
        for path in [air.clone(), air.with_file_name("greenhouse-pipes.toml")] {
            let mut spec = GreenhouseSpec::load(&path).unwrap();
            if let Some(p) = spec.heater.pipe.as_mut() {
                p.heat_transfer_factor = 0.85;
                p.capacity_factor = 1.2;
            }
            let mut notes = Notes::new();
            notes.insert("heater.pipe.capacity_factor".into(), "identified: pipe_capacity".into());
            let text = spec_toml(&spec, "a spec", &notes, None);
            let back = GreenhouseSpec::parse(&text, "written").unwrap();
            assert_eq!(back, spec, "{}", path.display());
            assert_eq!(
                text.contains("# identified: pipe_capacity\ncapacity_factor = 1.2\n"),
                spec.heater.pipe.is_some(),
                "{text}"
            );
        }
    }
}
