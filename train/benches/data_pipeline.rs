//! Import + baseline forecast + error samples of one six-month season
//! (Chicago O'Hare, training season Jan–Jun 2016), timed over several runs.
//!
//! `cargo bench -p ddrmpc-train --bench data_pipeline` prints the median and
//! the range of the wall-clock time per run, and each stage's median.

use std::path::Path;
use std::time::Instant;

use ddrmpc_train::pipeline::{load_site, prepare_site};
use ddrmpc_train::samples::error_samples;

const RUNS: usize = 15;
const HORIZON: usize = 5;

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; a `cargo test --benches` run passes nothing: run once then.
    let runs = if std::env::args().any(|a| a == "--bench") {
        RUNS
    } else {
        1
    };
    let site_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/sites/chicago-ohare.toml");
    let (site, site_file) = load_site(&site_path).expect("site file");
    let work = tempfile::tempdir().expect("temporary directory");
    let (mut total, mut prepare, mut samples_ms) = (Vec::new(), Vec::new(), Vec::new());
    let mut n_samples = 0;
    for _ in 0..runs {
        let start = Instant::now();
        let prepared = prepare_site(&site, site_file.clone(), work.path(), HORIZON).expect("import and forecast");
        let mid = Instant::now();
        let s = error_samples(
            &prepared.observations.rows,
            &prepared.provider,
            &site,
            &site.train,
            HORIZON,
        )
        .expect("error samples");
        let end = Instant::now();
        n_samples = s.len();
        prepare.push((mid - start).as_secs_f64() * 1e3);
        samples_ms.push((end - mid).as_secs_f64() * 1e3);
        total.push((end - start).as_secs_f64() * 1e3);
    }
    let (lo, hi) = total
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(lo, hi), &x| (lo.min(x), hi.max(x)));
    println!(
        "data_pipeline ({} h imported for both seasons, {n_samples} training samples, {runs} runs): \
         median {:.1} ms (range {lo:.1} .. {hi:.1} ms); import + forecast {:.1} ms, error samples {:.1} ms",
        site.train.hours() + site.eval.hours(),
        median(total),
        median(prepare),
        median(samples_ms)
    );
}
