//! The robust MPC LP of one controller (ARCHITECTURE §5), built once.
//!
//! Decision variables (LP units: kW, K, scaled disturbance w̃ = S⁻¹w, see
//! [`crate::sets`]):
//! - h_j [kW], j = 0..H−1, the nominal inputs;
//! - s_k [K], k = 1..H, floor slacks;
//! - M̃_{j,i,c} [kW per unit of w̃], 1 ≤ j < H, i < j, c ∈ {ambient, solar}:
//!   u_j = h_j + Σ_{i<j} Σ_c M̃_{j,i,c} w̃_{c,i} (robust modes only).
//!
//! Objective Σ_j h_j·Δt [kWh] + ρ Σ_k s_k with ρ in kWh/K.
//!
//! Rows: 0 ≤ h_0 ≤ u_max and s ≥ 0 deterministically; for every k the floor
//! row −air_k(w̃) − s_k ≤ −floor_k and for j ≥ 1 the input rows
//! ±u_j(w̃) ≤ (u_max, 0), each robust over the mode's set via
//! [`robust`] (CEMPC: w̃ = 0, all rows deterministic). Only two kinds of
//! data move between steps: the right-hand side of the floor rows
//! (c_k − floor_k, c_k the free response) and, with the physical bound, the
//! π coefficients v̂_sol,k/s_k in each robust row.

pub mod generation;
pub mod horizon;
pub mod robust;
pub mod sparse;

use horizon::Horizon;
use robust::{Affine, ForecastEntry, PieceGroup, PieceRows, Pieces};
use sparse::{LpBuilder, LpProblem, Row};

use crate::sets::{BudgetSet, SvcPolytope, WScale};

/// How the SVC robust rows are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formulation {
    /// λ and μ, as in the paper (reference).
    Plain,
    /// λ = ηα1 − μ and ν = Σμ.
    Substituted,
    /// μ eliminated per coordinate by the knapsack pieces, all pieces written.
    Knapsack,
    /// Knapsack form with [`GENERATED_SLOTS`] piece slots per coordinate,
    /// filled by piece generation in [`crate::step`] (production).
    Generated,
}

/// Piece slots per (robust row, block, coordinate) of [`Formulation::Generated`]:
/// at an LP vertex ν_l/η sits on one segment or at a kink between two, so
/// two slots are active and the others take new pieces (each violated
/// group takes up to two per round, [`generation`]). On the Chicago sets
/// 3, 4, 5, 6 slots took 93, 77, 58, 52 interior-point iterations per step;
/// 5 was the fastest per step (6 makes every iteration dearer).
pub const GENERATED_SLOTS: usize = 5;
const _: () = assert!(GENERATED_SLOTS >= 1 && GENERATED_SLOTS <= generation::MAX_SLOTS);

/// Piece slots of one (row, block, coordinate), as indices in A.nzval.
#[derive(Debug, Clone)]
pub struct SlotGroup {
    /// Index of the coordinate's pieces in [`MpcLp::pieces`].
    pub piece: usize,
    pub nu: usize,
    pub eta: usize,
    pub e: usize,
    /// (ν nz, η nz) per slot.
    pub slots: Vec<(usize, usize)>,
}

/// The uncertainty a robust row guards against, in LP coordinates.
#[derive(Debug, Clone, Copy)]
pub enum LpSet<'a> {
    /// w̃ ≡ 0.
    Nominal,
    Svc {
        ambient: &'a SvcPolytope,
        solar: &'a SvcPolytope,
    },
    Budget(&'a BudgetSet),
    /// Lead-aware SVC sets: entry k−1 is the set of the first k leads.
    SvcLead {
        ambient: &'a [SvcPolytope],
        solar: &'a [SvcPolytope],
    },
}

#[derive(Debug, Clone, Copy)]
pub struct LpSpec<'a> {
    pub horizon: &'a Horizon,
    pub u_max_kw: f64,
    pub dt_h: f64,
    pub penalty_kwh_per_k: f64,
    pub set: LpSet<'a>,
    pub physical_bounds: bool,
    pub scale: &'a WScale,
    pub formulation: Formulation,
    /// Upper limit of the horizon's limited state ([`Horizon::with_limit`]),
    /// on the nominal plan: Σ_j g_k,j h_j ≤ max − free_k for k = 1..H.
    pub limit_max_c: Option<f64>,
    /// The solar scale s_k changes every step ([`MpcLp::set_solar_scale`]):
    /// clear-sky-unit sets, where w_sol,k = s_k(t) w̃_sol,k. Knapsack and
    /// generated formulations only.
    pub solar_scale_per_step: bool,
}

/// Variable indices of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub horizon: usize,
    pub h0: usize,
    pub s0: usize,
    /// First M̃ variable, robust modes only.
    pub m0: Option<usize>,
}

