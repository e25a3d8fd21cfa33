use super::*;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    fs::create_dir_all(p.parent().unwrap()).unwrap();
    fs::write(&p, text).unwrap();
    p
}

const BODY: &str = r#"
name = "test"
latitude_deg = 41.96
longitude_deg = -87.932
utc_offset_h = -6
train = { start = "2016-01-01", end = "2016-06-30" }
eval = { start = "2017-01-01", end = "2017-05-31" }
[weather]
format = "isd-lite"
"#;

#[test]
fn seasons_are_local_dates_inclusive_and_paths_resolve_site_dir_then_root() {
    let root = tempfile::tempdir().unwrap();
    let proj = root.path().join("checkout");
    write(&proj, "Cargo.toml", "[workspace]\nmembers = []\n");
    write(&proj, "data/noaa/a.gz", "x");
    write(&proj, "data/sites/b.txt", "x");
    write(&proj, "data/nyc/c.csv.gz", "x");
    let text = format!("{BODY}files = [\"data/noaa/a.gz\", \"b.txt\", \"data/nyc/c.csv.gz\"]\n");
    let site = Site::load(&write(&proj, "data/sites/s.toml", &text)).unwrap();
    // 2016-01-01 00:00 CST = 06:00 UTC (`date -u -d '2016-01-01 06:00' +%s`).
    assert_eq!(site.train.start_utc, 1_451_628_000);
    // Jan..Jun 2016 = 182 days (leap year).
    assert_eq!(site.train.hours(), 182 * 24);
    assert_eq!(site.eval.hours(), 151 * 24);
    assert_eq!(site.ground_c, DEFAULT_GROUND_C);
    let files = &site.weather.files;
    assert!(files[0].ends_with("checkout/data/noaa/a.gz"), "{files:?}");
    assert!(files[1].ends_with("checkout/data/sites/b.txt"), "{files:?}");
    assert!(files[2].ends_with("checkout/data/nyc/c.csv.gz"), "{files:?}");
    assert_eq!(site.import_seasons(), vec![site.train, site.eval]);
}

#[test]
fn refusals_name_the_key() {
    let root = tempfile::tempdir().unwrap();
    let proj = root.path().join("checkout");
    write(&proj, "Cargo.toml", "[workspace]\n");
    let escape = format!("{BODY}files = [\"../../etc/passwd\"]\n");
    let e = Site::load(&write(&proj, "data/sites/e.toml", &escape)).unwrap_err();
    assert!(matches!(e, SiteError::PathEscapes { .. }), "{e}");
    // A sibling of the checkout is outside the project, even when it exists.
    write(root.path(), "shared/c.csv", "x");
    let sibling = format!("{BODY}files = [\"../shared/c.csv\"]\n");
    let e = Site::load(&write(&proj, "data/sites/s.toml", &sibling)).unwrap_err();
    assert!(matches!(e, SiteError::PathEscapes { .. }), "{e}");
    assert!(
        e.to_string().contains("weather.files") && e.to_string().contains("../shared/c.csv"),
        "{e}"
    );
    // `..` may step back inside the directory it is resolved against.
    write(&proj, "data/noaa/a.gz", "x");
    let inside = format!("{BODY}files = [\"data/sites/../noaa/a.gz\"]\n");
    let site = Site::load(&write(&proj, "data/sites/i.toml", &inside)).unwrap();
    assert!(
        site.weather.files[0].ends_with("checkout/data/noaa/a.gz"),
        "{:?}",
        site.weather.files
    );
    let missing = format!("{BODY}files = [\"nope.gz\"]\n");
    let e = Site::load(&write(&proj, "data/sites/m.toml", &missing))
        .unwrap_err()
        .to_string();
    assert!(e.contains("weather.files") && e.contains("nope.gz"), "{e}");
    let bad_date = format!("{}files = [\"x\"]\n", BODY.replace("2016-06-30", "2016-06-31"));
    let e = Site::load(&write(&proj, "data/sites/d.toml", &bad_date))
        .unwrap_err()
        .to_string();
    assert!(e.contains("train.end") && e.contains("2016-06-31"), "{e}");
    let bad_lat = format!("{}files = [\"x\"]\n", BODY.replace("41.96", "141.96"));
    let e = Site::load(&write(&proj, "data/sites/l.toml", &bad_lat))
        .unwrap_err()
        .to_string();
    assert!(e.contains("latitude_deg"), "{e}");
    let unknown = format!("{BODY}files = [\"x\"]\ncolour = 1\n");
    let e = Site::load(&write(&proj, "data/sites/u.toml", &unknown))
        .unwrap_err()
        .to_string();
    assert!(e.contains("colour"), "{e}");
}
