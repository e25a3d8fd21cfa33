//! Step-time benchmark (`cargo bench -p ddrmpc-online --bench step`): medians
//! over seeded winter hours, H = 5, 50 support vectors per set (or a fitted
//! artifact given by `DDRMPC_BENCH_ARTIFACT`, e.g. `run`'s `artifact.ddrmpc`). For DDRMPC:
//! building and solving the plain (λ, μ) LP from scratch, the substituted LP
//! from scratch, and the warm path (one controller, data updates only);
//! RMPC (Ω = 3) and CEMPC on the warm path. Ratios are to the plain build.

use std::time::Instant;

use ddrmpc_online::artifact::{
    Artifact, Cost, Estimator, Provenance, Sets, SiteInfo, SvcSet, ValidArtifact, FORMAT_VERSION,
};
use ddrmpc_online::lp::Formulation;
use ddrmpc_online::model::DiscreteModel;
use ddrmpc_online::schedule::Schedule;
use ddrmpc_online::step::{Controller, ControllerOptions, Mode, StepInput};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seeded bench data: ChaCha8 with a fixed seed (as the LP tests use).
struct Rng(ChaCha8Rng);

impl Rng {
    fn new(seed: u64) -> Rng {
        Rng(ChaCha8Rng::seed_from_u64(seed))
    }
    fn uniform(&mut self) -> f64 {
        self.0.random::<f64>()
    }
    fn normal(&mut self) -> f64 {
        // Box–Muller; 1 − U keeps the log argument in (0, 1].
        let (u1, u2) = (1.0 - self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

const H: usize = 5;
const N_SV: usize = 50;

fn set(rng: &mut Rng, std0: f64) -> (SvcSet, Vec<f64>) {
    let draw = |rng: &mut Rng| {
        let mut e = 0.0;
        (0..H)
            .map(|k| {
                e = 0.7 * e + std0 * (1.0 + 0.3 * k as f64) * rng.normal();
                e
            })
            .collect::<Vec<f64>>()
    };
    let svs: Vec<Vec<f64>> = (0..N_SV).map(|_| draw(rng)).collect();
    let sigma: Vec<f64> = (0..H)
        .map(|k| (svs.iter().map(|v| v[k] * v[k]).sum::<f64>() / N_SV as f64).sqrt())
        .collect();
    let q = (0..H)
        .map(|r| (0..H).map(|c| if r == c { 1.0 / sigma[r] } else { 0.0 }).collect())
        .collect();
    let mut s = SvcSet {
        q,
        support_vectors: svs,
        alpha: vec![1.0 / N_SV as f64; N_SV],
        theta: 0.0,
        nu: 0.05,
        l: vec![0.0; H],
        n_train: N_SV,
        n_bsv: N_SV,
        n_calib: 45,
        epsilon: 0.05,
        beta: 0.1,
        calibration_scores: Vec::new(),
        order_statistic_k: 45,
        train_hours_utc: Vec::new(),
        calib_hours_utc: Vec::new(),
        prefixes: Vec::new(),
    };
    s.theta = (0..45).map(|_| s.score(&draw(rng))).fold(0.0, f64::max);
    (s, sigma)
}

fn artifact() -> Artifact {
    let mut rng = Rng::new(42);
    let (ambient, sa) = set(&mut rng, 1.2);
    let (solar, ss) = set(&mut rng, 60.0);
    let b_v = vec![vec![0.004, 0.15, 0.0], vec![0.006, 0.01, 0.04]];
    Artifact {
        format_version: FORMAT_VERSION,
        horizon: H,
        u_max_w: 300e3,
        model: DiscreteModel {
            states: vec!["air".into(), "floor".into()],
            disturbances: vec!["solar".into(), "ambient".into(), "ground".into()],
            dt_s: 3600.0,
            a: vec![vec![0.6, 0.2], vec![0.1, 0.85]],
            b_u: vec![6e-5, 4e-6],
            b_w: b_v.iter().map(|r| vec![r[1], r[0]]).collect(),
            b_v,
        },
        schedule: Schedule::default(),
        site: SiteInfo {
            name: "bench".into(),
            latitude_deg: 41.96,
            longitude_deg: -87.93,
            ground_c: 18.0,
        },
        cost: Cost { penalty_kwh_per_k: 3e5 },
        sets: Sets {
            ambient,
            solar,
            solar_clear_sky: None,
            solar_regimes: None,
        },
        rmpc_sigma: sa.into_iter().chain(ss).collect(),
        estimator: Estimator {
            gain: vec![0.0; 2],
            process_noise_k2: vec![0.0; 2],
            measurement_noise_k2: 1.0,
        },
        provenance: Provenance {
            tool: "bench".into(),
            tool_version: "0".into(),
            created_at_utc: "2017-01-01T00:00:00Z".into(),
            site_file: String::new(),
            inputs: Vec::new(),
            train_season: [String::new(), String::new()],
            seed: 42,
            settings: Vec::new(),
        },
        post_processing: None,
        model_residual: None,
        node_limit: None,
    }
}

struct Hour {
    x0: Vec<f64>,
    amb: Vec<f64>,
    sol: Vec<f64>,
    floors: Vec<f64>,
}

fn hours(n: usize, n_states: usize) -> Vec<Hour> {
    let mut rng = Rng::new(7);
    (0..n)
        .map(|_| {
            let air = 21.0 + 5.0 * rng.uniform();
            let t_out = -8.0 + 12.0 * rng.uniform();
            let sunny = rng.uniform() < 0.5;
            Hour {
                x0: (0..n_states).map(|i| if i == 0 { air } else { air - 1.5 }).collect(),
                amb: (0..H).map(|k| t_out + 0.5 * k as f64).collect(),
                sol: (0..H)
                    .map(|k| {
                        if sunny && k >= 1 {
                            150.0 + 100.0 * rng.uniform()
                        } else {
                            0.0
                        }
                    })
                    .collect(),
                floors: vec![25.0; H],
            }
        })
        .collect()
}

fn input(h: &Hour) -> StepInput<'_> {
    StepInput {
        // A January midday at the example site: the synthetic hours are
        // winter hours with some sun.
        time_utc: 1_516_035_600,
        x0_c: &h.x0,
        forecast_ambient_c: &h.amb,
        forecast_solar_w_m2: &h.sol,
        floors_c: &h.floors,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

struct Figures {
    wall: Vec<f64>,
    lp: Vec<f64>,
    iterations: Vec<f64>,
}

fn run(art: &ValidArtifact, mode: Mode, formulation: Formulation, fresh: bool, hs: &[Hour]) -> Figures {
    let opts = ControllerOptions::default();
    let mut warm = Controller::with_formulation(art, mode, opts, formulation).expect("controller");
    let (mut wall, mut lp, mut it) = (Vec::new(), Vec::new(), Vec::new());
    let (mut rounds, mut full) = (0usize, 0usize);
    for h in hs {
        let start = Instant::now();
        let out = if fresh {
            Controller::with_formulation(art, mode, opts, formulation)
                .expect("controller")
                .step(&input(h))
        } else {
            warm.step(&input(h))
        };
        wall.push(start.elapsed().as_secs_f64() * 1e3);
        lp.push(out.solve_ms);
        it.push(out.iterations as f64);
        if let Some((r, f)) = warm.piece_generation() {
            rounds += r;
            full += usize::from(f);
        }
    }
    if !fresh
        && formulation == Formulation::Generated
        && matches!(
            mode,
            Mode::Ddrmpc | Mode::DdrmpcLead | Mode::DdrmpcLeadCs | Mode::DdrmpcRegime
        )
    {
        println!(
            "  piece generation: {:.2} slot solves per step, full piece LP in {full} of {} steps",
            rounds as f64 / hs.len() as f64,
            hs.len()
        );
    }
    Figures {
        wall,
        lp,
        iterations: it,
    }
}

fn main() {
    // DDRMPC_BENCH_ARTIFACT=path: a fitted artifact (e.g. `run`'s artifact.ddrmpc) instead of the synthetic one.
    let art = match std::env::var("DDRMPC_BENCH_ARTIFACT") {
        Ok(path) => {
            let a = ddrmpc_online::encoding::load(std::path::Path::new(&path)).expect("load the artifact");
            println!(
                "artifact {path} (site {}, {} + {} SVs)",
                a.site.name,
                a.sets.ambient.alpha.len(),
                a.sets.solar.alpha.len()
            );
            a
        }
        Err(_) => ddrmpc_online::encoding::validate(artifact()).expect("the synthetic artifact validates"),
    };
    let hs = hours(40, art.model.n_states());
    let opts = ControllerOptions::default();
    let forms = [
        ("plain", Formulation::Plain),
        ("substituted", Formulation::Substituted),
        ("knapsack", Formulation::Knapsack),
        ("generated", Formulation::Generated),
    ];
    let modes_lead = !art.sets.ambient.prefixes.is_empty();
    for (name, f) in forms {
        let (v, r, nnz) = Controller::with_formulation(&art, Mode::Ddrmpc, opts, f)
            .expect("controller")
            .lp_dims();
        println!("DDRMPC {name:<12} LP: {v} variables, {r} rows, {nnz} nonzeros");
    }
    let modes_cs = modes_lead && art.sets.solar_clear_sky.is_some();
    let mut dims = vec![("RMPC", Mode::Rmpc { omega: 3.0 }), ("CEMPC", Mode::Cempc)];
    if modes_lead {
        dims.push(("DDRMPC-lead", Mode::DdrmpcLead));
    }
    if modes_cs {
        dims.push(("DDRMPC-lead-cs", Mode::DdrmpcLeadCs));
    }
    for (name, m) in dims {
        let (v, r, nnz) = Controller::new(&art, m, opts).expect("controller").lp_dims();
        println!("{name:<19} LP: {v} variables, {r} rows, {nnz} nonzeros");
    }
    let modes_reg = modes_cs && art.sets.solar_regimes.is_some();
    if modes_reg {
        let c = Controller::new(&art, Mode::DdrmpcRegime, opts).expect("regime controller");
        for (g, (v, r, nnz)) in c.regime_lp_dims() {
            println!(
                "DDRMPC-regime, {:<20} LP: {v} variables, {r} rows, {nnz} nonzeros",
                g.name()
            );
        }
    }
    let mut cases: Vec<(String, Mode, Formulation, bool)> = vec![(
        "DDRMPC plain, build+solve".into(),
        Mode::Ddrmpc,
        Formulation::Plain,
        true,
    )];
    for (name, f) in forms {
        cases.push((format!("DDRMPC {name}, warm"), Mode::Ddrmpc, f, false));
    }
    if modes_lead {
        cases.push((
            "DDRMPC-lead generated, warm".into(),
            Mode::DdrmpcLead,
            Formulation::Generated,
            false,
        ));
    }
    if modes_cs {
        cases.push((
            "DDRMPC-lead-cs generated, warm".into(),
            Mode::DdrmpcLeadCs,
            Formulation::Generated,
            false,
        ));
    }
    if modes_reg {
        cases.push((
            "DDRMPC-regime generated, warm".into(),
            Mode::DdrmpcRegime,
            Formulation::Generated,
            false,
        ));
    }
    cases.push((
        "RMPC(3), warm".into(),
        Mode::Rmpc { omega: 3.0 },
        Formulation::Generated,
        false,
    ));
    cases.push(("CEMPC, warm".into(), Mode::Cempc, Formulation::Generated, false));
    let mut base = None;
    println!(
        "{:<34} {:>9} {:>9} {:>9} {:>9} {:>6} {:>10}",
        "case (medians, ms)", "step", "step p99", "LP", "LP p99", "iters", "vs plain"
    );
    for (name, mode, f, fresh) in cases {
        let fig = run(&art, mode, f, fresh, &hs);
        let wall = median(fig.wall.clone());
        let b = *base.get_or_insert(wall);
        println!(
            "{name:<34} {wall:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>6.0} {:>9.4}x",
            percentile(fig.wall, 0.99),
            median(fig.lp.clone()),
            percentile(fig.lp, 0.99),
            median(fig.iterations),
            wall / b
        );
    }
}