impl Layout {
    pub fn h(&self, j: usize) -> usize {
        self.h0 + j
    }

    /// Slack of floor k = 1..H.
    pub fn s(&self, k: usize) -> usize {
        self.s0 + k - 1
    }

    /// M̃_{j,i,c} for 1 ≤ j < H, i < j.
    pub fn m(&self, j: usize, i: usize, c: usize) -> Option<usize> {
        self.m0.map(|m0| m0 + 2 * (j * (j - 1) / 2 + i) + c)
    }
}

/// The assembled LP plus what the per-step update needs.
#[derive(Debug, Clone)]
pub struct MpcLp {
    pub problem: LpProblem,
    pub layout: Layout,
    /// Index in b of floor row k = 1..H.
    floor_rows: Vec<usize>,
    /// Index in b of the limit row of state k = 1..H, with the limit.
    limit_rows: Vec<usize>,
    limit_max_c: f64,
    /// This step's right-hand sides of the limit rows.
    limit_rhs: Vec<f64>,
    /// (index in A.nzval, solar lead) of each physical-bound entry.
    pub forecast_nz: Vec<usize>,
    forecast_lead: Vec<usize>,
    /// s_k of the solar leads (this step's with `solar_scale_per_step`).
    solar_scale: Vec<f64>,
    /// (index in b, solar lead, −d_k,i): floor-row equalities whose
    /// right-hand side is −d_k,i · s_i, rewritten when the scale moves.
    solar_rhs: Vec<(usize, usize, f64)>,
    /// [`Formulation::Generated`] only: the slot groups and the piece list
    /// (see [`piece_offset`]).
    pub groups: Vec<SlotGroup>,
    pub pieces: Vec<Pieces>,
}

impl MpcLp {
    pub fn build(spec: &LpSpec) -> MpcLp {
        let mut asm = Assembly::new(spec);
        let (floor_rows, solar_rhs) = asm.floor_rows();
        let limit_rows = asm.limit_rows();
        asm.input_rows();
        asm.finish(floor_rows, limit_rows, solar_rhs)
    }

    /// Right-hand side for this step into `b` (length = rows): the static
    /// part with the floor rows set to c_k − floor_k.
    pub fn fill_b(&self, free_air_c: &[f64], floors_c: &[f64], b: &mut [f64]) {
        b.copy_from_slice(&self.problem.b);
        for (k, &r) in self.floor_rows.iter().enumerate() {
            b[r] = free_air_c[k] - floors_c[k];
        }
        for &(r, lead, g) in &self.solar_rhs {
            b[r] = g * self.solar_scale[lead];
        }
        for (&r, &v) in self.limit_rows.iter().zip(&self.limit_rhs) {
            b[r] = v;
        }
    }

    /// This step's free response of the limited state (k = 1..H): the limit
    /// rows' right-hand sides max − free_k (none without limit rows).
    pub fn set_limit_free(&mut self, free_c: &[f64]) {
        for (r, f) in self.limit_rhs.iter_mut().zip(free_c) {
            *r = self.limit_max_c - f;
        }
    }

    /// This step's solar scale s_k (LPs built with `solar_scale_per_step`).
    pub fn set_solar_scale(&mut self, s: &[f64]) {
        self.solar_scale.copy_from_slice(s);
    }

    /// Values of the physical-bound entries (parallel to `forecast_nz`).
    pub fn fill_forecast(&self, solar_w_m2: &[f64], values: &mut [f64]) {
        for (v, &lead) in values.iter_mut().zip(&self.forecast_lead) {
            *v = solar_w_m2[lead].max(0.0) / self.solar_scale[lead];
        }
    }

    /// (variables, rows, nonzeros).
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.problem.n_vars(), self.problem.n_rows(), self.problem.nnz())
    }
}

/// An [`MpcLp`] being assembled: the builder with the plan's variables and
/// costs, and what the robust rows collect on the way.
struct Assembly<'s> {
    spec: &'s LpSpec<'s>,
    lp: LpBuilder,
    layout: Layout,
    /// The rows are robust over a set (not [`LpSet::Nominal`]).
    robust: bool,
    /// The knapsack or generated form.
    knapsack: bool,
    /// Knapsack pieces of every coordinate (see [`piece_offset`]).
    pieces: Vec<Pieces>,
    forecast: Vec<ForecastEntry>,
    groups: Vec<PieceGroup>,
}

