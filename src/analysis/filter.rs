//! The pressure filter of Hibi et al. (section 4.2): "an average value of 500 steps before and after the
//! pressure value every moment", i.e. a centred moving average over 2h + 1 = 1001 samples.
//!
//! Two window forms:
//! - [`Window::Steps`]`(h)`: the **sample mean** of the 2h + 1 samples i-h ..= i+h (the paper's filter on
//!   a fixed time step).
//! - [`Window::Seconds`]`(h)`: the **time-weighted mean** over [t-h, t+h], i.e. the integral of the
//!   piecewise-linear interpolant of the samples (trapezoid rule) divided by 2h. This is the correct
//!   form with an adaptive time step, where samples are unevenly spaced and a sample mean would weight
//!   densely sampled stretches (small dt, i.e. the violent impact) more than the rest.
//!
//! Ends ([`Edges`]): the output always has the input's length; near the ends, where fewer than h samples
//! (or h seconds) lie on one side, the default [`Edges::Symmetric`] shrinks the window symmetrically
//! to what both sides have, so the window stays centred (no shift of the impact peak in time, a linear
//! trend reproduced exactly up to the ends) at the cost of less smoothing there (the first and last
//! outputs are the raw first and last samples). [`Edges::Truncated`] instead keeps the full half-width
//! on the side that has it and cuts the other (more smoothing, but biased where the signal has a
//! trend).
//!
//! Both forms run in O(n): prefix sums for the steps form; for the seconds form a prefix trapezoid
//! integral and two pointers that only move forward as the window slides.

use super::series::{check_series, RunningIntegral};
use super::AnalysisError;
use serde::Serialize;

/// Half-width of the centred moving-average window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Window {
    /// h samples before and h after (2h + 1 samples; h = 500 in the paper). `Steps(0)` is the
    /// identity (a window of one sample).
    Steps(usize),
    /// h seconds before and after: the time-weighted mean over [t-h, t+h]. h must be finite and > 0.
    Seconds(f64),
}

impl Default for Window {
    /// The paper's filter: 500 steps before and after (section 4.2).
    fn default() -> Self {
        Window::Steps(500)
    }
}

/// How the samples inside the window are averaged (follows from the [`Window`] form; reported so that
/// outputs can state it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Averaging {
    /// Arithmetic mean of the samples in the window (steps form).
    SampleMean,
    /// Integral of the linear interpolant over the window divided by its length (seconds form).
    TimeWeighted,
}

/// What the filter does where the window would reach past the first or last sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Edges {
    /// Shrink the half-width to what is available on *both* sides (window stays centred); at the very
    /// first and last sample the output equals the input.
    #[default]
    Symmetric,
    /// Keep what is available on each side: [max(i-h, 0), min(i+h, n-1)] (or [max(t-h, t_first),
    /// min(t+h, t_last)]); the window is off-centre near the ends.
    Truncated,
}

/// Parameters of the moving-average filter.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Filter {
    /// Window half-width (default: 500 steps, as in the paper).
    pub window: Window,
    /// Treatment of the ends (default: symmetric shrinking).
    pub edges: Edges,
}

/// A filtered series and a record of how it was filtered.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Filtered {
    /// Filtered values, one per input sample.
    pub values: Vec<f64>,
    /// The window used.
    pub window: Window,
    /// Sample mean (steps) or time-weighted mean (seconds).
    pub averaging: Averaging,
    /// End treatment.
    pub edges: Edges,
}

impl Filtered {
    /// One line for reports, e.g. "centred moving average over +-500 steps (1001 samples), sample
    /// mean, window shrunk symmetrically at the ends".
    pub fn describe(&self) -> String {
        let w = match self.window {
            Window::Steps(h) => format!("+-{h} steps ({} samples), sample mean", 2 * h + 1),
            Window::Seconds(h) => {
                format!("+-{h} s, time-weighted (trapezoid) mean of the linear interpolant")
            }
        };
        let e = match self.edges {
            Edges::Symmetric => "window shrunk symmetrically at the ends",
            Edges::Truncated => "window truncated one-sidedly at the ends",
        };
        format!("centred moving average over {w}, {e}")
    }
}

