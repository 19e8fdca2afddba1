//! GUM uncertainty budgets (JCGM 100:2008, "Guide to the expression of uncertainty in measurement"),
//! as used for Table 1 of Hibi et al.: standard uncertainties of the inputs by Type A (4.2) or Type B
//! (4.3) evaluation, sensitivity coefficients (5.1.3), the combined standard uncertainty by the law of
//! propagation of uncertainty (5.1.2 uncorrelated, 5.2.2 correlated), the effective degrees of freedom
//! by the Welch-Satterthwaite formula (G.4.1), the coverage factor (6.2.1, 6.3, G.3.4) and the
//! expanded uncertainty U = k u_c (6.2.1).
//!
//! # Budget file (TOML)
//!
//! Every table is checked strictly: a misspelt key is an error that names it. Top level:
//!
//! | key | meaning |
//! | --- | --- |
//! | `title` | free text (optional) |
//! | `measurand`, `unit` | name and unit of the output quantity Y (optional; default "y", "") |
//! | `estimate` | the output estimate y (optional; computed when `model` is given) |
//! | `model` | measurement model f(X1..XN) in the input names ([`super::expr`]); optional |
//! | `level` | confidence level for k = t_{nu_eff}((1 + level)/2) (G.3.4, G.4.1); default 0.95 |
//! | `k` | a fixed coverage factor instead of `level` (6.2.1, 6.3.3) |
//! | `dof_rounding` | `"truncate"` (default; nu_eff rounded down to an integer before looking up t, as the GUM does in G.4.1 note 1 and H.1.6) or `"none"` |
//! | `notes` | free text (optional) |
//!
//! Each `[[input]]`: `name` (unique), `description`, `unit`, `estimate` (optional except with a model),
//! `type` = `"A"` or `"B"` (default: A with `readings`, otherwise B), `distribution` = `"normal"`
//! (default), `"uniform"` (alias `"rectangular"`) or `"triangular"`, `c` (sensitivity coefficient,
//! required unless a `model` computes it), `dof` (degrees of freedom; `inf` allowed) or
//! `u_reliability` (the relative uncertainty of u, giving dof = 1/(2 r^2), G.4.2), and exactly one of:
//! - `u`: the standard uncertainty itself;
//! - `readings = [...]`: repeated observations; estimate = their mean (4.2.1), u = s/sqrt(n) (4.2.3),
//!   dof = n - 1 (G.3.3);
//! - `a`: the half-width of a `"uniform"` (u = a/sqrt 3, 4.3.7) or `"triangular"` (u = a/sqrt 6, 4.3.9)
//!   distribution;
//! - `expanded` with `k` (u = U/k, 4.3.3) or with `level` (u = U/z, z the normal quantile, 4.3.4) for a
//!   `"normal"` input.
//!
//! Where no degrees of freedom are given (and none follow from readings), they are taken as infinite
//! (the input's u is treated as exactly known, G.4.3); the result records which inputs this applied to.
//!
//! Each `[[correlation]]`: `between = ["NAME1", "NAME2"]`, `r` in [-1, 1] (the correlation coefficient
//! r(x_i, x_j) of 5.2.2, eq. 14). The correlation matrix must be positive semi-definite.
//!
//! # Effective degrees of freedom with correlated inputs
//! The Welch-Satterthwaite formula (G.4.1, eq. G.2b) is derived for independent components; the GUM
//! gives no rule for correlated ones. Here inputs linked by non-zero correlations (directly or through
//! other inputs) are pooled into one group, and each group's variance
//! u_g^2 = sum_{i,j in g} r_ij c_i u_i c_j u_j enters eq. (G.2b) as one independent component:
//! nu_eff = u_c^4 / sum_g u_g^4 / nu_g. The group's nu_g is the members' common degrees of freedom when
//! they agree, which is exact when their estimates come from the same n observations (as in H.2: the
//! estimated variance of sum c_i x_i is then a scaled chi-square with n - 1 degrees of freedom), and the
//! smallest member's otherwise (the conservative side). Without correlations this is eq. (G.2b) itself;
//! when every nu_i is infinite nu_eff is infinite.
//!
//! # Shares
//! `share` is (c_i u_i)^2 / sum_j (c_j u_j)^2, the input's part of the uncorrelated sum of squares
//! (the shares add to 100 %); the correlation terms 2 sum r_ij c_i u_i c_j u_j are reported separately.

use super::expr::Expr;
use super::stats::{normal_quantile, t_quantile};
use super::AnalysisError;
use serde::{Deserialize, Serialize, Serializer};

/// Type A or Type B evaluation of a standard uncertainty (JCGM 100:2008 4.2, 4.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum EvaluationType {
    /// Statistical analysis of series of observations (4.2).
    A,
    /// Other means: calibration certificates, specifications, judgement (4.3).
    B,
}

/// The distribution assumed for an input quantity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Distribution {
    /// Normal (Gaussian), 4.3.3 and 4.3.4; also the distribution of a Type A mean.
    Normal,
    /// Rectangular (uniform) of half-width a: u = a/sqrt(3) (4.3.7).
    Uniform,
    /// Triangular (symmetric) of half-width a: u = a/sqrt(6) (4.3.9).
    Triangular,
}

impl Distribution {
    /// The label used in tables and files.
    pub fn label(self) -> &'static str {
        match self {
            Distribution::Normal => "normal",
            Distribution::Uniform => "uniform",
            Distribution::Triangular => "triangular",
        }
    }
}

/// How an input's standard uncertainty was obtained.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Basis {
    /// Given directly as `u`.
    Given,
    /// From repeated readings: s/sqrt(n) (4.2.3).
    Readings {
        /// Number of readings n.
        n: usize,
        /// Their mean (the estimate, 4.2.1).
        mean: f64,
        /// Their experimental standard deviation s (4.2.2).
        std_dev: f64,
    },
    /// From the half-width of a rectangular or triangular distribution: a / divisor.
    HalfWidth {
        /// Half-width a.
        a: f64,
        /// sqrt(3) (uniform) or sqrt(6) (triangular).
        divisor: f64,
    },
    /// From an expanded uncertainty: U / k (4.3.3, 4.3.4).
    Expanded {
        /// The expanded uncertainty U.
        expanded: f64,
        /// The coverage factor it was stated with (from `level` through the normal quantile).
        k: f64,
    },
}

/// Where a sensitivity coefficient came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SensitivitySource {
    /// Given in the budget (`c`).
    Given,
    /// Central finite difference of the budget's `model` at the input estimates (5.1.3).
    Model,
}

/// One input quantity X_i of the budget, already validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Input {
    /// Unique name (used by correlations and the model).
    pub name: String,
    /// What the input is and what causes its uncertainty.
    pub description: String,
    /// Unit of the estimate and of u.
    pub unit: String,
    /// The estimate x_i, where known.
    pub estimate: Option<f64>,
    /// Type A or B evaluation.
    pub kind: EvaluationType,
    /// The assumed distribution.
    pub distribution: Distribution,
    /// Standard uncertainty u(x_i) >= 0.
    pub u: f64,
    /// How u was obtained.
    pub basis: Basis,
    /// Sensitivity coefficient c_i = df/dx_i (5.1.3).
    pub c: f64,
    /// Where c came from.
    pub c_source: SensitivitySource,
    /// Degrees of freedom nu_i (> 0, may be infinite).
    pub dof: f64,
    /// False when no degrees of freedom were given and infinity was assumed.
    pub dof_given: bool,
}

impl Input {
    /// A Type B, normal input with standard uncertainty `u`, sensitivity `c` and infinite (assumed)
    /// degrees of freedom; adjust the public fields or use [`Input::with_dof`] for the rest.
    pub fn new(name: &str, u: f64, c: f64) -> Input {
        Input {
            name: name.to_string(),
            description: String::new(),
            unit: String::new(),
            estimate: None,
            kind: EvaluationType::B,
            distribution: Distribution::Normal,
            u,
            basis: Basis::Given,
            c,
            c_source: SensitivitySource::Given,
            dof: f64::INFINITY,
            dof_given: false,
        }
    }

