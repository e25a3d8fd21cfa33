//! Piece generation for the knapsack form ([`super::robust::svc_knapsack`]):
//! each (robust row, block, coordinate) holds a few slot rows
//! e ≥ a·ν + b·η whose coefficients are rewritten through clarabel's
//! `update_A`. After a solve, every coordinate's largest piece at the
//! solution's (ν, η) is evaluated (O(n_sv)); a violated piece replaces a
//! slack slot and the LP is solved again. Each slot LP is a relaxation of the
//! full piece LP, so when no piece is violated its optimum is the full
//! optimum; if a violated coordinate has no slack slot, or the rounds run
//! out, the caller solves the full LP instead.

use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus};

use super::robust::Pieces;
use super::SlotGroup;

/// Generation rounds before the caller falls back to the full piece LP.
pub const MAX_ROUNDS: usize = 12;
/// A piece is violated when it exceeds its epigraph variable by more than
/// max(PIECE_ABS_TOL, PIECE_TOL·|value|), in the row's units (K for a floor
/// row, kW for an input row).
pub const PIECE_TOL: f64 = 1e-8;
/// The absolute part of the violation test. Interior-point solutions leave
/// multipliers of inactive blocks at ~1e-7 instead of 0; their pieces then
/// differ by ~1e-8, which is solver noise, not a violation. 1e-7 K is ten
/// times below the robustness tolerance the tests hold the controller to.
pub const PIECE_ABS_TOL: f64 = 1e-7;
/// Rounds in which a violated group with no free slot still takes the new
/// piece in place of its slackest one. Dropping an active piece can undo
/// progress, but a slot LP solve costs a tenth of the full piece LP: on
/// real sets most such groups are multipliers at solver-noise level, whose
/// pieces are all equal to ~1e-7, and one more round settles them.
const FORCED_ROUNDS: usize = 6;
/// A slot is free for a new piece when its slack exceeds
/// max(PIECE_ABS_TOL, SLOT_FREE_TOL·|e|).
const SLOT_FREE_TOL: f64 = 1e-6;
/// Most slots a group may have (the separation's scratch space).
pub const MAX_SLOTS: usize = 8;

fn violation_tol(v: f64) -> f64 {
    (PIECE_TOL * v.abs()).max(PIECE_ABS_TOL)
}

fn free_tol(e: f64) -> f64 {
    (SLOT_FREE_TOL * e.abs()).max(PIECE_ABS_TOL)
}

/// Slot q of k spread evenly over n pieces.
fn spread_piece(q: usize, k: usize, n: usize) -> usize {
    ((2 * q + 1) * n / (2 * k)).min(n - 1)
}

/// What a generated solve ended with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Solved and no piece violated: the full LP's optimum.
    Exact,
    /// A solve failed, a violated coordinate had no slack slot, or the rounds ran out.
    Incomplete,
}

/// The slot state of one LP, kept from one solve to the next (warm start).
#[derive(Debug, Clone)]
pub struct Slots {
    pub groups: Vec<SlotGroup>,
    /// The LP's piece list ([`SlotGroup::piece`] indexes it).
    pub pieces: Vec<Pieces>,
    /// Piece in each slot of each group.
    slot_piece: Vec<Vec<usize>>,
    update_nz: Vec<usize>,
    update_values: Vec<f64>,
    /// Slot LP solves of the last [`Slots::solve`].
    pub rounds: usize,
    /// Interior-point iterations of the last [`Slots::solve`].
    pub iterations: u32,
    /// A slot update was refused: rewrite every slot before the next solve.
    stale: bool,
    /// The two most active pieces of each group at the last exact solution.
    active: Vec<[usize; 2]>,
    has_active: bool,
    /// Start each solve from [`Slots::reseed`]'s layout (on by default; the
    /// tests turn it off to exercise the re-spread on its own).
    pub reseed: bool,
    /// Slot LP solves of the solve before the last (`rounds` of the previous step).
    last_rounds: usize,
}

