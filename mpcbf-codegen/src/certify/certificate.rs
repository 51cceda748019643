//! The certificate: everything needed to re-check, without the SDP solver,
//! that each synthesized set is invariant, respects the input bounds and
//! lies in the safe set. docs/certificate.md documents the JSON.

use mpcbf_dsl::problem::rows;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The smallest margin verification accepts ([`crate::certify::verify`]). Margins are relative (normalized
/// eigenvalues, a contraction factor, distances in the constraint's own
/// units), and f64 rounding in these computations is below 1e-13; a margin
/// of 1e-9 is therefore real, not an artefact of rounding.
pub const MIN_MARGIN: f64 = 1e-9;

/// The version of the certificate's JSON layout.
pub const CERTIFICATE_FORMAT: u32 = 3;

/// Older layouts this tool still reads. Format 1 also stored numbers that
/// verification never checked (margins, `log_det`, volume, semi-axes, the
/// shrink factor); they are ignored when read, recomputed by
/// [`crate::certify::verify::verify`], and dropped when the certificate is written.
/// Format 2 has no contraction claims ([`CertifiedSet::contraction`]);
/// `mpcbf-gen synth SPEC --write` adds them without changing the sets.
pub const READABLE_FORMATS: [u32; 3] = [1, 2, CERTIFICATE_FORMAT];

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

impl Invariance {
    /// The condition in words, for summaries.
    pub fn describe(self) -> &'static str {
        match self {
            Invariance::Discrete => "discrete-time invariance",
            Invariance::Continuous => "the continuous-time condition of Remark 1",
        }
    }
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
    /// `w = (1, δ)`, `z` the monomials of degree ≤ 2 (see `crate::certify::sos`).
    Sos {
        /// `L`, so that the multiplier `s = ‖L w‖²` is a sum of squares.
        #[serde(with = "rows")]
        s_factor: DMatrix<f64>,
        /// The Gram matrix `G` of the remainder.
        #[serde(with = "rows")]
        gram: DMatrix<f64>,
    },
}

/// An SOS certificate `q = ‖L w‖²·h + zᵀGz` of `q ≥ 0` on the set
/// `{h = 1 − δᵀPδ ≥ 0}`, with `z` the monomials of degree ≤ `d` and `w`
/// those of degree ≤ `d − 1` (`d` from the degree of `q`; see `crate::certify::sos`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sos {
    /// `L`, so that the multiplier `‖L w‖²` is a sum of squares.
    #[serde(with = "rows")]
    pub s_factor: DMatrix<f64>,
    /// The Gram matrix `G` of the remainder.
    #[serde(with = "rows")]
    pub gram: DMatrix<f64>,
}

/// The verified margins of one set; every one is positive (or an exact zero
/// for an input whose equilibrium sits on its bound and whose feedback row
/// is exactly zero). Computed by verification, never read from a file.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    /// `(λ_min(G) − N·max|residual|)/max|q_α|` for SOS certificates. With
    /// a disturbance, these are the margins of the inflated set against the
    /// tightened constraints (see [`Robust`]).
    pub safe_set: Vec<f64>,
    /// With a disturbance: the robust conditions' margins.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robust: Option<Robust>,
}

/// The margins of the robust conditions of one set (docs/robust.md).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Robust {
    /// `1 − ρ − max_{w ∈ W} ‖r + w‖_P`: the local law keeps the set
    /// invariant under every disturbance in `W`.
    pub backup: f64,
    /// `1 − ρ − max_{w ∈ W} ‖r + A_cl Φ^{N−1} w‖_P`: a shifted plan that
    /// ended in the set still ends in it after a disturbance.
    pub terminal: f64,
    /// `s = max_{e ∈ B_N} ‖e‖_P`: the set inflated by `1 + s` covers the
    /// last stage's error box around every point of the set.
    pub inflation: f64,
    /// Per input, the room left for the local law at the last stage of a
    /// shifted plan, under the tube's tightening.
    pub terminal_inputs: Vec<f64>,
    /// Per polytopic input row, the same.
    pub terminal_rows: Vec<f64>,
}

