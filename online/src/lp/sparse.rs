//! A small LP builder for clarabel's form min qᵀx s.t. A x + s = b,
//! s ∈ {0}^{m_eq} × R^{m_le}_{≥0}: equality rows first, then `≤` rows.
//!
//! Entries are kept even when their value is 0.0, so the sparsity pattern
//! does not depend on the data and clarabel's `update_A` can change values
//! between steps. Entries pushed with [`LpBuilder::push_tracked`] return a
//! handle that [`LpProblem::nz_index`] maps to the index in `A.nzval`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

/// A row of the final matrix, tagged with its cone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Row {
    Eq(usize),
    Le(usize),
}

/// Handle of a tracked matrix entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EntryHandle(usize);

#[derive(Debug, Default)]
pub struct LpBuilder {
    n_vars: usize,
    q: Vec<f64>,
    eq_b: Vec<f64>,
    le_b: Vec<f64>,
    /// (row, col, value) with rows still tagged.
    entries: Vec<(Row, usize, f64)>,
    tracked: Vec<usize>,
}

impl LpBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    /// A block of `count` new variables with zero cost; returns the first index.
    pub fn vars(&mut self, count: usize) -> usize {
        let first = self.n_vars;
        self.n_vars += count;
        self.q.resize(self.n_vars, 0.0);
        first
    }

    pub fn n_vars(&self) -> usize {
        self.n_vars
    }

    pub fn set_cost(&mut self, var: usize, cost: f64) {
        self.q[var] = cost;
    }

    /// A new row `Σ a_j x_j = rhs`.
    pub fn eq_row(&mut self, rhs: f64) -> Row {
        self.eq_b.push(rhs);
        Row::Eq(self.eq_b.len() - 1)
    }

    /// A new row `Σ a_j x_j ≤ rhs`.
    pub fn le_row(&mut self, rhs: f64) -> Row {
        self.le_b.push(rhs);
        Row::Le(self.le_b.len() - 1)
    }

    /// Add `value` at (row, var); repeated (row, var) pairs are summed.
    pub fn push(&mut self, row: Row, var: usize, value: f64) {
        debug_assert!(var < self.n_vars, "variable {var} not allocated");
        self.entries.push((row, var, value));
    }

    /// Like [`push`](Self::push), for an entry whose value changes between steps.
    /// A tracked (row, var) pair must not be pushed twice.
    pub fn push_tracked(&mut self, row: Row, var: usize, value: f64) -> EntryHandle {
        self.push(row, var, value);
        self.tracked.push(self.entries.len() - 1);
        EntryHandle(self.tracked.len() - 1)
    }

    /// `x_var ≥ 0` as the row `−x_var ≤ 0`.
    pub fn nonneg(&mut self, var: usize) {
        let r = self.le_row(0.0);
        self.push(r, var, -1.0);
    }

    pub fn finish(self) -> LpProblem {
        let m_eq = self.eq_b.len();
        let m = m_eq + self.le_b.len();
        let row_of = |r: Row| match r {
            Row::Eq(i) => i,
            Row::Le(i) => m_eq + i,
        };
        // Sort entry ids by (col, row) and merge duplicates.
        let mut order: Vec<usize> = (0..self.entries.len()).collect();
        order.sort_by_key(|&e| (self.entries[e].1, row_of(self.entries[e].0)));
        let mut colptr = vec![0usize; self.n_vars + 1];
        let mut rowval = Vec::with_capacity(order.len());
        let mut nzval: Vec<f64> = Vec::with_capacity(order.len());
        let mut slot_of_entry = vec![0usize; self.entries.len()];
        let mut last: Option<(usize, usize)> = None;
        for &e in &order {
            let (r, c, v) = self.entries[e];
            let key = (c, row_of(r));
            if last == Some(key) {
                *nzval.last_mut().expect("merged entry follows one") += v;
            } else {
                rowval.push(key.1);
                nzval.push(v);
                colptr[c + 1] += 1;
                last = Some(key);
            }
            slot_of_entry[e] = nzval.len() - 1;
        }
        for c in 0..self.n_vars {
            colptr[c + 1] += colptr[c];
        }
        let a = CscMatrix::new(m, self.n_vars, colptr, rowval, nzval);
        let mut b = self.eq_b;
        b.extend_from_slice(&self.le_b);
        let mut cones = Vec::new();
        if m_eq > 0 {
            cones.push(SupportedConeT::ZeroConeT(m_eq));
        }
        if m > m_eq {
            cones.push(SupportedConeT::NonnegativeConeT(m - m_eq));
        }
        let tracked = self.tracked.iter().map(|&e| slot_of_entry[e]).collect();
        LpProblem {
            q: self.q,
            a,
            b,
            cones,
            m_eq,
            tracked,
        }
    }
}

/// An assembled LP in clarabel's form (P = 0).
#[derive(Debug, Clone)]
pub struct LpProblem {
    pub q: Vec<f64>,
    pub a: CscMatrix<f64>,
    pub b: Vec<f64>,
    pub cones: Vec<SupportedConeT<f64>>,
    pub m_eq: usize,
    tracked: Vec<usize>,
}

impl LpProblem {
    pub fn row_index(&self, row: Row) -> usize {
        match row {
            Row::Eq(i) => i,
            Row::Le(i) => self.m_eq + i,
        }
    }

    /// Index in `a.nzval` of a tracked entry.
    pub fn nz_index(&self, h: EntryHandle) -> usize {
        self.tracked[h.0]
    }

    pub fn n_vars(&self) -> usize {
        self.q.len()
    }

    pub fn n_rows(&self) -> usize {
        self.b.len()
    }

    pub fn nnz(&self) -> usize {
        self.a.nzval.len()
    }

    /// The zero P of an LP, with the right dimension.
    pub fn p(&self) -> CscMatrix<f64> {
        CscMatrix::zeros((self.n_vars(), self.n_vars()))
    }
}