impl Slots {
    /// Spread each group's slots over its breakpoints and write them into `nzval`
    /// (the matrix the solver is then built from).
    pub fn new(groups: Vec<SlotGroup>, pieces: Vec<Pieces>, nzval: &mut [f64]) -> Slots {
        let mut slot_piece = Vec::with_capacity(groups.len());
        for g in &groups {
            let pl = &pieces[g.piece];
            let (n, k) = (pl.coef.len(), g.slots.len());
            let chosen: Vec<usize> = (0..k).map(|q| spread_piece(q, k, n)).collect();
            for (&(nz_nu, nz_eta), &p) in g.slots.iter().zip(&chosen) {
                nzval[nz_nu] = pl.coef[p].0;
                nzval[nz_eta] = pl.coef[p].1;
            }
            slot_piece.push(chosen);
        }
        let capacity = 2 * groups.iter().map(|g| g.slots.len()).sum::<usize>();
        let n_groups = groups.len();
        Slots {
            groups,
            pieces,
            slot_piece,
            update_nz: Vec::with_capacity(capacity),
            update_values: Vec::with_capacity(capacity),
            rounds: 0,
            iterations: 0,
            stale: false,
            active: vec![[0, 0]; n_groups],
            has_active: false,
            reseed: true,
            last_rounds: 0,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// Solve with generation; the solver's data (b, other A entries) is already loaded.
    pub fn solve(&mut self, solver: &mut DefaultSolver<f64>) -> Outcome {
        self.last_rounds = self.rounds;
        self.rounds = 0;
        self.iterations = 0;
        let reseed = self.has_active && self.reseed && self.last_rounds > 1;
        if reseed {
            self.reseed();
        }
        if (self.stale || reseed) && !self.rewrite(solver) {
            return Outcome::Incomplete;
        }
        let mut respread = false;
        for _ in 0..MAX_ROUNDS {
            solver.solve();
            self.rounds += 1;
            let sol = &solver.solution;
            self.iterations += sol.iterations;
            if sol.status == SolverStatus::DualInfeasible && !respread {
                // Unbounded slot LP: the slots, gathered where the last
                // solutions were, underestimate the knapsack terms so much
                // elsewhere that a robust row became vacuous along a ray.
                // Spread them over the breakpoints again and solve once more.
                respread = true;
                self.spread();
                if !self.rewrite(solver) {
                    return Outcome::Incomplete;
                }
                continue;
            }
            let solved = matches!(sol.status, SolverStatus::Solved | SolverStatus::AlmostSolved);
            if !solved || !sol.x.iter().all(|v| v.is_finite()) {
                return Outcome::Incomplete;
            }
            let overflow = self.separate(&sol.x, self.rounds < FORCED_ROUNDS);
            if self.update_nz.is_empty() && !overflow {
                self.record_active(&sol.x);
                return Outcome::Exact;
            }
            // Apply what was recorded even on overflow: the slot list must
            // always describe the solver's rows (it carries over to the next step).
            let update = std::iter::zip(self.update_nz.iter(), self.update_values.iter());
            if solver.update_A(&update).is_err() {
                // The slot list no longer matches the solver: rebuild on the next step.
                self.stale = true;
                return Outcome::Incomplete;
            }
            if overflow {
                return Outcome::Incomplete;
            }
        }
        Outcome::Incomplete
    }

    /// Remember each group's two tightest slots at an exact solution `x`.
    fn record_active(&mut self, x: &[f64]) {
        for ((g, slots), act) in self.groups.iter().zip(&self.slot_piece).zip(self.active.iter_mut()) {
            let pl = &self.pieces[g.piece];
            let (nu, eta, e) = (x[g.nu], x[g.eta], x[g.e]);
            let (mut best, mut second) = ((f64::INFINITY, slots[0]), (f64::INFINITY, slots[0]));
            for &p in slots {
                let slack = e - pl.value(p, nu, eta);
                if slack < best.0 {
                    second = best;
                    best = (slack, p);
                } else if slack < second.0 {
                    second = (slack, p);
                }
            }
            *act = [best.1, second.1];
        }
        self.has_active = true;
    }

    /// Start a step from the last exact solution's two tightest pieces per
    /// group, the other slots spread evenly over the breakpoints; done when
    /// the last step needed more than one slot LP solve, whose rounds leave
    /// the slots bunched where the search went (a step exact at once keeps
    /// its slots). Spread, they cover the pieces a new hour may move to.
    /// 600 closed-loop hours, interior-point iterations per step without →
    /// with: Chicago 60.5 → 55.9 (ε = 0.05), 59.1 → 50.2 (ε = 0.2); NYC
    /// 49.0 → 46.6, lead-aware 48.4 → 41.2. Reseeding every step did the
    /// same in closed loop but cost iterations on unrelated hours (the
    /// benchmark's: synthetic sets 20 → 34); keeping only the tightest
    /// piece was worse than not reseeding (Chicago 64.5 and 77.1).
    fn reseed(&mut self) {
        for ((g, slots), act) in self.groups.iter().zip(self.slot_piece.iter_mut()).zip(&self.active) {
            let n = self.pieces[g.piece].coef.len();
            let k = slots.len();
            let mut fresh = [0usize; MAX_SLOTS];
            let mut len = 0;
            for p in act.iter().copied().chain((0..k).map(|q| spread_piece(q, k, n))) {
                if len < k && !fresh[..len].contains(&p) {
                    fresh[len] = p;
                    len += 1;
                }
            }
            // Fewer distinct pieces than slots: repeat the tightest.
            for f in fresh.iter_mut().take(k).skip(len) {
                *f = act[0];
            }
            slots.copy_from_slice(&fresh[..k]);
        }
    }

    /// Every group's slots spread evenly over its breakpoints (the layout of [`Slots::new`]).
    fn spread(&mut self) {
        for (g, slots) in self.groups.iter().zip(self.slot_piece.iter_mut()) {
            let n = self.pieces[g.piece].coef.len();
            let k = slots.len();
            for (q, s) in slots.iter_mut().enumerate() {
                *s = spread_piece(q, k, n);
            }
        }
        self.stale = true;
    }

    /// Write every slot's coefficients into the solver; false if clarabel refused.
    fn rewrite(&mut self, solver: &mut DefaultSolver<f64>) -> bool {
        self.update_nz.clear();
        self.update_values.clear();
        for (g, slots) in self.groups.iter().zip(&self.slot_piece) {
            let pl = &self.pieces[g.piece];
            for (&(nz_nu, nz_eta), &p) in g.slots.iter().zip(slots) {
                self.update_nz.extend([nz_nu, nz_eta]);
                self.update_values.extend([pl.coef[p].0, pl.coef[p].1]);
            }
        }
        let update = std::iter::zip(self.update_nz.iter(), self.update_values.iter());
        if solver.update_A(&update).is_err() {
            return false;
        }
        self.stale = false;
        true
    }

    /// Put the most violated piece of each violated group into its slackest
    /// slot, recording the updates. A group with no free slot (every slot's
    /// piece active) has its slackest slot replaced all the same while
    /// `force`; otherwise that is an overflow, and the result is true.
    ///
    /// With a second free slot the group also takes the piece halfway (in
    /// breakpoint order) between the new piece and its most active slot:
    /// the LP's ratio ν/η then walks to its final segment by bisection
    /// rather than one segment per round (Chicago sets: 5.4 → 2.9 slot
    /// solves per step).
    fn separate(&mut self, x: &[f64], force: bool) -> bool {
        let mut overflow = false;
        self.update_nz.clear();
        self.update_values.clear();
        for (g, slots) in self.groups.iter().zip(self.slot_piece.iter_mut()) {
            let (nu, eta, e) = (x[g.nu], x[g.eta], x[g.e]);
            let pl = &self.pieces[g.piece];
            let (p, v) = pl.argmax(nu, eta);
            if v <= e + violation_tol(v) {
                continue;
            }
            if slots.contains(&p) {
                continue;
            }
            // Slots from the slackest to the most active.
            let mut order = [(0usize, 0.0f64); MAX_SLOTS];
            let k = slots.len().min(MAX_SLOTS);
            for (q, o) in order.iter_mut().enumerate().take(k) {
                *o = (q, e - pl.value(slots[q], nu, eta));
            }
            let order = &mut order[..k];
            order.sort_by(|a, b| b.1.total_cmp(&a.1));
            let (q, slack) = order[0];
            if slack <= free_tol(e) && !force {
                overflow = true;
                continue;
            }
            let mut put = |slots: &mut Vec<usize>, q: usize, piece: usize| {
                slots[q] = piece;
                let (nz_nu, nz_eta) = g.slots[q];
                self.update_nz.extend([nz_nu, nz_eta]);
                self.update_values.extend([pl.coef[piece].0, pl.coef[piece].1]);
            };
            put(slots, q, p);
            if k >= 3 {
                let active = slots[order[k - 1].0];
                let mid = (p + active) / 2;
                let (q2, slack2) = order[1];
                if mid != p && mid != active && !slots.contains(&mid) && slack2 > free_tol(e) {
                    put(slots, q2, mid);
                }
            }
        }
        overflow
    }
}