    /// The same input with the given degrees of freedom.
    pub fn with_dof(mut self, dof: f64) -> Input {
        self.dof = dof;
        self.dof_given = true;
        self
    }
}

/// A correlation coefficient r(x_i, x_j) between two inputs (5.2.2, eq. 14).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Correlation {
    /// The two input names.
    pub between: [String; 2],
    /// The coefficient, in [-1, 1].
    pub r: f64,
}

/// How the coverage factor k is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Coverage {
    /// k = t_{nu_eff}((1 + level)/2): Student t at the effective degrees of freedom (G.3.4, G.4.1).
    Level(f64),
    /// A fixed k (6.2.1, 6.3.3).
    Factor(f64),
}

impl Default for Coverage {
    /// A 95 % level.
    fn default() -> Self {
        Coverage::Level(0.95)
    }
}

/// Whether nu_eff is rounded before the t quantile is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DofRounding {
    /// Truncate to the next lower integer (JCGM 100:2008 G.4.1 note 1, as in example H.1).
    #[default]
    Truncate,
    /// Use the fractional value.
    None,
}

/// A validated uncertainty budget (see the module docs for the file format).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Budget {
    /// Free-text title.
    pub title: String,
    /// Name of the measurand Y.
    pub measurand: String,
    /// Unit of Y (and of u_c, U).
    pub unit: String,
    /// The output estimate y, where known.
    pub estimate: Option<f64>,
    /// The measurement model, where given.
    pub model: Option<String>,
    /// Choice of the coverage factor.
    pub coverage: Coverage,
    /// Rounding of nu_eff.
    pub dof_rounding: DofRounding,
    /// The inputs X_i.
    pub inputs: Vec<Input>,
    /// Correlations between inputs (absent pairs are uncorrelated).
    pub correlations: Vec<Correlation>,
    /// Free-text notes.
    pub notes: String,
}

/// One row of the evaluated budget.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Contribution {
    /// Input name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Unit of the input.
    pub unit: String,
    /// Estimate x_i.
    pub estimate: Option<f64>,
    /// Type A or B.
    #[serde(rename = "type")]
    pub kind: EvaluationType,
    /// Distribution.
    pub distribution: Distribution,
    /// Standard uncertainty u(x_i).
    pub u: f64,
    /// How u was obtained.
    pub basis: Basis,
    /// Sensitivity coefficient c_i.
    pub c: f64,
    /// Where c came from.
    pub c_source: SensitivitySource,
    /// The uncertainty contribution u_i(y) = c_i u(x_i) (5.1.3), in the unit of Y.
    pub contribution: f64,
    /// Degrees of freedom ("inf" in JSON when infinite).
    #[serde(serialize_with = "ser_dof")]
    pub dof: f64,
    /// False when infinity was assumed for want of a value.
    pub dof_given: bool,
    /// (c_i u_i)^2 / sum_j (c_j u_j)^2 in percent.
    pub share_percent: f64,
}

/// How the coverage factor was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CoverageResult {
    /// "student_t" or "fixed".
    pub method: &'static str,
    /// The confidence level for the Student-t method.
    pub level: Option<f64>,
    /// Degrees of freedom the t quantile was taken at (after rounding); "inf" when infinite.
    #[serde(serialize_with = "ser_opt_dof")]
    pub dof: Option<f64>,
    /// The coverage factor k.
    pub k: f64,
}

/// The evaluated budget.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BudgetResult {
    /// Title.
    pub title: String,
    /// Measurand name.
    pub measurand: String,
    /// Unit of Y.
    pub unit: String,
    /// Output estimate y (given, or computed from the model).
    pub estimate: Option<f64>,
    /// The model, if any.
    pub model: Option<String>,
    /// One row per input, in file order.
    pub inputs: Vec<Contribution>,
    /// The correlations used.
    pub correlations: Vec<Correlation>,
    /// sum (c_i u_i)^2.
    pub uncorrelated_variance: f64,
    /// 2 sum_{i<j} r_ij c_i u_i c_j u_j (5.2.2, eq. 16).
    pub correlation_variance: f64,
    /// u_c^2, the sum of the two.
    pub variance: f64,
    /// Combined standard uncertainty u_c(y) (5.1.2, 5.2.2).
    pub combined_uncertainty: f64,
    /// Effective degrees of freedom by Welch-Satterthwaite (G.4.1); "inf" in JSON when infinite.
    #[serde(serialize_with = "ser_dof")]
    pub effective_dof: f64,
    /// Rounding applied before the t lookup.
    pub dof_rounding: DofRounding,
    /// Names of inputs whose degrees of freedom were not given (infinity assumed).
    pub dof_assumed_infinite: Vec<String>,
    /// Coverage factor and how it was chosen.
    pub coverage: CoverageResult,
    /// Expanded uncertainty U = k u_c (6.2.1).
    pub expanded_uncertainty: f64,
}

fn ser_dof<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_str("inf")
    }
}

fn ser_opt_dof<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) => ser_dof(v, s),
        None => s.serialize_none(),
    }
}

// ---------------------------------------------------------------------------------------------
// File format (raw, as written) and its validation.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBudget {
    title: Option<String>,
    measurand: Option<String>,
    unit: Option<String>,
    estimate: Option<f64>,
    model: Option<String>,
    level: Option<f64>,
    k: Option<f64>,
    dof_rounding: Option<DofRounding>,
    notes: Option<String>,
    #[serde(default)]
    input: Vec<RawInput>,
    #[serde(default)]
    correlation: Vec<RawCorrelation>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInput {
    name: Option<String>,
    description: Option<String>,
    unit: Option<String>,
    estimate: Option<f64>,
    #[serde(rename = "type")]
    kind: Option<String>,
    distribution: Option<String>,
    u: Option<f64>,
    readings: Option<Vec<f64>>,
    a: Option<f64>,
    expanded: Option<f64>,
    k: Option<f64>,
    level: Option<f64>,
    c: Option<f64>,
    dof: Option<f64>,
    u_reliability: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCorrelation {
    between: Option<Vec<String>>,
    r: Option<f64>,
}

fn err(msg: String) -> AnalysisError {
    AnalysisError::Budget(msg)
}

/// Line and column (1-based) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, col)
}

/// Which table a byte offset falls in: "[[input]] #3 (\"V0\")", "[[correlation]] #1" or "the top level".
fn section_at(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let (mut inputs, mut corrs, mut current) = (0usize, 0usize, String::from("the top level"));
    let mut name: Option<String> = None;
    for line in before.lines() {
        let l = line.trim();
        if l.starts_with("[[input]]") {
            inputs += 1;
            current = format!("[[input]] #{inputs}");
            name = None;
        } else if l.starts_with("[[correlation]]") {
            corrs += 1;
            current = format!("[[correlation]] #{corrs}");
            name = None;
        } else if let Some(rest) = l.strip_prefix("name") {
            if let Some(v) = rest.trim_start().strip_prefix('=') {
                name = Some(v.trim().trim_matches('"').to_string());
            }
        }
    }
    match name {
        Some(n) if current.starts_with("[[input]]") => format!("{current} (\"{n}\")"),
        _ => current,
    }
}

fn toml_error(text: &str, e: &toml::de::Error) -> AnalysisError {
    let msg = e.message().trim().replace('\n', " ");
    let hint = if msg.contains("unknown field") {
        "; correct or remove that key"
    } else if msg.contains("missing field") {
        "; add it"
    } else {
        ""
    };
    match e.span() {
        Some(span) => {
            let (line, col) = line_col(text, span.start);
            err(format!(
                "line {line}, column {col}, in {}: {msg}{hint}",
                section_at(text, span.start)
            ))
        }
        None => err(format!("{msg}{hint}")),
    }
}

