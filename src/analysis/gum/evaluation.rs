//! Evaluation of a budget: sensitivities from the model (5.1.3), the law of propagation of
//! uncertainty (5.1.2, 5.2.2), the effective degrees of freedom (G.4.1) and the coverage factor (6.2.1,
//! G.3.4).

use super::file::err;
use super::{
    Budget, BudgetResult, Contribution, Coverage, CoverageResult, DofRounding, SensitivitySource,
};
use crate::analysis::expr::Expr;
use crate::analysis::stats::t_quantile;
use crate::analysis::AnalysisError;
use crate::disjoint_sets::DisjointSets;

impl Budget {
    /// Evaluates the model at the estimates and fills in the sensitivity coefficients of inputs whose
    /// c comes from the model, by central differences with Richardson extrapolation; the step is
    /// max(u_i / 10, 1e-7 |x_i|) (1e-7 when both are zero): the scale over which the model is
    /// linearised, and large enough that rounding in f stays negligible.
    pub(super) fn apply_model(&mut self) -> Result<(), AnalysisError> {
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
        let mut group = DisjointSets::new(n);
        for (i, row) in r.iter().enumerate() {
            for (j, &rij) in row.iter().enumerate().skip(i + 1) {
                if rij != 0.0 {
                    group.join(i, j);
                }
            }
        }
        let mut variance = vec![0.0; n];
        let mut dof = vec![f64::NAN; n];
        for i in 0..n {
            let g = group.root(i);
            for j in 0..n {
                if group.root(j) == g {
                    variance[g] += r[i][j] * cu[i] * cu[j];
                }
            }
            let nu = self.inputs[i].dof;
            dof[g] = if dof[g].is_nan() { nu } else { dof[g].min(nu) };
        }
        (0..n)
            .filter(|&i| group.root(i) == i)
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
