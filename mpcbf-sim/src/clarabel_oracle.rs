//! The runtime's convex subproblem, rebuilt for Clarabel from the same data
//! ([`mpcbf_runtime::SubproblemData`]): the reference that tests check the
//! online solver's optimality against and that benchmarks time it against.
//! It is built independently of the runtime's stage form: condensed, in the
//! inputs only, with nalgebra.
//!
//! Quadratic objective `½UᵀHU + fᵀU + constant` (the eq. 9 cost); bounds and linear rows as
//! non-negative cones; the terminal ellipsoid and every concave quadratic
//! safe-set constraint as second-order cones.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use mpcbf_runtime::{Model, SafeKind, SubproblemData};
use nalgebra::{DMatrix, DVector};

/// The condensed prediction `x_k = F_k U + e_k`, k = 0..N, from the model.
fn condense<M: Model>(m: &M, x0: &[f64]) -> (Vec<DMatrix<f64>>, Vec<DVector<f64>>) {
    let d = m.dims();
    let (nx, nu, n) = (d.nx, d.nu, d.horizon);
    let a = DMatrix::from_row_slice(nx, nx, m.a());
    let b = DMatrix::from_row_slice(nx, nu, m.b());
    let c = DVector::from_column_slice(m.c());
    let mut fs = vec![DMatrix::zeros(nx, n * nu)];
    let mut es = vec![DVector::from_column_slice(x0)];
    for k in 0..n {
        let mut f = &a * &fs[k];
        f.view_mut((0, k * nu), (nx, nu)).copy_from(&b);
        es.push(&a * &es[k] + &c);
        fs.push(f);
    }
    (fs, es)
}

/// The eq. 9 cost as `½UᵀHU + fᵀU + constant`: every term is a weighted
/// square `(A U + b)ᵀW(A U + b)`, added up independently of the runtime's
/// stage form.
fn cost<M: Model>(
    m: &M,
    sp: &SubproblemData<'_>,
    fs: &[DMatrix<f64>],
    es: &[DVector<f64>],
) -> (DMatrix<f64>, DVector<f64>, f64) {
    let d = m.dims();
    let (nx, nu, n) = (d.nx, d.nu, d.horizon);
    let nv = n * nu;
    let cost = m.cost();
    let w_of = |s: &[f64], r| DMatrix::from_row_slice(r, r, s);
    let (q, r, s, p) = (
        w_of(cost.q, nx),
        w_of(cost.r, nu),
        w_of(cost.s, nu),
        w_of(cost.p, nx),
    );
    let goal = DVector::from_column_slice(cost.goal);
    let ugoal = DVector::from_column_slice(cost.goal_input);
    let mut h = DMatrix::zeros(nv, nv);
    let mut f = DVector::zeros(nv);
    let mut constant = 0.0;
    let mut add = |a: &DMatrix<f64>, b: &DVector<f64>, w: &DMatrix<f64>| {
        h += (a.transpose() * w * a) * 2.0;
        f += (a.transpose() * w * b) * 2.0;
        constant += (b.transpose() * w * b)[(0, 0)];
    };
    let select = |k: usize| {
        let mut e = DMatrix::zeros(nu, nv);
        e.view_mut((0, k * nu), (nu, nu)).fill_with_identity();
        e
    };
    for k in 1..=n {
        add(&fs[k], &(&es[k] - &goal), if k == n { &p } else { &q });
    }
    for k in 0..n {
        add(&select(k), &-&ugoal, &r);
        if k > 0 {
            add(&(select(k) - select(k - 1)), &DVector::zeros(nu), &s);
        } else if let Some(prev) = sp.previous_input {
            add(&select(0), &-DVector::from_column_slice(prev), &s);
        }
    }
    (h, f, constant)
}

