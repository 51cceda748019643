//! Affine expressions in the decision variables, and matrices of them: the
//! vocabulary in which the LMIs are written before they reach the solver.

use std::collections::BTreeMap;

use nalgebra::DMatrix;

/// `constant + Σ coeff·x_var`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Affine {
    /// Coefficients by variable index.
    pub terms: BTreeMap<usize, f64>,
    /// The constant part.
    pub constant: f64,
}

impl Affine {
    /// A constant.
    pub fn constant(c: f64) -> Self {
        Affine {
            terms: BTreeMap::new(),
            constant: c,
        }
    }

    /// The variable `x_i`.
    pub fn var(i: usize) -> Self {
        Affine {
            terms: [(i, 1.0)].into(),
            constant: 0.0,
        }
    }

    /// `self + c·other`.
    pub fn add_scaled(&mut self, other: &Affine, c: f64) {
        if c == 0.0 {
            return;
        }
        self.constant += c * other.constant;
        for (&k, &v) in &other.terms {
            *self.terms.entry(k).or_insert(0.0) += c * v;
        }
    }
}

/// A dense matrix of affine expressions, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct AffMat {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    data: Vec<Affine>,
}

impl AffMat {
    /// All zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        AffMat {
            rows,
            cols,
            data: vec![Affine::default(); rows * cols],
        }
    }

    /// A constant matrix.
    pub fn constant(m: &DMatrix<f64>) -> Self {
        let mut a = AffMat::zeros(m.nrows(), m.ncols());
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                a.at_mut(i, j).constant = m[(i, j)];
            }
        }
        a
    }

    /// Entry `(i, j)`.
    pub fn at(&self, i: usize, j: usize) -> &Affine {
        &self.data[i * self.cols + j]
    }

    /// Mutable entry `(i, j)`.
    pub fn at_mut(&mut self, i: usize, j: usize) -> &mut Affine {
        &mut self.data[i * self.cols + j]
    }

    /// `c · self`.
    pub fn scale(&self, c: f64) -> AffMat {
        let mut out = AffMat::zeros(self.rows, self.cols);
        for (o, s) in out.data.iter_mut().zip(&self.data) {
            o.add_scaled(s, c);
        }
        out
    }

    /// `self + other`.
    pub fn add(&self, other: &AffMat) -> AffMat {
        assert_eq!(
            (self.rows, self.cols),
            (other.rows, other.cols),
            "shape mismatch in AffMat::add"
        );
        let mut out = self.clone();
        for (o, s) in out.data.iter_mut().zip(&other.data) {
            o.add_scaled(s, 1.0);
        }
        out
    }

    /// `M · self` for a constant `M`.
    pub fn left_mul(&self, m: &DMatrix<f64>) -> AffMat {
        assert_eq!(m.ncols(), self.rows, "shape mismatch in AffMat::left_mul");
        let mut out = AffMat::zeros(m.nrows(), self.cols);
        for i in 0..m.nrows() {
            for k in 0..self.rows {
                let c = m[(i, k)];
                if c != 0.0 {
                    for j in 0..self.cols {
                        let src = self.at(k, j).clone();
                        out.at_mut(i, j).add_scaled(&src, c);
                    }
                }
            }
        }
        out
    }

    /// `self · M` for a constant `M`.
    pub fn right_mul(&self, m: &DMatrix<f64>) -> AffMat {
        self.transpose().left_mul(&m.transpose()).transpose()
    }

    /// The transpose.
    pub fn transpose(&self) -> AffMat {
        let mut out = AffMat::zeros(self.cols, self.rows);
        for i in 0..self.rows {
            for j in 0..self.cols {
                *out.at_mut(j, i) = self.at(i, j).clone();
            }
        }
        out
    }

    /// Assembles a block matrix from rows of blocks of matching sizes.
    pub fn blocks(grid: &[Vec<&AffMat>]) -> AffMat {
        let rows: usize = grid.iter().map(|r| r[0].rows).sum();
        let cols: usize = grid[0].iter().map(|b| b.cols).sum();
        let mut out = AffMat::zeros(rows, cols);
        let mut r0 = 0;
        for row in grid {
            let mut c0 = 0;
            for b in row {
                assert_eq!(b.rows, row[0].rows, "block rows of different heights");
                for i in 0..b.rows {
                    for j in 0..b.cols {
                        *out.at_mut(r0 + i, c0 + j) = b.at(i, j).clone();
                    }
                }
                c0 += b.cols;
            }
            assert_eq!(c0, cols, "block rows of different widths");
            r0 += row[0].rows;
        }
        out
    }

    /// Evaluates at a point.
    pub fn eval(&self, x: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(self.rows, self.cols, |i, j| {
            let a = self.at(i, j);
            a.constant + a.terms.iter().map(|(&k, &v)| v * x[k]).sum::<f64>()
        })
    }
}