/// One invariant set `C_j = {x : h_j(x) = 1 − (x − x̄)ᵀ P (x − x̄) ≥ 0}` with
/// its local law `u = ū + K (x − x̄)` (plus [`CertifiedSet::law`] for a
/// polynomial feedback).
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
    /// Polynomial dynamics with a polynomial feedback: the law's terms of
    /// degree ≥ 2, one polynomial in `δ` per input, so that the local law
    /// is `u = ū + K δ + law(δ)`. Absent for a linear law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub law: Option<Vec<mpcbf_dsl::Polynomial>>,
    /// Polynomial dynamics: the SOS certificate of invariance,
    /// `1 − δ⁺ᵀPδ⁺ ≥ 0` on the set for the exact map under the local law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub invariance: Option<Sos>,
    /// Polynomial dynamics with a disturbance: the level `ρ² < 1` the
    /// invariance certificate proves instead of 1, `δ⁺ᵀPδ⁺ ≤ ρ²` on the set,
    /// which leaves room `1 − ρ` for the disturbance (docs/robust.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<f64>,
    /// A polynomial law: the SOS certificates of its input constraints,
    /// per input bound (lower, then upper), then per polytopic row.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub input_certificates: Vec<Sos>,
    /// How fast the local law contracts the set (docs/certificate.md,
    /// "Contraction"). Absent in format 2, or where synthesis proved none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contraction: Option<Contraction>,
}

/// The claim `V(δ⁺) ≤ λ·V(δ) + μ` for every `δ` in the set, `V(δ) = δᵀPδ`,
/// `δ⁺` the exact model's step under the set's local law, with `λ < 1`.
/// From any state of the set the law then reaches `{V ≤ ε}` within
/// [`Contraction::steps_within`] steps. `μ` covers the equilibrium's
/// residual (the model's fixed point is exact only to rounding).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Contraction {
    /// `λ`, below 1.
    pub lambda: f64,
    /// `μ ≥ 0`.
    pub mu: f64,
    /// Polynomial dynamics: the SOS certificate of
    /// `λ·δᵀPδ + μ − V(δ⁺) ≥ 0` on the set. Linear dynamics need none: the
    /// claim follows from `‖A + BK‖_P`, which verification computes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sos: Option<Sos>,
}

impl Contraction {
    /// The fewest steps `t` with `λᵗ + μ/(1 − λ) ≤ ε`: from `V(δ₀) ≤ 1`,
    /// `V(δ_t) ≤ λᵗ V(δ₀) + μ(1 + λ + … + λ^(t−1))` is at most `ε` by then.
    /// `None` if the claim is not a contraction (`λ ≥ 1`) or `ε` is below
    /// the floor `μ/(1 − λ)` it leaves.
    pub fn steps_within(&self, eps: f64) -> Option<usize> {
        let (l, m) = (self.lambda, self.mu);
        if !((0.0..1.0).contains(&l) && m >= 0.0 && eps > 0.0) {
            return None;
        }
        let room = eps - m / (1.0 - l);
        if !(room > 0.0) {
            return None;
        }
        if room >= 1.0 || l == 0.0 {
            return Some(usize::from(room < 1.0));
        }
        let t = (libm::log(room) / libm::log(l)).ceil();
        (t.is_finite() && t >= 0.0).then_some(t as usize)
    }
}

/// What verification measured of one set: its margins and its size, all
/// recomputed from the stored `P` and `K`. Only `crate::certify::verify` makes
/// these, so every number that reaches generated code or a report was
/// checked, not copied from a file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetFacts {
    /// The verified margins.
    pub margins: Margins,
    /// `log det X`, from the eigenvalues of `P`.
    pub log_det: f64,
    /// The set's volume.
    pub volume: f64,
    /// The semi-axes, largest first.
    pub semi_axes: Vec<f64>,
    /// The verified contraction claim, if the certificate makes one.
    pub contraction: Option<Rate>,
}

/// A verified [`Contraction`]: its `λ` and `μ`, and the margin by which
/// verification proved it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rate {
    /// `λ`.
    pub lambda: f64,
    /// `μ`.
    pub mu: f64,
    /// How much room the proof had (as the other margins: above
    /// `crate::certify::verify::MIN_MARGIN`).
    pub margin: f64,
}

impl Rate {
    /// [`Contraction::steps_within`] of the verified claim.
    pub fn steps_within(&self, eps: f64) -> Option<usize> {
        Contraction {
            lambda: self.lambda,
            mu: self.mu,
            sos: None,
        }
        .steps_within(eps)
    }

