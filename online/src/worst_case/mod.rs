//! Worst case of a solved policy over the mode's set, computed independently
//! of the MPC LP: the policy (h, M) is propagated through the model as an
//! affine function of w, and each constrained quantity e₀ + eᵀw is minimised
//! over the set by its own *primal* LP on clarabel, in physical units:
//!
//! - SVC block: min eᵀw over the lifted polytope
//!   {(w, z) : z_i ≥ ±Q(w − u⁽ⁱ⁾), Σ_i α_i 1ᵀz_i ≤ θ} (∩ B for solar);
//!   the product D_amb × D_sol splits the minimum into one LP per block;
//! - budget: min eᵀw over {(w, t) : t ≥ ±w, Σ_m t_m/σ_m ≤ Ω} ∩ B;
//! - nominal (CEMPC): the set {0}, so the minimum is e₀.
//!
//! B = {w_sol,k ≥ −v̂_sol,k} (ARCHITECTURE §4.4) when physical bounds are on.
//! This is the test oracle for the dualised rows in [`crate::lp::robust`].
//!
//! [`Method::Knapsack`] (the controller's default) takes the same minima as
//! −σ(−e) through the knapsack dual of [`crate::lp::robust::svc_knapsack`]
//! with piece generation ([`crate::lp::generation`]): a 16-variable LP per
//! block instead of the 255-variable lifted one, still a separate
//! optimisation per quantity over the set, not read off the MPC LP. When
//! generation is incomplete the primal LP decides. Tests check both methods
//! against each other and the primal against brute force.
//!
//! One idea a file, each using only the ones listed before it: `error.rs`,
//! `primal.rs` (the lifted primal LPs), `budget.rs` (the budget set: LP and
//! greedy closed form), `knapsack.rs` (the knapsack dual with piece
//! generation), `separable.rs` (the closed form without the bound),
//! `oracle.rs` (the set and its evaluators by [`Method`]) and `evaluator.rs`
//! ([`WorstCase`]: the policy propagated, each quantity minimised).

mod budget;
mod error;
mod evaluator;
mod knapsack;
mod oracle;
mod primal;
mod separable;

pub use budget::{budget_support, budget_support_greedy};
pub use error::WorstCaseError;
pub use evaluator::{WorstCase, WorstCaseReport};
pub use oracle::{Method, OracleSet};
pub use primal::svc_support;