fn check_dof(what: &str, dof: f64) -> Result<f64, AnalysisError> {
    if dof.is_nan() || dof <= 0.0 {
        Err(err(format!(
            "{what}: degrees of freedom must be > 0 (inf allowed), got {dof}"
        )))
    } else {
        Ok(dof)
    }
}

fn validate_input(raw: RawInput, index: usize, has_model: bool) -> Result<Input, AnalysisError> {
    let name = raw
        .name
        .ok_or_else(|| {
            err(format!(
                "[[input]] #{index} has no `name`; give every input a unique name"
            ))
        })?
        .trim()
        .to_string();
    if name.is_empty() {
        return Err(err(format!(
            "[[input]] #{index} has an empty `name`; give every input a unique name"
        )));
    }
    let who = format!("input '{name}'");
    let finite = |key: &str, v: Option<f64>| -> Result<Option<f64>, AnalysisError> {
        match v {
            Some(x) if !x.is_finite() => {
                Err(err(format!("{who}: `{key}` = {x} is not a finite number")))
            }
            other => Ok(other),
        }
    };
    let estimate = finite("estimate", raw.estimate)?;
    let u_given = finite("u", raw.u)?;
    let a = finite("a", raw.a)?;
    let expanded = finite("expanded", raw.expanded)?;
    let k_in = finite("k", raw.k)?;
    let c = finite("c", raw.c)?;

    let distribution = match raw.distribution.as_deref() {
        None | Some("normal") | Some("gaussian") => Distribution::Normal,
        Some("uniform") | Some("rectangular") => Distribution::Uniform,
        Some("triangular") => Distribution::Triangular,
        Some(other) => {
            return Err(err(format!(
                "{who}: unknown distribution {other:?}; use \"normal\", \"uniform\" (or \
                 \"rectangular\") or \"triangular\""
            )))
        }
    };
    let distribution_given = raw.distribution.is_some();

    let sources: Vec<&str> = [
        ("u", u_given.is_some()),
        ("readings", raw.readings.is_some()),
        ("a", a.is_some()),
        ("expanded", expanded.is_some()),
    ]
    .iter()
    .filter(|(_, present)| *present)
    .map(|(k, _)| *k)
    .collect();
    if sources.is_empty() {
        return Err(err(format!(
            "{who} has no uncertainty: give `u` (standard uncertainty), `readings = [...]` \
             (Type A, JCGM 100:2008 4.2), `a` (half-width of a uniform or triangular distribution, \
             4.3.7, 4.3.9) or `expanded` with `k` or `level` (4.3.3, 4.3.4)"
        )));
    }
    if sources.len() > 1 {
        return Err(err(format!(
            "{who} gives its uncertainty more than once ({}); keep exactly one of u, readings, a, \
             expanded",
            sources.join(", ")
        )));
    }
    if (k_in.is_some() || raw.level.is_some()) && expanded.is_none() {
        return Err(err(format!(
            "{who}: `k` and `level` of an input only go with `expanded` (u = U/k); remove them or \
             give `expanded`"
        )));
    }

    let mut estimate = estimate;
    let mut dof_from_data = None;
    let (u, basis) = if let Some(u) = u_given {
        if u < 0.0 {
            return Err(err(format!(
                "{who}: negative standard uncertainty u = {u}; an uncertainty is >= 0"
            )));
        }
        (u, Basis::Given)
    } else if let Some(r) = raw.readings {
        if r.len() < 2 {
            return Err(err(format!(
                "{who}: `readings` needs at least 2 values for a Type A evaluation, got {}",
                r.len()
            )));
        }
        if let Some(i) = r.iter().position(|x| !x.is_finite()) {
            return Err(err(format!(
                "{who}: reading #{} ({}) is not a finite number",
                i + 1,
                r[i]
            )));
        }
        if estimate.is_some() {
            return Err(err(format!(
                "{who}: the estimate of an input with `readings` is their mean (4.2.1); remove \
                 `estimate`"
            )));
        }
        if distribution != Distribution::Normal {
            return Err(err(format!(
                "{who}: the mean of `readings` is taken as normally distributed; remove \
                 `distribution` or set it to \"normal\""
            )));
        }
        let n = r.len();
        let mean = super::stats::mean(&r)?;
        let s = super::stats::sample_std_dev(&r)?;
        estimate = Some(mean);
        dof_from_data = Some((n - 1) as f64);
        (
            s / (n as f64).sqrt(),
            Basis::Readings {
                n,
                mean,
                std_dev: s,
            },
        )
    } else if let Some(a) = a {
        if a < 0.0 {
            return Err(err(format!(
                "{who}: negative half-width a = {a}; a half-width is >= 0"
            )));
        }
        let divisor = match distribution {
            Distribution::Uniform => 3f64.sqrt(),
            Distribution::Triangular => 6f64.sqrt(),
            Distribution::Normal => {
                return Err(err(format!(
                    "{who}: a half-width `a` needs distribution = \"uniform\" or \"triangular\"{}",
                    if distribution_given {
                        "; for a normal input give `u` or `expanded` with `k`"
                    } else {
                        ""
                    }
                )))
            }
        };
        (a / divisor, Basis::HalfWidth { a, divisor })
    } else {
        let expanded = expanded.unwrap_or(f64::NAN);
        if expanded < 0.0 {
            return Err(err(format!(
                "{who}: negative expanded uncertainty {expanded}; an uncertainty is >= 0"
            )));
        }
        if distribution != Distribution::Normal {
            return Err(err(format!(
                "{who}: `expanded` with a coverage factor describes a normal distribution (4.3.3); \
                 use `a` for a {} one",
                distribution.label()
            )));
        }
        let k = match (k_in, raw.level) {
            (Some(k), None) => {
                if k <= 0.0 {
                    return Err(err(format!("{who}: coverage factor k = {k} must be > 0")));
                }
                k
            }
            (None, Some(level)) => {
                if !(level > 0.0 && level < 1.0) {
                    return Err(err(format!(
                        "{who}: `level` = {level} must lie strictly between 0 and 1"
                    )));
                }
                normal_quantile(0.5 * (1.0 + level))?
            }
            (None, None) => {
                return Err(err(format!(
                    "{who}: `expanded` needs the coverage factor `k` it was stated with (or its \
                     `level`)"
                )))
            }
            (Some(_), Some(_)) => {
                return Err(err(format!(
                    "{who}: give `k` or `level` for `expanded`, not both"
                )))
            }
        };
        (expanded / k, Basis::Expanded { expanded, k })
    };

    let kind = match raw.kind.as_deref() {
        Some("A") | Some("a") => EvaluationType::A,
        Some("B") | Some("b") => EvaluationType::B,
        None if matches!(basis, Basis::Readings { .. }) => EvaluationType::A,
        None => EvaluationType::B,
        Some(other) => {
            return Err(err(format!(
                "{who}: type {other:?} is neither \"A\" nor \"B\" (JCGM 100:2008 4.2, 4.3)"
            )))
        }
    };
    if kind == EvaluationType::B && matches!(basis, Basis::Readings { .. }) {
        return Err(err(format!(
            "{who}: `readings` make a Type A evaluation (4.2); set type = \"A\" or remove `type`"
        )));
    }

    let (dof, dof_given) = match (raw.dof, raw.u_reliability, dof_from_data) {
        (Some(_), _, Some(n1)) | (_, Some(_), Some(n1)) => {
            return Err(err(format!(
                "{who}: the degrees of freedom of `readings` are n - 1 = {n1}; remove `dof` / \
                 `u_reliability`"
            )))
        }
        (Some(_), Some(_), None) => {
            return Err(err(format!(
                "{who}: give `dof` or `u_reliability`, not both"
            )))
        }
        (Some(d), None, None) => (check_dof(&who, d)?, true),
        (None, Some(r), None) => {
            if !(r.is_finite() && r > 0.0) {
                return Err(err(format!(
                    "{who}: `u_reliability` (relative uncertainty of u, G.4.2) must be finite and \
                     > 0, got {r}"
                )));
            }
            (0.5 / (r * r), true)
        }
        (None, None, Some(n1)) => (n1, true),
        (None, None, None) => (f64::INFINITY, false),
    };

    let (c, c_source) = match (c, has_model) {
        (Some(_), true) => {
            return Err(err(format!(
                "{who}: `c` is computed from the budget's `model`; remove `c` (or remove `model`)"
            )))
        }
        (Some(c), false) => (c, SensitivitySource::Given),
        (None, true) => (f64::NAN, SensitivitySource::Model),
        (None, false) => {
            return Err(err(format!(
                "{who} has no sensitivity coefficient `c` (df/dx, 5.1.3); add c = 1.0 if it enters \
                 the result directly, or give a `model`"
            )))
        }
    };

    Ok(Input {
        name,
        description: raw.description.unwrap_or_default(),
        unit: raw.unit.unwrap_or_default(),
        estimate,
        kind,
        distribution,
        u,
        basis,
        c,
        c_source,
        dof,
        dof_given,
    })
}