    /// One line for generated docs and reports: the claim and the steps the
    /// law needs to reach `V ≤ 0.01`, a tenth of the set's size.
    pub fn describe(&self) -> String {
        let within = match self.steps_within(0.01) {
            Some(t) => format!("reaches V ≤ 0.01 within {t} steps"),
            None => "no bound to V ≤ 0.01".to_string(),
        };
        format!(
            "V(δ⁺) ≤ λ·V(δ) + μ with λ = {}, μ = {}: the law {within}",
            crate::display::num(self.lambda),
            crate::display::num(self.mu)
        )
    }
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
    /// The disturbance box the sets are robust to, as the spec declares it
    /// (absent for a spec without a `disturbance` section). Verification
    /// refuses a certificate whose box is not the spec's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<mpcbf_dsl::problem::Disturbance>,
    /// With `plant = continuous`: the proven sampling gap per state
    /// (`mpcbf_codegen::certify::sampling_gap`), which the sets' disturbance box adds to
    /// the declared one (docs/robust.md). Verification recomputes it from
    /// the spec and refuses a certificate that records another.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampling_gap: Option<Vec<f64>>,
    /// One set per fixed point, in spec order, but for the `auto` points in
    /// `dropped`.
    pub sets: Vec<CertifiedSet>,
    /// The `auto` fixed points synthesis found no certified set for, with
    /// why: reported, not failing the build (absent when none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dropped: Vec<Dropped>,
}

/// An `auto` fixed point without a set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dropped {
    /// The fixed point.
    pub fixed_point: String,
    /// What synthesis said.
    pub reason: String,
}

/// A value that passed `crate::certify::verify`, with what verification measured
/// of each set and the tube it checked them against. Only the verifier
/// constructs it, so a function that takes `Verified<Certificate>` cannot
/// be handed anything unchecked.
#[derive(Debug, Clone, PartialEq)]
pub struct Verified<T>(
    pub(crate) T,
    pub(crate) Vec<SetFacts>,
    pub(crate) Option<crate::certify::tube::Tube>,
);

impl<T> Verified<T> {
    /// The verified value.
    pub fn get(&self) -> &T {
        &self.0
    }

    /// Per set, in order, the margins and sizes verification computed.
    pub fn facts(&self) -> &[SetFacts] {
        &self.1
    }

    /// The tube verification built from the problem and checked every set
    /// against (`None` for a spec with neither a disturbance nor
    /// `plant = continuous`). Everything after certify (`lower`, reports,
    /// the lab) reads this one; only verification builds it, on purpose,
    /// so that a certificate is never checked against a tube it brought.
    pub fn tube(&self) -> Option<&crate::certify::tube::Tube> {
        self.2.as_ref()
    }

    /// Gives up the guarantee and returns the value.
    pub fn into_inner(self) -> T {
        self.0
    }
}

/// Volume of the unit ball in `n` dimensions.
pub fn unit_ball_volume(n: usize) -> f64 {
    let n = n as f64;
    libm::pow(std::f64::consts::PI, n / 2.0) / gamma(n / 2.0 + 1.0)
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

/// Why a certificate file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("cannot read `{}`: {source}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a certificate.
    #[error("`{}` is not a valid certificate: {source}", path.display())]
    Json {
        /// The file.
        path: std::path::PathBuf,
        /// Where the JSON is wrong.
        source: serde_json::Error,
    },
    /// The file is in a layout this tool does not read.
    #[error("`{}` has certificate format {found}, this tool reads formats {:?}; regenerate it with `mpcbf-gen synth SPEC --write`", path.display(), READABLE_FORMATS)]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// Its `format_version`.
        found: u32,
    },
}

/// Reads a certificate file. The content is not trusted: pass it to
/// `crate::certify::verify::verify`. Format 1 files are read too (their unchecked
/// numbers are ignored); [`Certificate::format_version`] says which.
pub fn read(path: &std::path::Path) -> Result<Certificate, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let cert: Certificate = serde_json::from_str(&text).map_err(|source| ReadError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    if !READABLE_FORMATS.contains(&cert.format_version) {
        return Err(ReadError::Format {
            path: path.to_path_buf(),
            found: cert.format_version,
        });
    }
    Ok(cert)
}

/// Writes a verified certificate as pretty JSON, in the current format,
/// atomically and only when the bytes changed.
pub fn write(path: &std::path::Path, cert: &Verified<Certificate>) -> std::io::Result<bool> {
    crate::files::write_if_changed(path, &to_json(cert)?)
}

/// The certificate's JSON as written to files and into generated crates:
/// pretty, in the current format, with a final newline.
pub fn to_json(cert: &Verified<Certificate>) -> std::io::Result<String> {
    let current = Certificate {
        format_version: CERTIFICATE_FORMAT,
        ..cert.get().clone()
    };
    let mut text = serde_json::to_string_pretty(&current).map_err(std::io::Error::other)?;
    text.push('\n');
    Ok(text)
}