impl<'s> Assembly<'s> {
    /// The variables h, s (and M̃ in robust modes) with their costs, s ≥ 0,
    /// and the knapsack pieces of the mode's sets.
    fn new(spec: &'s LpSpec<'s>) -> Assembly<'s> {
        let h = spec.horizon.h;
        let robust = !matches!(spec.set, LpSet::Nominal);
        let mut lp = LpBuilder::new();
        let h0 = lp.vars(h);
        let s0 = lp.vars(h);
        let m0 = (robust && h > 1).then(|| lp.vars(h * (h - 1)));
        let layout = Layout {
            horizon: h,
            h0,
            s0,
            m0: if robust { m0 } else { None },
        };
        for j in 0..h {
            lp.set_cost(layout.h(j), spec.dt_h);
        }
        for k in 1..=h {
            lp.set_cost(layout.s(k), spec.penalty_kwh_per_k);
            lp.nonneg(layout.s(k));
        }
        let knapsack = matches!(spec.formulation, Formulation::Knapsack | Formulation::Generated);
        let pieces: Vec<Pieces> = match spec.set {
            LpSet::Svc { ambient, solar } if knapsack => [ambient, solar].iter().flat_map(|s| Pieces::all(s)).collect(),
            LpSet::SvcLead { ambient, solar } if knapsack => ambient
                .iter()
                .zip(solar)
                .flat_map(|(a, s)| Pieces::all(a).into_iter().chain(Pieces::all(s)))
                .collect(),
            _ => Vec::new(),
        };
        Assembly {
            spec,
            lp,
            layout,
            robust,
            knapsack,
            pieces,
            forecast: Vec::new(),
            groups: Vec::new(),
        }
    }

    /// The robust counterpart of `row` (see [`add_robust`]).
    fn add_robust(&mut self, row: Row, b: &[Affine], leads: usize) -> Vec<Row> {
        add_robust(
            &mut self.lp,
            row,
            self.spec,
            b,
            leads,
            &self.pieces,
            &mut self.forecast,
            &mut self.groups,
        )
    }

    /// Floor rows: −Σ g h − s_k + b(z)ᵀw̃ ≤ c_k − floor_k with
    /// b = −(d̃ + Σ_j g M̃) the negated air response to w̃. Returns the rows
    /// and, with a per-step solar scale, the solar equalities' (row, lead, −d_k,i).
    fn floor_rows(&mut self) -> (Vec<Row>, Vec<(Row, usize, f64)>) {
        let (spec, layout) = (self.spec, self.layout);
        let hz = spec.horizon;
        let h = hz.h;
        let scale = &spec.scale.s;
        let mut floor_rows = Vec::with_capacity(h);
        let mut solar_rhs: Vec<(Row, usize, f64)> = Vec::new();
        for k in 1..=h {
            let row = self.lp.le_row(0.0);
            floor_rows.push(row);
            for j in 0..k {
                self.lp.push(row, layout.h(j), -hz.gain(k, j));
            }
            self.lp.push(row, layout.s(k), -1.0);
            if self.robust {
                let mut b = vec![Affine::default(); 2 * h];
                for i in 0..k {
                    for c in 0..2 {
                        let bm = &mut b[c * h + i];
                        bm.constant = -hz.dist_gain(k, i, c) * scale[c * h + i];
                        for j in (i + 1)..k {
                            let var = layout.m(j, i, c).expect("robust layout has M");
                            bm.terms.push((var, -hz.gain(k, j)));
                        }
                    }
                }
                let solar_rows = self.add_robust(row, &b, k);
                if spec.solar_scale_per_step {
                    assert!(
                        self.knapsack,
                        "a per-step solar scale needs the knapsack or generated form"
                    );
                    for (i, &r) in solar_rows.iter().enumerate().take(k) {
                        solar_rhs.push((r, i, -hz.dist_gain(k, i, 1)));
                    }
                }
            }
        }
        (floor_rows, solar_rhs)
    }

    /// Limit rows on the nominal plan, k = 1..H (none without a limit).
    fn limit_rows(&mut self) -> Vec<Row> {
        let hz = self.spec.horizon;
        let mut limit_rows = Vec::new();
        if let (Some(_), Some(l)) = (self.spec.limit_max_c, hz.limit.as_ref()) {
            for k in 1..=hz.h {
                let row = self.lp.le_row(0.0);
                for j in 0..k {
                    self.lp.push(row, self.layout.h(j), l.gain(k, j));
                }
                limit_rows.push(row);
            }
        }
        limit_rows
    }

    /// Input rows ±u_j(w̃) ≤ (u_max, 0), robust for j ≥ 1.
    fn input_rows(&mut self) {
        let (spec, layout) = (self.spec, self.layout);
        let h = spec.horizon.h;
        for j in 0..h {
            for (sign, rhs) in [(1.0, spec.u_max_kw), (-1.0, 0.0)] {
                let row = self.lp.le_row(rhs);
                self.lp.push(row, layout.h(j), sign);
                if self.robust && j > 0 {
                    let mut b = vec![Affine::default(); 2 * h];
                    for i in 0..j {
                        for c in 0..2 {
                            let var = layout.m(j, i, c).expect("robust layout has M");
                            b[c * h + i].terms.push((var, sign));
                        }
                    }
                    self.add_robust(row, &b, j);
                }
            }
        }
    }

    /// The finished LP, with the rows and entries the per-step update
    /// rewrites as indices in b and A.nzval.
    fn finish(self, floor_rows: Vec<Row>, limit_rows: Vec<Row>, solar_rhs: Vec<(Row, usize, f64)>) -> MpcLp {
        let spec = self.spec;
        let problem = self.lp.finish();
        let floor_rows = floor_rows.into_iter().map(|r| problem.row_index(r)).collect();
        let limit_rows: Vec<usize> = limit_rows.into_iter().map(|r| problem.row_index(r)).collect();
        let limit_rhs = vec![0.0; limit_rows.len()];
        let forecast_nz = self.forecast.iter().map(|f| problem.nz_index(f.handle)).collect();
        let forecast_lead = self.forecast.iter().map(|f| f.lead).collect();
        let groups = resolve_groups(&problem, self.groups);
        let solar_rhs = solar_rhs
            .into_iter()
            .map(|(r, lead, g)| (problem.row_index(r), lead, g))
            .collect();
        MpcLp {
            problem,
            layout: self.layout,
            floor_rows,
            limit_rows,
            limit_max_c: spec.limit_max_c.unwrap_or(f64::INFINITY),
            limit_rhs,
            forecast_nz,
            forecast_lead,
            solar_scale: spec.scale.s[spec.horizon.h..].to_vec(),
            solar_rhs,
            groups,
            pieces: self.pieces,
        }
    }
}