/// Objective (the eq. 9 cost) and solution, if Clarabel solves it to full
/// accuracy.
pub fn solve<M: Model>(m: &M, sp: &SubproblemData<'_>, set: usize) -> Option<(f64, Vec<f64>)> {
    let d = m.dims();
    let (nx, nu, n) = (d.nx, d.nu, d.horizon);
    let nv = n * nu;
    let (fs, es) = condense(m, sp.state);
    let f_k = |k: usize| fs[k].clone();
    let e_k = |k: usize| es[k].clone();
    let (obj_h, lin, constant) = cost(m, sp, &fs, &es);
    // Rows of s = b − A U with their cones.
    let mut a_rows: Vec<Vec<f64>> = Vec::new();
    let mut b: Vec<f64> = Vec::new();
    let mut cones = Vec::new();
    let nonneg = |a_rows: &mut Vec<Vec<f64>>, b: &mut Vec<f64>, row: Vec<f64>, rhs: f64| {
        a_rows.push(row);
        b.push(rhs);
    };
    // Bounds: U ≤ hi and −U ≤ −lo.
    let mut count = 0;
    for k in 0..nv {
        let mut r = vec![0.0; nv];
        r[k] = 1.0;
        nonneg(&mut a_rows, &mut b, r.clone(), sp.upper[k]);
        r[k] = -1.0;
        nonneg(&mut a_rows, &mut b, r, -sp.lower[k]);
        count += 2;
    }
    let mut socs: Vec<(Vec<Vec<f64>>, Vec<f64>)> = Vec::new();
    let zero = vec![0.0; nx];
    let mut g0 = vec![0.0; d.n_safe];
    m.safe_values(&zero, &mut g0);
    let mut grad = vec![0.0; nx];
    let mut hess = vec![0.0; nx * nx];
    let mut gref = vec![0.0; d.n_safe];
    for k in 1..=n {
        let (fk, ek) = (f_k(k), e_k(k));
        let r = &sp.reference[k * nx..(k + 1) * nx];
        m.safe_values(r, &mut gref);
        for i in 0..d.n_safe {
            if m.safe_kind(i) == SafeKind::Concave {
                // g(x) = c + bᵀx + ½ xᵀ H x with H ⪯ 0: write −½H = L Lᵀ and
                // ‖Lᵀx‖² ≤ bᵀx + c − margin as ‖(2Lᵀx, t − 1)‖ ≤ t + 1.
                m.safe_gradient(i, &zero, &mut grad);
                m.safe_hessian(i, &zero, &mut hess);
                let hm = DMatrix::from_row_slice(nx, nx, &hess) * -0.5;
                // Capped: nalgebra's `new` iterates without a bound.
                let eig = nalgebra::SymmetricEigen::try_new(hm, f64::EPSILON, 10_000)?;
                let mut lt = Vec::new();
                for (c, &l) in eig.eigenvalues.iter().enumerate() {
                    if l > 1e-14 {
                        lt.push(eig.eigenvectors.column(c).transpose() * l.sqrt());
                    }
                }
                // t(U) = bᵀ(F U + e) + c − margin.
                let bv = DVector::from_column_slice(&grad);
                let t_row = fk.transpose() * &bv;
                let t_const = bv.dot(&ek) + g0[i] - sp.safe_margin;
                let mut rows = Vec::new();
                let mut consts = Vec::new();
                // First entry: t + 1.
                rows.push(t_row.iter().copied().collect::<Vec<_>>());
                consts.push(t_const + 1.0);
                for l in &lt {
                    let row = (l * &fk).scale(2.0);
                    rows.push(row.iter().copied().collect());
                    consts.push(2.0 * (l * &ek)[(0, 0)]);
                }
                rows.push(t_row.iter().copied().collect());
                consts.push(t_const - 1.0);
                socs.push((rows, consts));
            } else {
                // −(g(r) + ∇g(r)ᵀ(x − r)) + margin ≤ 0.
                m.safe_gradient(i, r, &mut grad);
                let gv = DVector::from_column_slice(&grad);
                let row = fk.transpose() * &gv;
                let cst = gref[i] + gv.dot(&(&ek - DVector::from_column_slice(r))) - sp.safe_margin;
                // s = cst + rowᵀU ≥ 0  ⇒  A = −row, b = cst.
                nonneg(&mut a_rows, &mut b, row.iter().map(|v| -v).collect(), cst);
                count += 1;
            }
        }
    }
    let (rows, rhs) = (m.rows(), m.rows_rhs());
    for k in 0..n {
        for r in 0..d.n_rows {
            let mut row = vec![0.0; nv];
            for i in 0..nu {
                row[k * nu + i] = rows[r * nu + i];
            }
            nonneg(&mut a_rows, &mut b, row, rhs[r]);
            count += 1;
        }
    }
    cones.push(SupportedConeT::NonnegativeConeT(count));
    // Terminal: ‖Lᵀ(x_N − x̄)‖ ≤ √(1 − margin) with P = L Lᵀ.
    let ts = m.terminal(set);
    let p = DMatrix::from_row_slice(nx, nx, ts.p);
    let l = nalgebra::Cholesky::new(p)?.l();
    let (fnm, en) = (f_k(n), e_k(n));
    let center = DVector::from_column_slice(ts.center);
    let mut t_rows = vec![vec![0.0; nv]];
    let mut t_consts = vec![(1.0f64 - sp.terminal_margin).sqrt()];
    let lt = l.transpose();
    let lf = &lt * &fnm;
    let le = &lt * (&en - &center);
    for i in 0..nx {
        t_rows.push(lf.row(i).iter().copied().collect());
        t_consts.push(le[i]);
    }
    socs.push((t_rows, t_consts));
    // SOC blocks: s = (consts + rows·U) ∈ SOC ⇒ A = −rows, b = consts.
    for (rows, consts) in &socs {
        for (r, c) in rows.iter().zip(consts) {
            a_rows.push(r.iter().map(|v| -v).collect());
            b.push(*c);
        }
        cones.push(SupportedConeT::SecondOrderConeT(rows.len()));
    }
    let a = dense_to_csc(&a_rows, nv);
    let hm = obj_h;
    let upper: Vec<Vec<f64>> = (0..nv)
        .map(|i| {
            (0..nv)
                .map(|j| if j >= i { hm[(i, j)] } else { 0.0 })
                .collect()
        })
        .collect();
    let pm = dense_to_csc(&upper, nv);
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let lin: Vec<f64> = lin.iter().copied().collect();
    let mut solver = DefaultSolver::new(&pm, &lin, &a, &b, &cones, settings).ok()?;
    solver.solve();
    (solver.solution.status == SolverStatus::Solved).then(|| {
        (
            solver.solution.obj_val + constant,
            solver.solution.x.clone(),
        )
    })
}

fn dense_to_csc(rows: &[Vec<f64>], ncols: usize) -> CscMatrix<f64> {
    let m = rows.len();
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..ncols {
        for (i, r) in rows.iter().enumerate() {
            if r[j] != 0.0 {
                rowval.push(i);
                nzval.push(r[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, ncols, colptr, rowval, nzval)
}