impl Filter {
    /// Filters the series `p` sampled at times `t` (section 4.2 of Hibi et al.). The output has the
    /// same length as the input. Errors: lengths differ, non-finite values, times not strictly
    /// increasing, a seconds window that is not finite and > 0.
    pub fn apply(&self, t: &[f64], p: &[f64]) -> Result<Filtered, AnalysisError> {
        check_series(t, p)?;
        let values = match self.window {
            Window::Steps(h) => steps(p, h, self.edges),
            Window::Seconds(h) => {
                if !(h.is_finite() && h > 0.0) {
                    return Err(AnalysisError::InvalidWindow(format!(
                        "a window of {h} s; give a half-width in seconds that is finite and > 0"
                    )));
                }
                seconds(t, p, h, self.edges)
            }
        };
        Ok(Filtered {
            values,
            window: self.window,
            averaging: match self.window {
                Window::Steps(_) => Averaging::SampleMean,
                Window::Seconds(_) => Averaging::TimeWeighted,
            },
            edges: self.edges,
        })
    }
}

/// The paper's filter (section 4.2) with the default (symmetric) end treatment; see [`Filter::apply`].
pub fn moving_average(t: &[f64], p: &[f64], window: Window) -> Result<Filtered, AnalysisError> {
    Filter {
        window,
        ..Filter::default()
    }
    .apply(t, p)
}

/// Steps form: prefix sums of (p - mean), then each window's mean in O(1).
fn steps(p: &[f64], h: usize, edges: Edges) -> Vec<f64> {
    let n = p.len();
    if n == 0 {
        return Vec::new();
    }
    let offset = p.iter().sum::<f64>() / n as f64;
    // prefix[k] = sum of (p[j] - offset) for j < k
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0);
    let mut acc = 0.0;
    for &v in p {
        acc += v - offset;
        prefix.push(acc);
    }
    (0..n)
        .map(|i| {
            let (lo, hi) = match edges {
                Edges::Symmetric => {
                    let m = h.min(i).min(n - 1 - i);
                    (i - m, i + m)
                }
                Edges::Truncated => (i.saturating_sub(h), (i + h).min(n - 1)),
            };
            if lo == hi {
                return p[i];
            }
            offset + (prefix[hi + 1] - prefix[lo]) / (hi + 1 - lo) as f64
        })
        .collect()
}