impl Budget {
    /// Reads and validates a budget file (format in the module docs). Errors name the line, the table
    /// (`[[input]] #3 ("V0")`) or the input, the problem and the fix.
    pub fn from_toml_str(text: &str) -> Result<Budget, AnalysisError> {
        let raw: RawBudget = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        if raw.input.is_empty() {
            return Err(err(
                "the budget has no inputs; add at least one [[input]] table".into(),
            ));
        }
        let coverage = match (raw.level, raw.k) {
            (Some(_), Some(_)) => {
                return Err(err(
                    "give either `level` (k from the t distribution) or a fixed `k`, not both"
                        .into(),
                ))
            }
            (Some(l), None) => Coverage::Level(l),
            (None, Some(k)) => Coverage::Factor(k),
            (None, None) => Coverage::default(),
        };
        let has_model = raw.model.is_some();
        let mut inputs = Vec::with_capacity(raw.input.len());
        for (i, r) in raw.input.into_iter().enumerate() {
            inputs.push(validate_input(r, i + 1, has_model)?);
        }
        let mut correlations = Vec::with_capacity(raw.correlation.len());
        for (i, c) in raw.correlation.into_iter().enumerate() {
            let which = format!("[[correlation]] #{}", i + 1);
            let between = c.between.ok_or_else(|| {
                err(format!(
                    "{which} has no `between`; give between = [\"NAME1\", \"NAME2\"]"
                ))
            })?;
            let [a, b]: [String; 2] = between.try_into().map_err(|v: Vec<String>| {
                err(format!(
                    "{which}: `between` must name exactly two inputs, got {}",
                    v.len()
                ))
            })?;
            let r = c.r.ok_or_else(|| {
                err(format!(
                    "{which} ({a}, {b}) has no coefficient `r`; add r = ... in [-1, 1]"
                ))
            })?;
            correlations.push(Correlation { between: [a, b], r });
        }
        let mut budget = Budget {
            title: raw.title.unwrap_or_default(),
            measurand: raw.measurand.unwrap_or_else(|| "y".into()),
            unit: raw.unit.unwrap_or_default(),
            estimate: raw.estimate,
            model: raw.model,
            coverage,
            dof_rounding: raw.dof_rounding.unwrap_or_default(),
            inputs,
            correlations,
            notes: raw.notes.unwrap_or_default(),
        };
        budget.check()?;
        if budget.model.is_some() {
            budget.apply_model()?;
        }
        Ok(budget)
    }

    /// Validates the budget's invariants (also for budgets built in code): unique names; every u
    /// finite and not negative; c finite; dof > 0; coverage level in (0, 1) or k > 0; correlations
    /// name two different known inputs once, with r in [-1, 1]; a positive semi-definite correlation
    /// matrix.
    pub fn check(&self) -> Result<(), AnalysisError> {
        if self.inputs.is_empty() {
            return Err(err("the budget has no inputs".into()));
        }
        match self.coverage {
            Coverage::Level(l) if !(l > 0.0 && l < 1.0) => {
                return Err(err(format!(
                    "confidence `level` = {l} must lie strictly between 0 and 1 (e.g. 0.95)"
                )))
            }
            Coverage::Factor(k) if !(k.is_finite() && k > 0.0) => {
                return Err(err(format!(
                    "coverage factor `k` = {k} must be finite and > 0 (e.g. 2)"
                )))
            }
            _ => {}
        }
        if let Some(y) = self.estimate {
            if !y.is_finite() {
                return Err(err(format!("the measurand `estimate` = {y} is not finite")));
            }
        }
        for (i, x) in self.inputs.iter().enumerate() {
            let who = format!("input '{}'", x.name);
            if self.inputs[..i].iter().any(|y| y.name == x.name) {
                return Err(err(format!(
                    "two inputs are named '{}'; input names must be unique",
                    x.name
                )));
            }
            if !x.u.is_finite() {
                return Err(err(format!(
                    "{who}: standard uncertainty u = {} is not finite",
                    x.u
                )));
            }
            if x.u < 0.0 {
                return Err(err(format!(
                    "{who}: negative standard uncertainty u = {}; an uncertainty is >= 0",
                    x.u
                )));
            }
            if x.c_source == SensitivitySource::Given && !x.c.is_finite() {
                return Err(err(format!(
                    "{who}: sensitivity coefficient c = {} is not finite",
                    x.c
                )));
            }
            check_dof(&who, x.dof)?;
        }
        let index = |name: &str| self.inputs.iter().position(|x| x.name == name);
        let mut pairs: Vec<(usize, usize)> = Vec::new();
        for c in &self.correlations {
            let [a, b] = &c.between;
            let which = format!("correlation between '{a}' and '{b}'");
            let ia = index(a).ok_or_else(|| {
                err(format!(
                    "{which}: there is no input named '{a}'; the inputs are {}",
                    self.names().join(", ")
                ))
            })?;
            let ib = index(b).ok_or_else(|| {
                err(format!(
                    "{which}: there is no input named '{b}'; the inputs are {}",
                    self.names().join(", ")
                ))
            })?;
            if ia == ib {
                return Err(err(format!(
                    "{which}: an input cannot be correlated with itself (r(x, x) = 1 always); \
                     name two different inputs"
                )));
            }
            if !(c.r.is_finite() && (-1.0..=1.0).contains(&c.r)) {
                return Err(err(format!(
                    "{which}: r = {} is outside [-1, 1]; a correlation coefficient lies in [-1, 1]",
                    c.r
                )));
            }
            let key = (ia.min(ib), ia.max(ib));
            if pairs.contains(&key) {
                return Err(err(format!(
                    "{which} is given twice; keep one [[correlation]] per pair"
                )));
            }
            pairs.push(key);
        }
        self.check_positive_semidefinite()
    }

    fn names(&self) -> Vec<&str> {
        self.inputs.iter().map(|x| x.name.as_str()).collect()
    }

    /// The correlation matrix (identity plus the given coefficients).
    fn correlation_matrix(&self) -> Vec<Vec<f64>> {
        let n = self.inputs.len();
        let mut r = vec![vec![0.0; n]; n];
        for (i, row) in r.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        for c in &self.correlations {
            let ia = self.inputs.iter().position(|x| x.name == c.between[0]);
            let ib = self.inputs.iter().position(|x| x.name == c.between[1]);
            if let (Some(a), Some(b)) = (ia, ib) {
                r[a][b] = c.r;
                r[b][a] = c.r;
            }
        }
        r
    }