/// Slot groups with their entries as indices in `problem.a.nzval`.
pub fn resolve_groups(problem: &LpProblem, groups: Vec<PieceGroup>) -> Vec<SlotGroup> {
    groups
        .into_iter()
        .map(|g| SlotGroup {
            piece: g.piece,
            nu: g.nu,
            eta: g.eta,
            e: g.e,
            slots: g
                .slots
                .iter()
                .map(|&(n, e)| (problem.nz_index(n), problem.nz_index(e)))
                .collect(),
        })
        .collect()
}

/// Index in [`MpcLp::pieces`] of coordinate 0 of a block's set: joint sets
/// (`leads = None`) list ambient then solar; lead-aware sets list, for
/// k = 1..H, the ambient then the solar set of the first k leads.
pub fn piece_offset(h: usize, block: usize, leads: Option<usize>) -> usize {
    match leads {
        None => block * h,
        Some(k) => k * (k - 1) + block * k,
    }
}

/// The robust counterpart of `row` over the mode's set; `leads` is the number
/// of leads the row depends on (floor k: k, input j: j), which picks the
/// lead-aware set. Returns the solar block's equality rows (one per lead)
/// in the knapsack and generated forms, else nothing.
#[allow(clippy::too_many_arguments)]
fn add_robust(
    lp: &mut LpBuilder,
    row: Row,
    spec: &LpSpec,
    b: &[Affine],
    leads: usize,
    pieces: &[Pieces],
    forecast: &mut Vec<ForecastEntry>,
    groups: &mut Vec<PieceGroup>,
) -> Vec<Row> {
    let h = spec.horizon.h;
    let (ambient, solar, prefix) = match spec.set {
        LpSet::Nominal => return Vec::new(),
        LpSet::Budget(set) => {
            robust::budget(lp, row, set, b, spec.physical_bounds, forecast);
            return Vec::new();
        }
        LpSet::Svc { ambient, solar } => (ambient, solar, None),
        LpSet::SvcLead { ambient, solar } => (&ambient[leads - 1], &solar[leads - 1], Some(leads)),
    };
    let d = prefix.unwrap_or(h);
    let blocks = [(ambient, &b[..d], false), (solar, &b[h..h + d], spec.physical_bounds)];
    let mut solar_rows = Vec::new();
    for (block, (set, bb, bound)) in blocks.into_iter().enumerate() {
        let mut none = Vec::new();
        let fc = if bound { &mut *forecast } else { &mut none };
        let first = piece_offset(h, block, prefix);
        match spec.formulation {
            Formulation::Plain => robust::svc_plain(lp, row, set, bb, bound, fc),
            Formulation::Substituted => robust::svc_substituted(lp, row, set, bb, bound, fc),
            Formulation::Knapsack => {
                solar_rows =
                    robust::svc_knapsack(lp, row, set, &pieces[first..first + d], bb, bound, fc, PieceRows::All);
            }
            Formulation::Generated => {
                solar_rows = robust::svc_knapsack(
                    lp,
                    row,
                    set,
                    &pieces[first..first + d],
                    bb,
                    bound,
                    fc,
                    PieceRows::Slots {
                        count: GENERATED_SLOTS,
                        first_piece: first,
                        groups,
                    },
                );
            }
        }
    }
    solar_rows
}
