//! Multivariate polynomials with exact monomial bookkeeping.
//!
//! A monomial is its vector of exponents, one per variable; a polynomial maps
//! monomials to non-zero coefficients in a `BTreeMap`, so iteration order (and
//! therefore everything printed or emitted from it) is deterministic. Terms
//! whose coefficient becomes exactly zero are removed; nothing is rounded.

use std::cmp::Ordering;
use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// Exponents of each variable, e.g. `[2, 0, 1]` is `x₀² x₂`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Monomial(pub Vec<u32>);

impl Monomial {
    /// The constant monomial 1 in `nvars` variables.
    pub fn one(nvars: usize) -> Self {
        Monomial(vec![0; nvars])
    }

    /// The monomial `x_i`.
    pub fn var(nvars: usize, i: usize) -> Self {
        let mut e = vec![0; nvars];
        e[i] = 1;
        Monomial(e)
    }

    /// Total degree.
    pub fn degree(&self) -> u32 {
        self.0.iter().sum()
    }

    /// The product of two monomials.
    pub fn mul(&self, other: &Monomial) -> Monomial {
        Monomial(self.0.iter().zip(&other.0).map(|(a, b)| a + b).collect())
    }

    /// Its value at `x`.
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.0
            .iter()
            .zip(x)
            .map(|(&e, &xi)| xi.powi(e as i32))
            .product()
    }
}

/// Graded order: lower total degree first, then lexicographic with the
/// first variable's exponent most significant and larger exponents first,
/// so `1, x, y, x², xy, y²` comes out in the order people write them.
impl Ord for Monomial {
    fn cmp(&self, other: &Self) -> Ordering {
        self.degree()
            .cmp(&other.degree())
            .then_with(|| other.0.cmp(&self.0))
    }
}

impl PartialOrd for Monomial {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// One term of a polynomial, as serialized.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Term {
    /// The coefficient.
    pub coeff: f64,
    /// The exponent of each variable.
    pub powers: Vec<u32>,
}

/// A polynomial in a fixed number of variables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "PolyRepr", try_from = "PolyRepr")]
pub struct Polynomial {
    nvars: usize,
    terms: BTreeMap<Monomial, f64>,
}

#[derive(Serialize, Deserialize)]
struct PolyRepr {
    nvars: usize,
    terms: Vec<Term>,
}

impl From<Polynomial> for PolyRepr {
    fn from(p: Polynomial) -> Self {
        PolyRepr {
            nvars: p.nvars,
            terms: p
                .terms()
                .map(|(m, c)| Term {
                    coeff: c,
                    powers: m.0.clone(),
                })
                .collect(),
        }
    }
}

impl TryFrom<PolyRepr> for Polynomial {
    type Error = String;
    fn try_from(r: PolyRepr) -> Result<Self, String> {
        let mut p = Polynomial::zero(r.nvars);
        for t in r.terms {
            if t.powers.len() != r.nvars {
                return Err(format!(
                    "a term has {} exponents for {} variables",
                    t.powers.len(),
                    r.nvars
                ));
            }
            if !t.coeff.is_finite() {
                return Err("a coefficient is not finite".into());
            }
            p.add_term(Monomial(t.powers), t.coeff);
        }
        Ok(p)
    }
}

impl Polynomial {
    /// The zero polynomial.
    pub fn zero(nvars: usize) -> Self {
        Polynomial {
            nvars,
            terms: BTreeMap::new(),
        }
    }

    /// The constant `c`.
    pub fn constant(nvars: usize, c: f64) -> Self {
        let mut p = Polynomial::zero(nvars);
        p.add_term(Monomial::one(nvars), c);
        p
    }

    /// The variable `x_i`.
    pub fn var(nvars: usize, i: usize) -> Self {
        let mut p = Polynomial::zero(nvars);
        p.add_term(Monomial::var(nvars, i), 1.0);
        p
    }

    /// Number of variables.
    pub fn nvars(&self) -> usize {
        self.nvars
    }