/// Seconds form: window [a, b] around each t_i, time-weighted mean from the prefix trapezoid integral;
/// a and b never decrease with i, so the segment pointers only move forward (O(n) in all).
fn seconds(t: &[f64], p: &[f64], h: f64, edges: Edges) -> Vec<f64> {
    let n = t.len();
    if n < 2 {
        return p.to_vec();
    }
    let (first, last) = (t[0], t[n - 1]);
    let integral = RunningIntegral::new(t, p);
    let (mut ka, mut kb) = (0usize, 0usize);
    (0..n)
        .map(|i| {
            let ti = t[i];
            let (a, b) = match edges {
                // a = t - m, b = t + m with m = min(h, t - first, last - t), written as max/min of
                // monotone expressions so that a and b stay monotone in floating point too.
                Edges::Symmetric => (
                    (ti - h).max(first).max(2.0 * ti - last),
                    (ti + h).min(last).min(2.0 * ti - first),
                ),
                Edges::Truncated => ((ti - h).max(first), (ti + h).min(last)),
            };
            let (a, b) = (a.clamp(first, last), b.clamp(first, last));
            if b <= a {
                return p[i];
            }
            ka = integral.locate(a, ka);
            kb = integral.locate(b, kb);
            integral.integral(a, ka, b, kb) / (b - a)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Uneven but smooth sample times on [0, 1]: dt varies by a factor of about 3.
    fn uneven(n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let s = k as f64 / (n - 1) as f64;
                s + 0.08 * (2.0 * PI * 3.0 * s).sin() / (2.0 * PI * 3.0)
            })
            .collect()
    }

    #[test]
    fn steps_reproduce_a_linear_ramp_everywhere_with_symmetric_ends() {
        let t: Vec<f64> = (0..200).map(|k| k as f64 * 1e-4).collect();
        let p: Vec<f64> = t.iter().map(|&x| 3.0 + 2.0e4 * x).collect();
        let f = moving_average(&t, &p, Window::Steps(25)).unwrap();
        assert_eq!(f.values.len(), p.len());
        assert_eq!(f.averaging, Averaging::SampleMean);
        for (a, b) in f.values.iter().zip(&p) {
            assert!((a - b).abs() < 1e-10, "{a} vs {b}");
        }
    }

    #[test]
    fn steps_truncated_ends_are_one_sided_means() {
        let t: Vec<f64> = (0..50).map(|k| k as f64).collect();
        let p = t.clone();
        let f = Filter {
            window: Window::Steps(10),
            edges: Edges::Truncated,
        }
        .apply(&t, &p)
        .unwrap();
        // index 0 averages samples 0..=10 -> 5; index 3 averages 0..=13 -> 6.5; interior exact.
        assert!((f.values[0] - 5.0).abs() < 1e-12);
        assert!((f.values[3] - 6.5).abs() < 1e-12);
        assert!((f.values[49] - 44.0).abs() < 1e-12);
        assert!((f.values[25] - 25.0).abs() < 1e-12);
    }

    #[test]
    fn steps_attenuate_a_sine_by_the_dirichlet_factor() {
        let (dt, period, h) = (1e-3, 0.137, 40usize);
        let n = 2000;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
        let p: Vec<f64> = t.iter().map(|&x| (2.0 * PI * x / period).sin()).collect();
        let f = moving_average(&t, &p, Window::Steps(h)).unwrap();
        let m = (2 * h + 1) as f64;
        let factor = (PI * m * dt / period).sin() / (m * (PI * dt / period).sin());
        for (i, (v, x)) in f.values.iter().zip(&p).enumerate().take(n - h).skip(h) {
            assert!(
                (v - factor * x).abs() < 1e-12,
                "i = {i}: {v} vs {}",
                factor * x
            );
        }
    }

    #[test]
    fn steps_zero_is_identity_and_constant_stays_constant() {
        let t: Vec<f64> = (0..30).map(|k| k as f64).collect();
        let p: Vec<f64> = t.iter().map(|x| x * x).collect();
        assert_eq!(moving_average(&t, &p, Window::Steps(0)).unwrap().values, p);
        let c = vec![101_325.0; 30];
        for edges in [Edges::Symmetric, Edges::Truncated] {
            let f = Filter {
                window: Window::Steps(100),
                edges,
            }
            .apply(&t, &c)
            .unwrap();
            assert!(f.values.iter().all(|v| (v - 101_325.0).abs() < 1e-9));
        }
    }

    #[test]
    fn seconds_form_reproduces_a_ramp_on_uneven_samples() {
        let t = uneven(400);
        let p: Vec<f64> = t.iter().map(|&x| -7.0 + 50.0 * x).collect();
        let f = moving_average(&t, &p, Window::Seconds(0.05)).unwrap();
        assert_eq!(f.averaging, Averaging::TimeWeighted);
        assert_eq!(f.edges, Edges::Symmetric);
        for (a, b) in f.values.iter().zip(&p) {
            assert!((a - b).abs() < 1e-10, "{a} vs {b}");
        }
    }

    #[test]
    fn seconds_form_attenuates_a_sine_by_the_continuous_factor() {
        // The time-weighted mean of sin(w t) over [t-h, t+h] is sin(w t) sin(w h)/(w h); the trapezoid
        // rule on the linear interpolant adds an O(dt^2) error.
        let t = uneven(20_000);
        let (w, h) = (2.0 * PI * 7.0, 0.03);
        let p: Vec<f64> = t.iter().map(|&x| (w * x).sin()).collect();
        let f = moving_average(&t, &p, Window::Seconds(h)).unwrap();
        let factor = (w * h).sin() / (w * h);
        let mut checked = 0;
        for i in 0..t.len() {
            if t[i] - h >= t[0] && t[i] + h <= t[t.len() - 1] {
                assert!(
                    (f.values[i] - factor * p[i]).abs() < 2e-6,
                    "t = {}: {} vs {}",
                    t[i],
                    f.values[i],
                    factor * p[i]
                );
                checked += 1;
            }
        }
        assert!(checked > 18_000);
    }

    #[test]
    fn seconds_form_matches_steps_form_on_even_samples_up_to_end_weights() {
        // On an even grid with h = K dt the time-weighted mean is the trapezoid mean: the sample mean
        // with half weight on the two end samples. Check that relation exactly.
        let dt = 0.01;
        let t: Vec<f64> = (0..300).map(|k| k as f64 * dt).collect();
        let p: Vec<f64> = t.iter().map(|&x| (3.0 * x).cos() + x * x).collect();
        let k = 7;
        let f = moving_average(&t, &p, Window::Seconds(k as f64 * dt)).unwrap();
        for i in k..300 - k {
            let window = &p[i - k..=i + k];
            let s: f64 = window.iter().sum::<f64>() - 0.5 * (window[0] + window[2 * k]);
            let expect = s / (2 * k) as f64;
            assert!((f.values[i] - expect).abs() < 1e-9, "{i}");
        }
    }

    #[test]
    fn seconds_form_ends_constant_and_truncated() {
        let t = uneven(101);
        let c = vec![2.5; 101];
        for edges in [Edges::Symmetric, Edges::Truncated] {
            let f = Filter {
                window: Window::Seconds(0.2),
                edges,
            }
            .apply(&t, &c)
            .unwrap();
            assert_eq!(f.values.len(), 101);
            assert!(
                f.values.iter().all(|v| (v - 2.5).abs() < 1e-12),
                "{edges:?}"
            );
        }
        // Truncated at the start: the window is [t0, t0 + h]; for p = t the mean is t0 + h/2.
        let p = t.clone();
        let f = Filter {
            window: Window::Seconds(0.2),
            edges: Edges::Truncated,
        }
        .apply(&t, &p)
        .unwrap();
        assert!((f.values[0] - 0.1).abs() < 1e-12, "{}", f.values[0]);
        // Symmetric: the first output is the first sample.
        let f = moving_average(&t, &p, Window::Seconds(0.2)).unwrap();
        assert_eq!(f.values[0], p[0]);
    }

    #[test]
    fn invalid_input_is_an_error() {
        let t = [0.0, 1.0, 2.0];
        let p = [1.0, 2.0, 3.0];
        for h in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = moving_average(&t, &p, Window::Seconds(h)).unwrap_err();
            assert!(matches!(e, AnalysisError::InvalidWindow(_)), "{e}");
        }
        assert!(matches!(
            moving_average(&t, &p[..2], Window::Steps(1)),
            Err(AnalysisError::LengthMismatch { .. })
        ));
        assert!(matches!(
            moving_average(&[0.0, 0.0, 1.0], &p, Window::Steps(1)),
            Err(AnalysisError::NonMonotonicTime { index: 1, .. })
        ));
        assert!(matches!(
            moving_average(&t, &[1.0, f64::INFINITY, 0.0], Window::Steps(1)),
            Err(AnalysisError::NonFinite { index: 1, .. })
        ));
        assert!(moving_average(&[], &[], Window::Steps(3))
            .unwrap()
            .values
            .is_empty());
    }

    #[test]
    fn describe_states_the_averaging() {
        let t = [0.0, 1.0];
        let f = moving_average(&t, &[1.0, 2.0], Window::Steps(500)).unwrap();
        assert!(f.describe().contains("(1001 samples), sample mean"));
        let f = moving_average(&t, &[1.0, 2.0], Window::Seconds(0.05)).unwrap();
        assert!(f.describe().contains("time-weighted"));
    }
}
