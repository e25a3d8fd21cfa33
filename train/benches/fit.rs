//! The SVC dual's SMO solver alone at N = 1000 and N = 4000 on real error
//! samples of the Chicago O'Hare site, and `fit` end to end (import,
//! forecast, error samples, both sets, artifact bytes), timed over several
//! runs.
//!
//! `cargo bench --workspace --bench fit` prints, per case, the median and the
//! 10th/90th percentiles of the wall-clock time and the ratio of the median
//! to a baseline measured in the same run: one dense N × N matrix–vector
//! product Dα at N = 1000 (10⁶ multiply–adds, the cost of one full gradient
//! of the dual), so that figures from a loaded, shared machine can still be
//! compared. Targets (issue 4): SMO at N = 1000 within 2× of LIBSVM's
//! 3–7 ms, at N = 4000 ≤ 0.5 s; `fit` end to end ≤ 1 s.

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use ddrmpc_online::encoding::encode;
use ddrmpc_train::fit::FitOptions;
use ddrmpc_train::pipeline::{fit_sequence, load_site, prepare_site, Forecaster, Sequence};
use ddrmpc_train::samples::error_samples;

use ddrmpc_train::spec::{default_spec_path, SpecFile};
use ddrmpc_train::svc::{smo, wgik, SmoSettings};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const RUNS_SMO_1000: usize = 31;
const RUNS_SMO_4000: usize = 11;
const RUNS_FIT: usize = 11;
const RUNS_BASELINE: usize = 201;

struct Stats {
    median_ms: f64,
    p10_ms: f64,
    p90_ms: f64,
}

fn stats(mut xs: Vec<f64>) -> Stats {
    xs.sort_by(f64::total_cmp);
    let at = |q: f64| xs[((xs.len() - 1) as f64 * q).round() as usize];
    Stats {
        median_ms: at(0.5),
        p10_ms: at(0.1),
        p90_ms: at(0.9),
    }
}

fn time_ms<T>(runs: usize, mut f: impl FnMut() -> T) -> Vec<f64> {
    (0..runs)
        .map(|_| {
            let start = Instant::now();
            black_box(f());
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect()
}

/// Seeded subsample without replacement (ChaCha8 + Fisher–Yates).
fn subsample(w: &[Vec<f64>], n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut idx: Vec<usize> = (0..w.len()).collect();
    for i in (1..idx.len()).rev() {
        idx.swap(i, rng.random_range(0..=i));
    }
    idx.truncate(n);
    idx.sort_unstable();
    idx.iter().map(|&i| w[i].clone()).collect()
}

/// The whitened L1 distance matrix, as `fit_svc` builds it.
fn dual_problem(samples: &[Vec<f64>]) -> Vec<f64> {
    let q = wgik::whitening(samples).expect("whitening");
    let z: Vec<Vec<f64>> = samples.iter().map(|u| wgik::apply(&q, u)).collect();
    wgik::distance_matrix(&z)
}

fn report(name: &str, s: &Stats, baseline_ms: f64, extra: &str) {
    println!(
        "{name:<34} median {:>9.3} ms  p10 {:>9.3}  p90 {:>9.3}  = {:>7.1} × baseline  {extra}",
        s.median_ms,
        s.p10_ms,
        s.p90_ms,
        s.median_ms / baseline_ms
    );
}

fn main() {
    // `cargo bench` passes `--bench`; a `cargo test --benches` run passes nothing: run once then.
    let full = std::env::args().any(|a| a == "--bench");
    let runs = |n: usize| if full { n } else { 1 };
    let site_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/sites/chicago-ohare.toml");
    let (site, site_file) = load_site(&site_path).expect("site file");
    let work = tempfile::tempdir().expect("temporary directory");
    let options = FitOptions::default();
    let h = options.horizon;
    let spec = SpecFile::read(&default_spec_path()).expect("spec");
    let prepared = prepare_site(&site, site_file.clone(), work.path(), h).expect("import and forecast");
    let obs = &prepared.observations.rows;
    let train = ddrmpc_train::history::training_samples(obs, &prepared.provider, &site, h).expect("training samples");
    let eval = error_samples(obs, &prepared.provider, &site, &site.eval, h).expect("eval samples");

    // Baseline: Dα at N = 1000 on the ambient problem.
    let d1000 = dual_problem(&subsample(&train.ambient, 1000, 1));
    let alpha = vec![1e-3; 1000];
    let baseline = stats(time_ms(runs(RUNS_BASELINE), || {
        let d = black_box(&d1000);
        (0..1000)
            .map(|i| {
                d[i * 1000..(i + 1) * 1000]
                    .iter()
                    .zip(&alpha)
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
            })
            .collect::<Vec<f64>>()
    }));
    println!(
        "fit bench on {} ({} training-season and {} evaluation-season error samples, H = {h})",
        site.name,
        train.len(),
        eval.len()
    );
    report("baseline: D·α at N = 1000", &baseline, baseline.median_ms, "");

    for (set, w_train, w_eval) in [
        ("ambient", &train.ambient, &eval.ambient),
        ("solar", &train.solar, &eval.solar),
    ] {
        for (n, n_runs, target_ms) in [(1000, RUNS_SMO_1000, 14.0), (4000, RUNS_SMO_4000, 500.0)] {
            // N = 4000 needs more than the training season's hours: pool both seasons.
            let pool: Vec<Vec<f64>> = if w_train.len() >= n {
                w_train.clone()
            } else {
                w_train.iter().chain(w_eval.iter()).cloned().collect()
            };
            let samples = subsample(&pool, n, 7);
            let dist = dual_problem(&samples);
            let c_box = 1.0 / (n as f64 * options.nu);
            let sol = smo::solve(&dist, n, c_box, SmoSettings::default()).expect("SMO");
            let t = stats(time_ms(runs(n_runs), || {
                smo::solve(&dist, n, c_box, SmoSettings::default()).expect("SMO")
            }));
            let n_sv = sol.alpha.iter().filter(|&&a| a > 1e-6 * c_box).count();
            report(
                &format!("SMO {set} N = {n}"),
                &t,
                baseline.median_ms,
                &format!(
                    "({} iterations, {n_sv} SV, KKT gap {:.1e}; target ≤ {target_ms} ms: {})",
                    sol.iterations,
                    sol.kkt_gap,
                    if t.median_ms <= target_ms { "met" } else { "MISSED" }
                ),
            );
        }
    }

    let regimes = FitOptions {
        regimes: true,
        ..options.clone()
    };
    for (name, opts) in [
        ("fit end to end (defaults)", &options),
        ("fit end to end (--regimes)", &regimes),
    ] {
        let mut artifact_bytes = 0;
        let fit_times = time_ms(runs(RUNS_FIT), || {
            let prepared = prepare_site(&site, site_file.clone(), work.path(), h).expect("import and forecast");
            let seq = Sequence {
                forecaster: Forecaster::Baseline,
                options: opts,
                fits: &[(opts.calibration, "the bench's fit".to_string())],
                dir: work.path(),
                write: false,
            };
            let fitted = fit_sequence(&site, &prepared, &spec, &seq)
                .expect("fit")
                .fitted
                .remove(0);
            let bytes = encode(&fitted.artifact);
            artifact_bytes = bytes.len();
            bytes
        });
        let t = stats(fit_times);
        report(
            name,
            &t,
            baseline.median_ms,
            &format!(
                "({artifact_bytes} artifact bytes; target ≤ 1000 ms: {})",
                if t.median_ms <= 1000.0 { "met" } else { "MISSED" }
            ),
        );
    }
}