    /// A correlation matrix must be positive semi-definite (C.3.6, 5.2.2); otherwise some choice of
    /// sensitivities gives a negative variance.
    fn check_positive_semidefinite(&self) -> Result<(), AnalysisError> {
        if self.correlations.is_empty() {
            return Ok(());
        }
        let r = self.correlation_matrix();
        let n = r.len();
        let m = nalgebra::DMatrix::from_fn(n, n, |i, j| r[i][j]);
        let eig = nalgebra::SymmetricEigen::new(m);
        let (imin, &lmin) = eig
            .eigenvalues
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .unwrap_or((0, &1.0));
        if lmin < -1e-10 {
            let v = eig.eigenvectors.column(imin);
            let involved: Vec<&str> = (0..n)
                .filter(|&i| v[i].abs() > 0.2)
                .map(|i| self.inputs[i].name.as_str())
                .collect();
            return Err(err(format!(
                "the correlation coefficients are mutually inconsistent: the correlation matrix is \
                 not positive semi-definite (smallest eigenvalue {lmin:.3}), so u_c^2 could be \
                 negative; check the correlations among {}",
                involved.join(", ")
            )));
        }
        Ok(())
    }

    /// Evaluates the model at the estimates and fills in the sensitivity coefficients of inputs whose
    /// c comes from the model, by central differences with Richardson extrapolation; the step is
    /// max(u_i / 10, 1e-7 |x_i|) (1e-7 when both are zero): the scale over which the model is
    /// linearised, and large enough that rounding in f stays negligible.
    fn apply_model(&mut self) -> Result<(), AnalysisError> {
        let Some(text) = self.model.clone() else {
            return Ok(());
        };
        let names = self.names();
        let expr = Expr::parse(&text, &names)?;
        let mut x = Vec::with_capacity(self.inputs.len());
        for (i, input) in self.inputs.iter().enumerate() {
            let Some(v) = input.estimate else {
                return Err(err(format!(
                    "input '{}' has no `estimate`; the model needs the estimate of every input",
                    input.name
                )));
            };
            if !expr.uses(i) {
                return Err(err(format!(
                    "input '{}' does not appear in the model {text:?}; add it to the model or remove \
                     the input",
                    input.name
                )));
            }
            x.push(v);
        }
        let y = expr.eval(&x)?;
        if self.estimate.is_some() {
            return Err(err(
                "the measurand `estimate` is computed from the `model`; remove `estimate`".into(),
            ));
        }
        self.estimate = Some(y);
        for i in 0..self.inputs.len() {
            let u = self.inputs[i].u;
            let mut h = (0.1 * u).max(1e-7 * x[i].abs());
            if h == 0.0 {
                h = 1e-7;
            }
            self.inputs[i].c = expr.derivative(&x, i, h)?;
            self.inputs[i].c_source = SensitivitySource::Model;
        }
        Ok(())
    }

    /// Evaluates the budget: contributions c_i u_i (5.1.3), u_c by eq. (10) of 5.1.2 or eq. (16) of
    /// 5.2.2 with correlations, nu_eff by eq. (G.2b) of G.4.1, k and U = k u_c (6.2.1). Errors: the
    /// invariants of [`Budget::check`], and a negative u_c^2.
    pub fn evaluate(&self) -> Result<BudgetResult, AnalysisError> {
        self.check()?;
        if let Some(x) = self.inputs.iter().find(|x| !x.c.is_finite()) {
            return Err(err(format!(
                "input '{}': sensitivity coefficient c = {} is not finite",
                x.name, x.c
            )));
        }
        let cu: Vec<f64> = self.inputs.iter().map(|x| x.c * x.u).collect();
        let r = self.correlation_matrix();
        let uncorrelated: f64 = cu.iter().map(|v| v * v).sum();
        let mut correlated = 0.0;
        for i in 0..cu.len() {
            for j in i + 1..cu.len() {
                correlated += 2.0 * r[i][j] * cu[i] * cu[j];
            }
        }
        let mut variance = uncorrelated + correlated;
        if variance < 0.0 {
            if variance > -1e-12 * uncorrelated {
                variance = 0.0; // rounding at a perfectly anti-correlated, cancelling pair
            } else {
                return Err(err(format!(
                    "the combined variance u_c^2 = {variance:.6e} is negative: the covariance is \
                     not positive semi-definite; check the correlation coefficients"
                )));
            }
        }
        let u_c = variance.sqrt();
        let (group_u, group_dof) = self.dof_groups(&cu, &r);
        let nu_eff = welch_satterthwaite(u_c, &group_u, &group_dof);
        let coverage = match self.coverage {
            Coverage::Factor(k) => CoverageResult {
                method: "fixed",
                level: None,
                dof: None,
                k,
            },
            Coverage::Level(level) => {
                let dof = match self.dof_rounding {
                    // the tolerance keeps an integer nu_eff (4 from 3.9999999999) from dropping by one
                    DofRounding::Truncate if nu_eff.is_finite() && nu_eff >= 1.0 => {
                        (nu_eff * (1.0 + 1e-9)).floor()
                    }
                    _ => nu_eff,
                };
                CoverageResult {
                    method: "student_t",
                    level: Some(level),
                    dof: Some(dof),
                    k: t_quantile(0.5 * (1.0 + level), dof)?,
                }
            }
        };
        let inputs = self
            .inputs
            .iter()
            .zip(&cu)
            .map(|(x, &cu)| Contribution {
                name: x.name.clone(),
                description: x.description.clone(),
                unit: x.unit.clone(),
                estimate: x.estimate,
                kind: x.kind,
                distribution: x.distribution,
                u: x.u,
                basis: x.basis.clone(),
                c: x.c,
                c_source: x.c_source,
                contribution: cu,
                dof: x.dof,
                dof_given: x.dof_given,
                share_percent: if uncorrelated > 0.0 {
                    100.0 * cu * cu / uncorrelated
                } else {
                    0.0
                },
            })
            .collect();
        Ok(BudgetResult {
            title: self.title.clone(),
            measurand: self.measurand.clone(),
            unit: self.unit.clone(),
            estimate: self.estimate,
            model: self.model.clone(),
            inputs,
            correlations: self.correlations.clone(),
            uncorrelated_variance: uncorrelated,
            correlation_variance: correlated,
            variance,
            combined_uncertainty: u_c,
            effective_dof: nu_eff,
            dof_rounding: self.dof_rounding,
            dof_assumed_infinite: self
                .inputs
                .iter()
                .filter(|x| !x.dof_given)
                .map(|x| x.name.clone())
                .collect(),
            expanded_uncertainty: coverage.k * u_c,
            coverage,
        })
    }

    /// The components for Welch-Satterthwaite: inputs linked (directly or through others) by non-zero
    /// correlations form one group, whose variance sum_{i,j in g} r_ij c_i u_i c_j u_j enters as one
    /// component with the members' common degrees of freedom, or the smallest of them when they
    /// differ. Returns (sqrt of each group variance, its degrees of freedom); uncorrelated inputs are
    /// groups of one, which gives eq. (G.2b) unchanged.
    fn dof_groups(&self, cu: &[f64], r: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
        let n = cu.len();
        let mut group: Vec<usize> = (0..n).collect();
        fn root(g: &mut [usize], mut i: usize) -> usize {
            while g[i] != i {
                g[i] = g[g[i]];
                i = g[i];
            }
            i
        }
        for (i, row) in r.iter().enumerate() {
            for (j, &rij) in row.iter().enumerate().skip(i + 1) {
                if rij != 0.0 {
                    let (a, b) = (root(&mut group, i), root(&mut group, j));
                    group[a.max(b)] = a.min(b);
                }
            }
        }
        let mut variance = vec![0.0; n];
        let mut dof = vec![f64::NAN; n];
        for i in 0..n {
            let g = root(&mut group, i);
            for j in 0..n {
                if root(&mut group, j) == g {
                    variance[g] += r[i][j] * cu[i] * cu[j];
                }
            }
            let nu = self.inputs[i].dof;
            dof[g] = if dof[g].is_nan() { nu } else { dof[g].min(nu) };
        }
        (0..n)
            .filter(|&i| root(&mut group, i) == i)
            .map(|g| (variance[g].max(0.0).sqrt(), dof[g]))
            .unzip()
    }

