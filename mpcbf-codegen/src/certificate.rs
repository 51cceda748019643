//! The certificate: everything needed to re-check, without the SDP solver,
//! that each synthesized set is invariant, respects the input bounds and
//! lies in the safe set. docs/certificate.md documents the JSON.

use mpcbf_dsl::model::rows;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The version of the certificate's JSON layout.
pub const CERTIFICATE_FORMAT: u32 = 1;

/// Which invariance condition synthesis imposed. Verification always checks
/// discrete-time invariance of the discretized model, whatever was imposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Invariance {
    /// `(A_d + B_d K)ᵀ P (A_d + B_d K) ⪯ (1 − ε) P` on the exact discretized
    /// model: what the controller actually runs.
    #[default]
    Discrete,
    /// The paper's continuous-time condition `Ȧ X + X Aᵀ + B Y + Yᵀ Bᵀ ⪯ 0`,
    /// for comparison (Remark 1); it does not by itself make the sampled
    /// system invariant, and verification says so when it is not.
    Continuous,
}

/// How one safe-set constraint is certified for one set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Multiplier {
    /// A halfspace: `c − 2·sqrt(bᵀ X b) ≥ 0` needs no multiplier.
    Halfspace,
    /// A quadratic: the exact S-lemma with multiplier `λ`,
    /// `[[Q + λP, b], [bᵀ, c − λ]] ⪰ 0`.
    SLemma {
        /// `λ ≥ 0`.
        lambda: f64,
    },
    /// A polynomial of degree 3–4: `q = ‖L w‖²·h + zᵀ G z` with
    /// `w = (1, δ)`, `z` the monomials of degree ≤ 2 (see `crate::sos`).
    Sos {
        /// `L`, so that the multiplier `s = ‖L w‖²` is a sum of squares.
        #[serde(with = "rows")]
        s_factor: DMatrix<f64>,
        /// The Gram matrix `G` of the remainder.
        #[serde(with = "rows")]
        gram: DMatrix<f64>,
    },
}

/// The verified margins of one set; every one is positive (or an exact zero
/// for an input whose equilibrium sits on its bound and whose feedback row
/// is exactly zero).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Margins {
    /// `1 − ρ − ‖r‖_P`: contraction `ρ` of the closed loop in the set's
    /// norm, less the equilibrium residual `r`.
    pub invariance: f64,
    /// Per input, the distance (in input units) from the worst input over
    /// the set to the nearer bound.
    pub inputs: Vec<f64>,
    /// Per polytopic input row, the same distance.
    pub input_rows: Vec<f64>,
    /// Per safe-set constraint: `c − 2‖b‖_X` for halfspaces, the smallest
    /// eigenvalue of the normalized S-lemma matrix for quadratics, and
    /// `(λ_min(G) − N·max|residual|)/max|q_α|` for SOS certificates.
    pub safe_set: Vec<f64>,
}

/// One invariant set `C_j = {x : h_j(x) = 1 − (x − x̄)ᵀ P (x − x̄) ≥ 0}` with
/// its local law `u = ū + K (x − x̄)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CertifiedSet {
    /// The fixed point's name.
    pub fixed_point: String,
    /// `x̄`.
    pub center: Vec<f64>,
    /// `ū`.
    pub input: Vec<f64>,
    /// The shape `X` (the set is `δᵀ X⁻¹ δ ≤ 1`).
    #[serde(with = "rows")]
    pub x: DMatrix<f64>,
    /// `P = X⁻¹` exactly as `h_j` uses it and as it is emitted.
    #[serde(with = "rows")]
    pub x_inv: DMatrix<f64>,
    /// The feedback gain `K`, m×n.
    #[serde(with = "rows")]
    pub k: DMatrix<f64>,
    /// One per safe-set constraint, in spec order.
    pub multipliers: Vec<Multiplier>,
    /// `log det X`.
    pub log_det: f64,
    /// The set's volume.
    pub volume: f64,
    /// The semi-axes, largest first.
    pub semi_axes: Vec<f64>,
    /// The factor the semi-axes were shrunk by after the solver so that
    /// every margin became strictly positive (1 if none was needed).
    pub shrink: f64,
    /// The verified margins.
    pub margins: Margins,
}

/// The certificate of one spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Certificate {
    /// Layout version, [`CERTIFICATE_FORMAT`].
    pub format_version: u32,
    /// The mpcbf version that made it.
    pub tool_version: String,
    /// SHA-256 of the spec it certifies.
    pub spec_sha256: String,
    /// The invariance condition synthesis imposed.
    pub invariance: Invariance,
    /// One set per fixed point, in spec order.
    pub sets: Vec<CertifiedSet>,
}

/// A value that passed [`crate::verify`]. Only the verifier constructs it, so
/// a function that takes `Verified<Certificate>` cannot be handed anything
/// unchecked.
#[derive(Debug, Clone, PartialEq)]
pub struct Verified<T>(pub(crate) T);

impl<T> Verified<T> {
    /// The verified value.
    pub fn get(&self) -> &T {
        &self.0
    }

    /// Gives up the guarantee and returns the value.
    pub fn into_inner(self) -> T {
        self.0
    }
}

/// Volume of the unit ball in `n` dimensions.
pub fn unit_ball_volume(n: usize) -> f64 {
    let n = n as f64;
    std::f64::consts::PI.powf(n / 2.0) / gamma(n / 2.0 + 1.0)
}

/// Γ(x) for the half-integers and integers that unit-ball volumes need.
fn gamma(x: f64) -> f64 {
    if (x - 1.0).abs() < 1e-12 || (x - 2.0).abs() < 1e-12 {
        return 1.0;
    }
    if (x - 0.5).abs() < 1e-12 {
        return std::f64::consts::PI.sqrt();
    }
    (x - 1.0) * gamma(x - 1.0)
}

/// Where a spec's certificate lives: beside the spec, `NAME.cert.json`, so
/// it is committed and reviewed with the spec.
pub fn path_for(spec: &std::path::Path) -> std::path::PathBuf {
    spec.with_extension("cert.json")
}

/// Reads a certificate file. The content is not trusted: pass it to
/// [`crate::verify::verify`].
pub fn read(path: &std::path::Path) -> Result<Certificate, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    let cert: Certificate = serde_json::from_str(&text)
        .map_err(|e| format!("`{}` is not a valid certificate: {e}", path.display()))?;
    if cert.format_version != CERTIFICATE_FORMAT {
        return Err(format!(
            "`{}` has certificate format {}, this tool reads format {CERTIFICATE_FORMAT}",
            path.display(),
            cert.format_version
        ));
    }
    Ok(cert)
}

/// Writes a verified certificate as pretty JSON, atomically (a temporary
/// file renamed into place) and only when the bytes changed.
pub fn write(path: &std::path::Path, cert: &Verified<Certificate>) -> std::io::Result<bool> {
    let mut text = serde_json::to_string_pretty(cert.get()).map_err(std::io::Error::other)?;
    text.push('\n');
    if std::fs::read_to_string(path).is_ok_and(|old| old == text) {
        return Ok(false);
    }
    let tmp = path.with_extension("cert.json.tmp");
    std::fs::write(&tmp, &text)?;
    std::fs::rename(&tmp, path)?;
    Ok(true)
}
