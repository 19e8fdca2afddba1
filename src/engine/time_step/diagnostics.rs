//! What the projection left (research diagnostics for reports/accuracy, computed when
//! `Simulation::diagnose` is set; docs/method.md §6): the divergence of v* and of v^{n+1} per class of
//! rows and where the step's smallest pressure is.

use super::pressure::{Assembled, Unknowns};
use super::Simulation;
use crate::engine::scene::Particles;

/// The RMS over rows of the divergence per unit volume, D_i(u) / V in 1/s, of the predicted velocity v*
/// and of the corrected v^{n+1}, on the step's pairs and positions, for three classes of rows: fluid with
/// coverage S_i >= 0.95 A (interior), the other fluid rows (free surface), active walls.
#[derive(Debug, Clone, Default)]
pub struct ProjectionDiagnostics {
    pub predicted: [f64; 3],
    pub corrected: [f64; 3],
    pub rows: [usize; 3],
    /// Smallest and largest pressure of the step (before clipping), Pa.
    pub pressure_range: [f64; 2],
    /// Where the smallest pressure is: position, m, and whether the particle is fluid, and its coverage
    /// S_i / A (0 for a wall).
    pub min_at: [f64; 3],
    pub min_is_fluid: bool,
    pub min_coverage: f64,
    /// Every particle's pressure as solved, before clipping (0 where not an unknown), Pa.
    pub signed: Vec<f64>,
}

impl ProjectionDiagnostics {
    /// The pressure's range and its smallest value's place, from the solve's unknowns `x` (before
    /// clipping).
    pub(super) fn note_pressure(
        &mut self,
        x: &[f64],
        unknowns: Unknowns,
        p: &Particles,
        system: &Assembled,
        area: f64,
    ) {
        self.pressure_range = x
            .iter()
            .fold([f64::MAX, f64::MIN], |a, &v| [a[0].min(v), a[1].max(v)]);
        self.signed.clear();
        self.signed.resize(p.len(), 0.0);
        for (u, &xu) in x.iter().enumerate() {
            self.signed[unknowns.particle(u)] = xu;
        }
        if let Some((u, _)) = x.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)) {
            let i = unknowns.particle(u);
            self.min_at = p.pos[i];
            self.min_is_fluid = p.kind[i].is_fluid();
            self.min_coverage = system.coverage[u] / area;
        }
    }
}

impl Simulation {
    /// The divergence of v* and of v^{n+1} on the step's rows ([`ProjectionDiagnostics`]), each row's
    /// walls as its pressure row sees them.
    pub(super) fn diagnose_projection(
        &mut self,
        unknown_rows: &[u32],
        vstar: &[[f64; 3]],
        vel: &[[f64; 3]],
    ) {
        let (before, after) = (
            self.row_inputs(1.0, unknown_rows, vstar),
            self.row_inputs(1.0, unknown_rows, vel),
        );
        let kind = &self.scene.particles.kind;
        let (mut predicted, mut corrected, mut rows) = ([0.0; 3], [0.0; 3], [0usize; 3]);
        for me in 0..unknown_rows.len() {
            let (dp, s) = before.divergence(me);
            let class = if !kind[before.unknowns.particle(me)].is_fluid() {
                2
            } else {
                usize::from(s < 0.95 * self.geometry.area)
            };
            predicted[class] += dp * dp;
            corrected[class] += after.divergence(me).0.powi(2);
            rows[class] += 1;
        }
        for c in 0..3 {
            let n = rows[c].max(1) as f64;
            predicted[c] = (predicted[c] / n).sqrt();
            corrected[c] = (corrected[c] / n).sqrt();
        }
        let d = &mut self.diagnostics;
        (d.predicted, d.corrected, d.rows) = (predicted, corrected, rows);
    }
}