    /// The correlation coefficient r between inputs `a` and `b` (all else unchanged) that makes the
    /// combined standard uncertainty equal `target_u_c`: u_c^2 is linear in r, so
    /// r = (target^2 - u_c^2 without this pair's term) / (2 c_a u_a c_b u_b). Used to reconcile a
    /// published u_c with its inputs. Errors when the inputs are unknown, the pair contributes nothing,
    /// or the r needed lies outside [-1, 1].
    pub fn correlation_for(&self, a: &str, b: &str, target_u_c: f64) -> Result<f64, AnalysisError> {
        if !(target_u_c.is_finite() && target_u_c >= 0.0) {
            return Err(err(format!(
                "target u_c = {target_u_c} must be finite and >= 0"
            )));
        }
        let find = |n: &str| {
            self.inputs.iter().position(|x| x.name == n).ok_or_else(|| {
                err(format!(
                    "there is no input named '{n}'; the inputs are {}",
                    self.names().join(", ")
                ))
            })
        };
        let (ia, ib) = (find(a)?, find(b)?);
        if ia == ib {
            return Err(err(format!("name two different inputs, not '{a}' twice")));
        }
        let mut without = self.clone();
        without.correlations.retain(|c| {
            !((c.between[0] == a && c.between[1] == b) || (c.between[0] == b && c.between[1] == a))
        });
        let base = without.evaluate()?.variance;
        let cross =
            2.0 * self.inputs[ia].c * self.inputs[ia].u * self.inputs[ib].c * self.inputs[ib].u;
        if cross == 0.0 {
            return Err(err(format!(
                "'{a}' or '{b}' contributes nothing (c u = 0), so no correlation between them \
                 changes u_c"
            )));
        }
        let r = (target_u_c * target_u_c - base) / cross;
        if !(-1.0..=1.0).contains(&r) {
            return Err(err(format!(
                "u_c = {target_u_c} would need r({a}, {b}) = {r:.4}, outside [-1, 1]; no \
                 correlation of this pair alone reproduces it"
            )));
        }
        Ok(r)
    }
}

/// The Welch-Satterthwaite effective degrees of freedom (JCGM 100:2008 G.4.1, eq. G.2b):
/// nu_eff = u_c^4 / sum_i (c_i u_i)^4 / nu_i, with `contributions` = c_i u_i and `dof` = nu_i.
/// Inputs with infinite nu_i add nothing to the sum; nu_eff is infinite when the sum is zero (every
/// nu_i infinite, or u_c = 0).
pub fn welch_satterthwaite(u_c: f64, contributions: &[f64], dof: &[f64]) -> f64 {
    let den: f64 = contributions
        .iter()
        .zip(dof)
        .filter(|(_, nu)| nu.is_finite())
        .map(|(cu, nu)| cu.powi(4) / nu)
        .sum();
    if den == 0.0 || u_c == 0.0 {
        f64::INFINITY
    } else {
        u_c.powi(4) / den
    }
}

/// Formats a number with `sig` significant digits, in plain notation for moderate magnitudes and in
/// scientific notation otherwise (tables of budgets span many orders of magnitude).
pub fn format_sig(x: f64, sig: usize) -> String {
    if x == 0.0 {
        return "0".into();
    }
    if !x.is_finite() {
        return if x.is_nan() {
            "NaN".into()
        } else if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    let sig = sig.max(1);
    // The exponent after rounding to `sig` digits (0.99996 -> 1.000e0 at 4 digits).
    let sci = format!("{:.*e}", sig - 1, x);
    let exp: i32 = sci
        .rsplit('e')
        .next()
        .and_then(|e| e.parse().ok())
        .unwrap_or(0);
    if exp >= -3 && exp < (sig as i32).max(6) {
        let decimals = (sig as i32 - 1 - exp).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        sci
    }
}

/// "99.00" -> "99", "99.50" -> "99.5".
fn trim_zeros(s: &str) -> String {
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s.to_string()
    }
}

/// An estimate as written when it is short (0.999, 87.96, 50000623), else with 7 significant digits.
fn format_estimate(x: f64) -> String {
    let s = format!("{x}");
    if s.len() <= 10 {
        s
    } else {
        format_sig(x, 7)
    }
}

fn format_dof(nu: f64, given: bool) -> String {
    let s = if nu.is_finite() {
        if nu.fract() == 0.0 {
            format!("{nu:.0}")
        } else {
            format_sig(nu, 3)
        }
    } else {
        "inf".into()
    };
    if given {
        s
    } else {
        format!("{s}*")
    }
}

impl BudgetResult {
    /// The budget as an aligned text table (input, estimate, u, type, distribution, c, c*u, dof,
    /// share %) followed by the u_c, nu_eff, k and U lines, with 4 significant digits.
    /// The budget's rows: a header, then one row per input (estimate, u, type, distribution, c, c u, dof,
    /// share of u_c^2).
    pub fn rows(&self) -> Vec<Vec<String>> {
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        let header = vec![
            "input".to_string(),
            "estimate".into(),
            "u".into(),
            "type".into(),
            "distribution".into(),
            "c".into(),
            format!(
                "c*u{}",
                if unit.is_empty() {
                    String::new()
                } else {
                    format!(" [{}]", self.unit)
                }
            ),
            "dof".into(),
            "share %".into(),
        ];
        let mut rows = vec![header];
        for x in &self.inputs {
            rows.push(vec![
                x.name.clone(),
                x.estimate.map_or("-".into(), format_estimate),
                format_sig(x.u, 4),
                format!("{:?}", x.kind),
                x.distribution.label().into(),
                format_sig(x.c, 4),
                format_sig(x.contribution, 4),
                format_dof(x.dof, x.dof_given),
                if x.share_percent > 0.0 && x.share_percent < 0.01 {
                    format_sig(x.share_percent, 2)
                } else {
                    format!("{:.2}", x.share_percent)
                },
            ]);
        }
        rows
    }

    /// The title and the measurand line above the table.
    pub fn heading(&self) -> String {
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        let mut out = String::new();
        if !self.title.is_empty() {
            out.push_str(&self.title);
            out.push('\n');
        }
        out.push_str(&format!(
            "measurand: {}{}",
            self.measurand,
            if unit.is_empty() {
                String::new()
            } else {
                format!(" [{}]", self.unit)
            }
        ));
        if let Some(y) = self.estimate {
            out.push_str(&format!(", estimate {}{unit}", format_sig(y, 8)));
        }
        if let Some(m) = &self.model {
            out.push_str(&format!(", model {} = {m}", self.measurand));
        }
        out
    }

    /// The lines below the table: correlations, u_c, nu_eff, k, U.
    pub fn footer(&self) -> String {
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        let mut out = String::new();
        for c in &self.correlations {
            out.push_str(&format!(
                "correlation r({}, {}) = {}\n",
                c.between[0], c.between[1], c.r
            ));
        }
        if !self.correlations.is_empty() {
            let unit2 = if unit.is_empty() {
                String::new()
            } else {
                format!("{unit}^2")
            };
            out.push_str(&format!(
                "sum (c u)^2 = {}{unit2}, correlation terms 2 sum r c u c u = {}{unit2} \
                 (JCGM 100:2008 5.2.2)\n",
                format_sig(self.uncorrelated_variance, 4),
                format_sig(self.correlation_variance, 4),
            ));
        }
        out.push_str(&format!(
            "u_c    = {}{unit}   combined standard uncertainty (JCGM 100:2008 {})\n",
            format_sig(self.combined_uncertainty, 4),
            if self.correlations.is_empty() {
                "5.1.2"
            } else {
                "5.2.2"
            }
        ));
        out.push_str(&format!(
            "nu_eff = {}   effective degrees of freedom (Welch-Satterthwaite, G.4.1)\n",
            format_dof(self.effective_dof, true)
        ));
        let k_line = match (self.coverage.level, self.coverage.dof) {
            (Some(level), Some(dof)) => format!(
                "k      = {:.4}   Student t at {} % and {} degrees of freedom{} (G.3.4, G.4.1)\n",
                self.coverage.k,
                trim_zeros(&format_sig(100.0 * level, 4)),
                format_dof(dof, true),
                if self.dof_rounding == DofRounding::Truncate && self.effective_dof.is_finite() {
                    " (nu_eff truncated)"
                } else {
                    ""
                }
            ),
            _ => format!(
                "k      = {}   fixed coverage factor (6.2.1, 6.3.3)\n",
                format_sig(self.coverage.k, 4)
            ),
        };
        out.push_str(&k_line);
        out.push_str(&format!(
            "U      = {}{unit}   expanded uncertainty k u_c (6.2.1)\n",
            format_sig(self.expanded_uncertainty, 4)
        ));
        if !self.dof_assumed_infinite.is_empty() {
            out.push_str(&format!(
                "* degrees of freedom not given; taken as infinite for: {}\n",
                self.dof_assumed_infinite.join(", ")
            ));
        }
        out
    }