    /// Adds `c · m`, dropping the term if the sum is exactly zero.
    pub fn add_term(&mut self, m: Monomial, c: f64) {
        debug_assert_eq!(m.0.len(), self.nvars);
        if c == 0.0 {
            return;
        }
        let entry = self.terms.entry(m).or_insert(0.0);
        *entry += c;
        if *entry == 0.0 {
            self.terms.retain(|_, v| *v != 0.0);
        }
    }

    /// The terms in graded order.
    pub fn terms(&self) -> impl Iterator<Item = (&Monomial, f64)> {
        self.terms.iter().map(|(m, &c)| (m, c))
    }

    /// Number of non-zero terms.
    pub fn term_count(&self) -> usize {
        self.terms.len()
    }

    /// Whether it is the zero polynomial.
    pub fn is_zero(&self) -> bool {
        self.terms.is_empty()
    }

    /// The coefficient of `m` (zero when absent).
    pub fn coeff(&self, m: &Monomial) -> f64 {
        self.terms.get(m).copied().unwrap_or(0.0)
    }

    /// Total degree; the zero polynomial has degree 0.
    pub fn degree(&self) -> u32 {
        self.terms.keys().map(Monomial::degree).max().unwrap_or(0)
    }

    /// Degree in the variables selected by `mask`.
    pub fn degree_in(&self, mask: &[bool]) -> u32 {
        self.terms
            .keys()
            .map(|m| {
                m.0.iter()
                    .zip(mask)
                    .filter(|(_, s)| **s)
                    .map(|(e, _)| *e)
                    .sum()
            })
            .max()
            .unwrap_or(0)
    }

    /// Its value if it is a constant.
    pub fn as_constant(&self) -> Option<f64> {
        match self.terms.len() {
            0 => Some(0.0),
            1 => self
                .terms
                .iter()
                .next()
                .filter(|(m, _)| m.degree() == 0)
                .map(|(_, &c)| c),
            _ => None,
        }
    }

    /// Whether any coefficient is NaN or infinite.
    pub fn is_finite(&self) -> bool {
        self.terms.values().all(|c| c.is_finite())
    }

    /// `c · self`.
    pub fn scale(&self, c: f64) -> Polynomial {
        let mut p = Polynomial::zero(self.nvars);
        for (m, v) in self.terms() {
            p.add_term(m.clone(), c * v);
        }
        p
    }

    /// `self + other`.
    pub fn add(&self, other: &Polynomial) -> Polynomial {
        let mut p = self.clone();
        for (m, v) in other.terms() {
            p.add_term(m.clone(), v);
        }
        p
    }

    /// `self - other`.
    pub fn sub(&self, other: &Polynomial) -> Polynomial {
        self.add(&other.scale(-1.0))
    }

    /// `self · other`.
    pub fn mul(&self, other: &Polynomial) -> Polynomial {
        let mut p = Polynomial::zero(self.nvars);
        for (a, ca) in self.terms() {
            for (b, cb) in other.terms() {
                p.add_term(a.mul(b), ca * cb);
            }
        }
        p
    }

    /// `self^k` by repeated squaring.
    pub fn pow(&self, mut k: u32) -> Polynomial {
        let mut result = Polynomial::constant(self.nvars, 1.0);
        let mut base = self.clone();
        while k > 0 {
            if k & 1 == 1 {
                result = result.mul(&base);
            }
            k >>= 1;
            if k > 0 {
                base = base.mul(&base);
            }
        }
        result
    }

