//! The error measures the Pareto fronts are drawn for, and the front itself: the points that no other
//! point beats on both wall time and error.

use super::run::Row;
use super::sweep::Benchmark;

/// One error measure of a benchmark: a panel of pareto.png.
pub struct ErrorMeasure {
    /// Short key (the `pareto` column of the table lists the keys of the fronts a point is on).
    pub key: &'static str,
    pub benchmark: Benchmark,
    pub title: &'static str,
    /// The y axis.
    pub axis: &'static str,
    pub value: fn(&Row) -> Option<f64>,
}

/// The measures, in panel order.
pub const MEASURES: [ErrorMeasure; 4] = [
    ErrorMeasure {
        key: "still",
        benchmark: Benchmark::StillWater,
        title: "Still water: bottom pressure at the end",
        axis: "|p_fit(0) − ρgh| / ρgh",
        value: |r| r.still_water.map(|s| s.rel_error),
    },
    ErrorMeasure {
        key: "front",
        benchmark: Benchmark::DamBreak,
        title: "Dam break: surge front against the experiment",
        axis: "RMS front error / H",
        value: |r| r.dam_break.as_ref().and_then(|d| d.front_rms_h),
    },
    ErrorMeasure {
        key: "pressure",
        benchmark: Benchmark::DamBreak,
        title: "Dam break: filtered wall pressure, sensors 1-4",
        axis: "mean RMS pressure error / ρgH",
        value: |r| r.dam_break.as_ref().and_then(|d| d.pressure_rms_rho_g_h),
    },
    ErrorMeasure {
        key: "arrival",
        benchmark: Benchmark::DamBreak,
        title: "Dam break: first rise at sensor 1",
        axis: "|arrival time error| (s)",
        value: |r| {
            r.dam_break
                .as_ref()
                .and_then(|d| d.arrival_error_s)
                .map(f64::abs)
        },
    },
];

impl ErrorMeasure {
    /// The measure of a row that counts for the front: a point that reached its end, with a finite
    /// error and wall time.
    pub fn of(&self, r: &Row) -> Option<f64> {
        if r.benchmark != self.benchmark
            || !r.status.is_ok()
            || r.wall_time_s.is_nan()
            || r.wall_time_s <= 0.0
        {
            return None;
        }
        (self.value)(r).filter(|v| v.is_finite())
    }
}

/// Indices of the non-dominated points of `(cost, error)` pairs (both to be small), in order of
/// increasing cost. A point is dominated when another is no worse in both and better in one;
/// non-finite pairs take no part. Equal points are all kept.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let ok = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let mut front: Vec<usize> = (0..points.len())
        .filter(|&i| ok(&points[i]))
        .filter(|&i| {
            let (a, b) = points[i];
            !points
                .iter()
                .filter(|q| ok(q))
                .any(|&(x, y)| x <= a && y <= b && (x < a || y < b))
        })
        .collect();
    front.sort_by(|&i, &j| points[i].0.total_cmp(&points[j].0).then(i.cmp(&j)));
    front
}

/// For each measure, the rows on its front, split by dimension (a user picks 2D or 3D first): the
/// row indices of each (measure, dimension) front, cheapest first.
pub fn fronts(rows: &[Row]) -> Vec<(usize, u8, Vec<usize>)> {
    let mut out = Vec::new();
    for (m, measure) in MEASURES.iter().enumerate() {
        for dim in [2u8, 3] {
            let idx: Vec<usize> = (0..rows.len())
                .filter(|&i| rows[i].dimension == dim && measure.of(&rows[i]).is_some())
                .collect();
            if idx.is_empty() {
                continue;
            }
            let pts: Vec<(f64, f64)> = idx
                .iter()
                .map(|&i| {
                    (
                        rows[i].wall_time_s,
                        measure.of(&rows[i]).unwrap_or(f64::NAN),
                    )
                })
                .collect();
            let front = pareto_front(&pts).into_iter().map(|k| idx[k]).collect();
            out.push((m, dim, front));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_front_keeps_exactly_the_non_dominated_points() {
        let pts = [
            (10.0, 0.05),          // 0: on the front
            (1.0, 0.5),            // 1: on the front (cheapest)
            (5.0, 0.5),            // 2: dominated by 1 (same error, dearer)
            (20.0, 0.2),           // 3: dominated by 0
            (100.0, 0.01),         // 4: on the front (most accurate)
            (f64::NAN, 0.001),     // 5: failed, takes no part
            (3.0, 0.1),            // 6: on the front
            (3.0, 0.1),            // 7: equal to 6: kept too
            (50.0, f64::INFINITY), // 8: no error figure
        ];
        assert_eq!(pareto_front(&pts), vec![1, 6, 7, 0, 4]);
        assert!(pareto_front(&[]).is_empty());
        assert_eq!(pareto_front(&[(2.0, 3.0)]), vec![0]);
    }
}