    /// The budget as a fixed-width text table (what `fvp gum` prints).
    pub fn to_table(&self) -> String {
        let rows = self.rows();
        let ncol = rows[0].len();
        let widths: Vec<usize> = (0..ncol)
            .map(|j| rows.iter().map(|r| r[j].chars().count()).max().unwrap_or(0))
            .collect();
        let mut out = self.heading();
        out.push_str("\n\n");
        for (i, r) in rows.iter().enumerate() {
            let mut line = String::new();
            for j in 0..ncol {
                let cell = &r[j];
                let pad = widths[j] - cell.chars().count();
                // text columns left-aligned, numbers right-aligned
                if j == 0 || j == 3 || j == 4 {
                    line.push_str(cell);
                    line.push_str(&" ".repeat(pad));
                } else {
                    line.push_str(&" ".repeat(pad));
                    line.push_str(cell);
                }
                if j + 1 < ncol {
                    line.push_str("  ");
                }
            }
            out.push_str(line.trim_end());
            out.push('\n');
            if i == 0 {
                let total: usize = widths.iter().sum::<usize>() + 2 * (ncol - 1);
                out.push_str(&"-".repeat(total));
                out.push('\n');
            }
        }
        out.push('\n');
        out.push_str(&self.footer());
        out
    }

    /// The budget as a Markdown table with the footer lines as a list (for `report.md`).
    pub fn to_markdown(&self) -> String {
        let rows = self.rows();
        let mut out = format!("{}\n\n", self.heading().replace('\n', "  \n"));
        for (i, r) in rows.iter().enumerate() {
            out.push_str(&format!("| {} |\n", r.join(" | ")));
            if i == 0 {
                out.push_str(&format!("|{}\n", "---|".repeat(r.len())));
            }
        }
        out.push('\n');
        for line in self.footer().lines() {
            out.push_str(&format!("- `{}`\n", line.trim()));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn budget(text: &str) -> Result<Budget, AnalysisError> {
        Budget::from_toml_str(text)
    }

    fn msg(text: &str) -> String {
        match budget(text).and_then(|b| b.evaluate()) {
            Ok(_) => panic!("budget accepted:\n{text}"),
            Err(e) => e.to_string(),
        }
    }

    const SIMPLE: &str = r#"
title = "two inputs"
measurand = "L"
unit = "mm"
k = 2

[[input]]
name = "x"
u = 3.0
c = 1.0

[[input]]
name = "y"
u = 2.0
c = -2.0
"#;

    #[test]
    fn uncorrelated_sum_of_squares() {
        let r = budget(SIMPLE).unwrap().evaluate().unwrap();
        assert!((r.combined_uncertainty - 5.0).abs() < 1e-14);
        assert!((r.expanded_uncertainty - 10.0).abs() < 1e-13);
        assert!((r.inputs[0].share_percent - 36.0).abs() < 1e-12);
        assert!((r.inputs[1].contribution + 4.0).abs() < 1e-15);
        assert!(r.effective_dof.is_infinite());
        assert_eq!(r.dof_assumed_infinite, vec!["x", "y"]);
    }

    #[test]
    fn full_correlation_adds_linearly() {
        let text = format!("{SIMPLE}\n[[correlation]]\nbetween = [\"x\", \"y\"]\nr = -1.0\n");
        let r = budget(&text).unwrap().evaluate().unwrap();
        // c u = 3 and -4 with r = -1: u_c = |3 + 4| = 7
        assert!((r.combined_uncertainty - 7.0).abs() < 1e-12);
        assert!((r.correlation_variance - 24.0).abs() < 1e-12);
    }

    #[test]
    fn correlated_inputs_enter_welch_satterthwaite_as_one_group() {
        // x and y correlated (dof 4 each, e.g. from the same 5 readings): group variance
        // 9 + 16 + 2 (0.5)(3)(-4) = 13 with 4 dof; z independent, variance 1, dof 10.
        let text = r#"
[[input]]
name = "x"
u = 3.0
c = 1.0
dof = 4
[[input]]
name = "y"
u = 2.0
c = -2.0
dof = 4
[[input]]
name = "z"
u = 1.0
c = 1.0
dof = 10
[[correlation]]
between = ["y", "x"]
r = 0.5
"#;
        let r = budget(text).unwrap().evaluate().unwrap();
        assert!((r.variance - 14.0).abs() < 1e-12);
        let expect = 14.0f64.powi(2) / (13.0f64.powi(2) / 4.0 + 1.0 / 10.0);
        assert!(
            (r.effective_dof - expect).abs() < 1e-12,
            "{}",
            r.effective_dof
        );
        // different dof in a group: the smallest is used
        let text = text.replacen("dof = 4", "dof = 9", 1);
        let r = budget(&text).unwrap().evaluate().unwrap();
        assert!(
            (r.effective_dof - expect).abs() < 1e-12,
            "{}",
            r.effective_dof
        );
    }

    #[test]
    fn type_a_readings_and_type_b_distributions() {
        let text = r#"
[[input]]
name = "r"
readings = [10.0, 12.0, 11.0, 13.0, 9.0]
c = 1

[[input]]
name = "rect"
distribution = "rectangular"
a = 3.0
c = 1

[[input]]
name = "tri"
distribution = "triangular"
a = 6.0
c = 1

[[input]]
name = "cert"
expanded = 0.5
k = 2
c = 1

[[input]]
name = "cert99"
expanded = 2.5758293035489004
level = 0.99
c = 1
"#;
        let b = budget(text).unwrap();
        let r = &b.inputs[0];
        assert_eq!(r.kind, EvaluationType::A);
        assert_eq!(r.estimate, Some(11.0));
        assert!((r.u - (2.5f64 / 5.0).sqrt()).abs() < 1e-14);
        assert_eq!(r.dof, 4.0);
        assert!((b.inputs[1].u - 3f64.sqrt()).abs() < 1e-14);
        assert_eq!(b.inputs[1].distribution, Distribution::Uniform);
        assert!((b.inputs[2].u - 6.0 / 6f64.sqrt()).abs() < 1e-14);
        assert!((b.inputs[3].u - 0.25).abs() < 1e-15);
        assert!((b.inputs[4].u - 1.0).abs() < 1e-12);
        assert!(b.inputs[1..]
            .iter()
            .all(|x| x.kind == EvaluationType::B && x.dof.is_infinite()));
        // nu_eff = u_c^4 / (u_r^4 / 4) with only the readings finite
        let res = b.evaluate().unwrap();
        let expect = res.combined_uncertainty.powi(4) / (0.5f64.powi(2) / 4.0);
        assert!((res.effective_dof - expect).abs() < 1e-9 * expect);
    }

    #[test]
    fn u_reliability_gives_dof_by_g_4_2() {
        let text = "[[input]]\nname = \"t\"\nu = 1.0\nc = 1\nu_reliability = 0.5\n";
        assert_eq!(budget(text).unwrap().inputs[0].dof, 2.0);
    }

    #[test]
    fn welch_satterthwaite_by_hand() {
        // u_c^2 = 1 + 4, nu = 4 and 8: nu_eff = 25 / (1/4 + 16/8) = 11.111
        let nu = welch_satterthwaite(5f64.sqrt(), &[1.0, 2.0], &[4.0, 8.0]);
        assert!((nu - 25.0 / 2.25).abs() < 1e-12);
        assert!(welch_satterthwaite(1.0, &[1.0], &[f64::INFINITY]).is_infinite());
    }

    #[test]
    fn coverage_from_level_uses_truncated_dof() {
        let text = "level = 0.95\n[[input]]\nname = \"a\"\nu = 1.0\nc = 1\ndof = 10.7\n";
        let r = budget(text).unwrap().evaluate().unwrap();
        assert_eq!(r.coverage.dof, Some(10.0));
        assert!((r.coverage.k - 2.2281388519862742).abs() < 1e-9);
        let text = format!("dof_rounding = \"none\"\n{text}");
        let r = budget(&text).unwrap().evaluate().unwrap();
        assert_eq!(r.coverage.dof, Some(10.7));
        // infinite dof: the normal quantile
        let text = "[[input]]\nname = \"a\"\nu = 1.0\nc = 1\ndof = inf\n";
        let r = budget(text).unwrap().evaluate().unwrap();
        assert!((r.coverage.k - 1.959963984540054).abs() < 1e-12);
        assert!(r.dof_assumed_infinite.is_empty());
    }

    #[test]
    fn model_computes_sensitivities() {
        let text = r#"
measurand = "P"
model = "V^2 / R"
[[input]]
name = "V"
estimate = 10.0
u = 0.1
[[input]]
name = "R"
estimate = 50.0
u = 0.5
"#;
        let b = budget(text).unwrap();
        assert!((b.estimate.unwrap() - 2.0).abs() < 1e-14);
        assert!((b.inputs[0].c - 0.4).abs() < 1e-9, "{}", b.inputs[0].c);
        assert!((b.inputs[1].c + 0.04).abs() < 1e-10, "{}", b.inputs[1].c);
        assert_eq!(b.inputs[0].c_source, SensitivitySource::Model);
    }

    #[test]
    fn correlation_for_reproduces_target() {
        let b = budget(SIMPLE).unwrap();
        let r = b.correlation_for("x", "y", 4.0).unwrap();
        // 25 + 2 r (3)(-4) = 16 -> r = 0.375
        assert!((r - 0.375).abs() < 1e-14);
        let mut b2 = b.clone();
        b2.correlations.push(Correlation {
            between: ["x".into(), "y".into()],
            r,
        });
        assert!((b2.evaluate().unwrap().combined_uncertainty - 4.0).abs() < 1e-12);
        assert!(b
            .correlation_for("x", "y", 100.0)
            .unwrap_err()
            .to_string()
            .contains("outside [-1, 1]"));
        assert!(b.correlation_for("x", "z", 4.0).is_err());
    }

    #[test]
    fn bad_budgets_are_rejected_with_named_problems() {
        let base = "[[input]]\nname = \"rho\"\nc = 1\n";
        let m = msg(&format!("{base}u = -1e-3\n"));
        assert!(
            m.contains("input 'rho'") && m.contains("negative standard uncertainty"),
            "{m}"
        );
        let m = msg(&format!("{base}u = nan\n"));
        assert!(
            m.contains("input 'rho'") && m.contains("not a finite number"),
            "{m}"
        );
        let m = msg(base);
        assert!(m.contains("input 'rho' has no uncertainty"), "{m}");
        let m = msg("[[input]]\nname = \"rho\"\nu = 1\n");
        assert!(
            m.contains("input 'rho' has no sensitivity coefficient `c`"),
            "{m}"
        );
        let m = msg(&format!("{base}u = 1\nsigma = 2\n"));
        assert!(
            m.contains("line 5")
                && m.contains("[[input]] #1 (\"rho\")")
                && m.contains("unknown field `sigma`"),
            "{m}"
        );
        let m = msg(&format!(
            "{base}u = 1\n[[input]]\nname = \"rho\"\nu = 2\nc = 1\n"
        ));
        assert!(m.contains("two inputs are named 'rho'"), "{m}");
        let two = format!("{base}u = 1\n[[input]]\nname = \"T\"\nu = 2\nc = 1\n");
        let m = msg(&format!(
            "{two}[[correlation]]\nbetween = [\"rho\", \"T\"]\nr = 1.5\n"
        ));
        assert!(
            m.contains("'rho' and 'T'") && m.contains("outside [-1, 1]"),
            "{m}"
        );
        let m = msg(&format!(
            "{two}[[correlation]]\nbetween = [\"rho\", \"X\"]\nr = 0.5\n"
        ));
        assert!(m.contains("no input named 'X'"), "{m}");
        let m = msg(&format!(
            "{two}[[correlation]]\nbetween = [\"rho\", \"rho\"]\nr = 0.5\n"
        ));
        assert!(m.contains("correlated with itself"), "{m}");
        let m = msg(&format!(
            "{two}[[correlation]]\nbetween = [\"rho\", \"T\"]\n"
        ));
        assert!(m.contains("no coefficient `r`"), "{m}");
        let m = msg(&format!("{base}a = 1\n"));
        assert!(
            m.contains("needs distribution = \"uniform\" or \"triangular\""),
            "{m}"
        );
        let m = msg(&format!("{base}u = 1\ntype = \"C\"\n"));
        assert!(m.contains("neither \"A\" nor \"B\""), "{m}");
        let m = msg(&format!("{base}u = 1\na = 2\ndistribution = \"uniform\"\n"));
        assert!(m.contains("more than once (u, a)"), "{m}");
        let m = msg(&format!("{base}u = 1\ndof = 0\n"));
        assert!(m.contains("degrees of freedom must be > 0"), "{m}");
        let m = msg(&format!("level = 1.5\n{base}u = 1\n"));
        assert!(m.contains("level") && m.contains("between 0 and 1"), "{m}");
        let m = msg(&format!("level = 0.9\nk = 2\n{base}u = 1\n"));
        assert!(m.contains("not both"), "{m}");
        let m = msg(&format!("{base}u = \"big\"\n"));
        assert!(m.contains("line 4") && m.contains("invalid type"), "{m}");
        let m = msg("title = \"nothing\"\n");
        assert!(m.contains("no inputs"), "{m}");
    }

    #[test]
    fn inconsistent_correlations_are_not_positive_semidefinite() {
        // r(a,b) = r(b,c) = 0.9 but r(a,c) = -0.9 is impossible.
        let mut text = String::new();
        for n in ["a", "b", "c"] {
            text.push_str(&format!("[[input]]\nname = \"{n}\"\nu = 1\nc = 1\n"));
        }
        for (x, y, r) in [("a", "b", 0.9), ("b", "c", 0.9), ("a", "c", -0.9)] {
            text.push_str(&format!(
                "[[correlation]]\nbetween = [\"{x}\", \"{y}\"]\nr = {r}\n"
            ));
        }
        let m = msg(&text);
        assert!(m.contains("not positive semi-definite"), "{m}");
        assert!(m.contains("a, b, c"), "{m}");
    }

    #[test]
    fn format_sig_cases() {
        assert_eq!(format_sig(23.63456, 4), "23.63");
        assert_eq!(format_sig(6.62e-5, 3), "6.62e-5");
        assert_eq!(format_sig(-861.0, 4), "-861.0");
        assert_eq!(format_sig(50_000_623.0, 6), "5.00006e7");
        assert_eq!(format_sig(50_000_838.4, 8), "50000838");
        assert_eq!(format_sig(0.99999998, 4), "1.000");
        assert_eq!(format_sig(-12931.6, 4), "-12932");
        assert_eq!(format_sig(0.0577, 4), "0.05770");
    }
}