    /// Its value at `x`.
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.terms().map(|(m, c)| c * m.eval(x)).sum()
    }

    /// `∂p/∂x_i` as a polynomial.
    pub fn derivative(&self, i: usize) -> Polynomial {
        let mut p = Polynomial::zero(self.nvars);
        for (m, c) in self.terms() {
            let e = m.0[i];
            if e > 0 {
                let mut d = m.clone();
                d.0[i] -= 1;
                p.add_term(d, c * e as f64);
            }
        }
        p
    }

    /// The gradient at `x`.
    pub fn gradient(&self, x: &[f64]) -> Vec<f64> {
        (0..self.nvars)
            .map(|i| self.derivative(i).eval(x))
            .collect()
    }

    /// The polynomial `q(δ) = p(x̄ + δ)`: the coordinate shift of
    /// Statement 1 in the paper, expanded exactly in powers of `δ`.
    pub fn shift(&self, center: &[f64]) -> Polynomial {
        let n = self.nvars;
        let shifted: Vec<Polynomial> = (0..n)
            .map(|i| Polynomial::var(n, i).add(&Polynomial::constant(n, center[i])))
            .collect();
        let mut out = Polynomial::zero(n);
        for (m, c) in self.terms() {
            let mut t = Polynomial::constant(n, c);
            for (i, &e) in m.0.iter().enumerate() {
                if e > 0 {
                    t = t.mul(&shifted[i].pow(e));
                }
            }
            out = out.add(&t);
        }
        out
    }

    /// Renders with the given variable names, e.g. `x^2 + y^2 - 1`.
    pub fn display<'a>(&'a self, names: &'a [String]) -> impl fmt::Display + 'a {
        PolyDisplay { p: self, names }
    }
}

struct PolyDisplay<'a> {
    p: &'a Polynomial,
    names: &'a [String],
}

impl fmt::Display for PolyDisplay<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.p.is_zero() {
            return f.write_str("0");
        }
        // Highest degree first reads most naturally.
        for (k, (m, c)) in self
            .p
            .terms()
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .enumerate()
        {
            let (sign, mag) = if c < 0.0 { ("-", -c) } else { ("+", c) };
            match (k, sign) {
                (0, "-") => f.write_str("-")?,
                (0, _) => {}
                _ => write!(f, " {sign} ")?,
            }
            let mut factors = Vec::new();
            for (i, &e) in m.0.iter().enumerate() {
                let name = self.names.get(i).map(String::as_str).unwrap_or("?");
                match e {
                    0 => {}
                    1 => factors.push(name.to_string()),
                    _ => factors.push(format!("{name}^{e}")),
                }
            }
            // Rounded for people (`display::num`); the model's JSON keeps
            // every bit.
            let mag = crate::display::num(mag);
            if factors.is_empty() {
                write!(f, "{mag}")?;
            } else if mag == "1" {
                write!(f, "{}", factors.join("*"))?;
            } else {
                write!(f, "{mag}*{}", factors.join("*"))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn xy() -> (Polynomial, Polynomial) {
        (Polynomial::var(2, 0), Polynomial::var(2, 1))
    }

    #[test]
    fn square_expands_exactly() {
        let (x, _) = xy();
        let p = x.add(&Polynomial::constant(2, 0.5)).pow(2);
        assert_eq!(p.coeff(&Monomial(vec![2, 0])), 1.0);
        assert_eq!(p.coeff(&Monomial(vec![1, 0])), 1.0);
        assert_eq!(p.coeff(&Monomial(vec![0, 0])), 0.25);
        assert_eq!(p.term_count(), 3);
    }

    #[test]
    fn cancellation_removes_terms() {
        let (x, y) = xy();
        let p = x.mul(&y).sub(&y.mul(&x));
        assert!(p.is_zero());
    }

    #[test]
    fn shift_matches_evaluation() {
        let (x, y) = xy();
        let p = x.pow(3).add(&x.mul(&y).scale(-2.0)).add(&y.pow(2));
        let c = [0.3, -0.7];
        let q = p.shift(&c);
        for d in [[0.0, 0.0], [0.1, 0.2], [-1.0, 2.0]] {
            let lhs = q.eval(&d);
            let rhs = p.eval(&[c[0] + d[0], c[1] + d[1]]);
            assert!((lhs - rhs).abs() <= 1e-12, "{lhs} vs {rhs}");
        }
    }

    #[test]
    fn gradient_of_circle() {
        let (x, y) = xy();
        let g = Polynomial::constant(2, 1.0).sub(&x.pow(2)).sub(&y.pow(2));
        assert_eq!(g.gradient(&[0.5, -0.25]), vec![-1.0, 0.5]);
    }

    #[test]
    fn serde_round_trip() {
        let (x, y) = xy();
        let p = x.pow(2).add(&y.scale(-3.5));
        let s = serde_json::to_string(&p).unwrap();
        let back: Polynomial = serde_json::from_str(&s).unwrap();
        assert_eq!(p, back);
    }
}
