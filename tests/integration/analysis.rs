//! Measurement statistics end to end: GUM budgets against the published JCGM 100:2008 examples and
//! Table 1 of Hibi et al., the confidence interval of eq. (10), the time average of eq. (11), the
//! pressure filter, and the `fvp gum` / `fvp ci` command lines (including bad input).

use fvp::analysis::gum::{Budget, Correlation, Coverage, EvaluationType, Input};
use fvp::analysis::{moving_average, t_quantile, time_average, Window};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::Duration;

fn experiment(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("experiments")
        .join(name)
}

fn load(name: &str) -> Budget {
    let text = std::fs::read_to_string(experiment(name)).expect("experiment file");
    Budget::from_toml_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn fvp(args: &[&str]) -> Output {
    super::support::fvp().args(args).output().expect("run fvp")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

// ------------------------------------------------------------------------------------------------
// JCGM 100:2008 H.1: end-gauge calibration. Published: u_c = 32 nm, nu_eff = 16, U99 = 93 nm.

fn h1_first_order_inputs() -> Vec<Input> {
    let l_s = 50_000_623.0; // nm
    let (theta, alpha_s) = (-0.1, 11.5e-6);
    let mut d_mean = Input::new("d_mean", 5.8, 1.0).with_dof(24.0);
    d_mean.kind = EvaluationType::A;
    d_mean.estimate = Some(215.0);
    vec![
        Input::new("l_s", 25.0, 1.0).with_dof(18.0),
        d_mean,
        Input::new("d1", 3.9, 1.0).with_dof(5.0),
        Input::new("d2", 6.7, 1.0).with_dof(8.0),
        // rectangular +-1e-6 /degC: u = a/sqrt(3); c = -l_s theta
        Input::new("delta_alpha", 1e-6 / 3f64.sqrt(), -l_s * theta).with_dof(50.0),
        // rectangular +-0.05 degC: u = a/sqrt(3); c = -l_s alpha_s
        Input::new("delta_theta", 0.05 / 3f64.sqrt(), -l_s * alpha_s).with_dof(2.0),
    ]
}

#[test]
fn gum_h1_end_gauge_reproduces_published_uc_nueff_and_u99() {
    let budget = Budget {
        measurand: "l".into(),
        unit: "nm".into(),
        coverage: Coverage::Level(0.99),
        inputs: h1_first_order_inputs(),
        ..Budget::default()
    };
    let r = budget.evaluate().unwrap();
    assert_eq!(
        r.combined_uncertainty.round(),
        32.0,
        "u_c = {}",
        r.combined_uncertainty
    );
    assert_eq!(
        r.effective_dof.floor(),
        16.0,
        "nu_eff = {}",
        r.effective_dof
    );
    assert_eq!(r.coverage.dof, Some(16.0));
    assert_eq!(format!("{:.2}", r.coverage.k), "2.92");
    // The GUM (H.1.6) multiplies the rounded values: U99 = 2.92 x 32 nm = 93 nm; unrounded the product
    // is 92.5 nm, inside the rounding of the published figure.
    assert_eq!((2.92 * r.combined_uncertainty.round()).round(), 93.0);
    assert!(
        (r.expanded_uncertainty - 93.0).abs() < 1.0,
        "U = {}",
        r.expanded_uncertainty
    );
    // the two dominant contributions as printed in the GUM (Table H.1): 25 nm and 16.6 nm
    assert_eq!(format!("{:.1}", r.inputs[5].contribution.abs()), "16.6");
    assert_eq!(format!("{:.1}", r.inputs[4].contribution), "2.9");
}

#[test]
fn gum_h1_budget_file_with_model_matches_the_first_order_terms() {
    let b = load("jcgm_h1_end_gauge.toml");
    let by_name = |n: &str| b.inputs.iter().find(|x| x.name == n).unwrap();
    // sensitivities from the model by finite differences vs the analytic first-order terms
    assert!((by_name("delta_alpha").c - 5.0000623e6).abs() < 1e-6 * 5e6);
    assert!((by_name("delta_theta").c + 50_000_623.0 * 11.5e-6).abs() < 1e-6 * 575.0);
    assert!((by_name("l_s").c - 1.0).abs() < 1e-6);
    assert!(by_name("theta").c.abs() < 1e-9 && by_name("alpha_s").c.abs() < 1e-3);
    assert_eq!(by_name("delta_theta").dof, 2.0); // 50 % reliability (G.4.2)
                                                 // output estimate l = l_s + d = 50.000838 mm (H.1.5)
    assert_eq!(b.estimate.map(f64::round), Some(50_000_838.0));
    let r = b.evaluate().unwrap();
    assert_eq!(r.combined_uncertainty.round(), 32.0);
    assert_eq!(r.coverage.dof, Some(16.0));
    assert_eq!((2.92 * r.combined_uncertainty.round()).round(), 93.0);
    assert!((r.expanded_uncertainty - 93.0).abs() < 1.0);
}

// ------------------------------------------------------------------------------------------------
// JCGM 100:2008 H.2: simultaneous resistance and reactance (correlated inputs).
// Published: R = 127.732(70) ohm, X = 219.85(30) ohm, Z = 254.26(24) ohm.

const H2_V: f64 = 4.999;
const H2_I: f64 = 19.661e-3;
const H2_PHI: f64 = 1.04446;

fn h2_budget(c: [f64; 3]) -> Budget {
    let inputs = vec![
        Input::new("V", 3.2e-3, c[0]).with_dof(4.0),
        Input::new("I", 9.5e-6, c[1]).with_dof(4.0),
        Input::new("phi", 0.75e-3, c[2]).with_dof(4.0),
    ];
    let corr = |a: &str, b: &str, r: f64| Correlation {
        between: [a.into(), b.into()],
        r,
    };
    Budget {
        unit: "ohm".into(),
        inputs,
        correlations: vec![
            corr("V", "I", -0.36),
            corr("V", "phi", 0.86),
            corr("I", "phi", -0.65),
        ],
        ..Budget::default()
    }
}

/// Analytic sensitivities of R = V cos(phi)/I, X = V sin(phi)/I, Z = V/I with respect to (V, I, phi).
fn h2_sensitivities() -> [(f64, [f64; 3]); 3] {
    let (v, i, phi) = (H2_V, H2_I, H2_PHI);
    let r = v * phi.cos() / i;
    let x = v * phi.sin() / i;
    let z = v / i;
    [
        (r, [phi.cos() / i, -r / i, -x]),
        (x, [phi.sin() / i, -x / i, r]),
        (z, [1.0 / i, -z / i, 0.0]),
    ]
}

#[test]
fn gum_h2_correlated_inputs_reproduce_published_uncertainties() {
    let [(r, c_r), (x, c_x), (z, c_z)] = h2_sensitivities();
    assert_eq!(format!("{r:.3}"), "127.732");
    assert_eq!(format!("{x:.2}"), "219.85");
    assert_eq!(format!("{z:.2}"), "254.26");
    let u_r = h2_budget(c_r).evaluate().unwrap();
    let u_x = h2_budget(c_x).evaluate().unwrap();
    let u_z = h2_budget(c_z).evaluate().unwrap();
    assert_eq!(format!("{:.3}", u_r.combined_uncertainty), "0.070");
    assert_eq!(format!("{:.2}", u_x.combined_uncertainty), "0.30");
    assert_eq!(format!("{:.2}", u_z.combined_uncertainty), "0.24");
    // the correlations matter: without them u(R) would be 0.19 ohm
    let mut uncorrelated = h2_budget(c_r);
    uncorrelated.correlations.clear();
    let u0 = uncorrelated.evaluate().unwrap().combined_uncertainty;
    assert!(u0 > 2.0 * u_r.combined_uncertainty, "{u0}");
    // all three from the same five readings: 4 degrees of freedom for the pooled group
    assert_eq!(u_r.effective_dof.round(), 4.0);
}

#[test]
fn gum_h2_budget_files_compute_the_analytic_sensitivities() {
    let files = [
        "jcgm_h2_resistance.toml",
        "jcgm_h2_reactance.toml",
        "jcgm_h2_impedance.toml",
    ];
    for (file, (y, c)) in files.iter().zip(h2_sensitivities()) {
        let b = load(file);
        assert!((b.estimate.unwrap() - y).abs() < 1e-9 * y, "{file}");
        for (input, c) in b.inputs.iter().zip(c) {
            assert!(
                (input.c - c).abs() <= 1e-6 * c.abs().max(1.0),
                "{file}: c({}) = {} vs analytic {c}",
                input.name,
                input.c
            );
        }
        let from_file = b.evaluate().unwrap().combined_uncertainty;
        let analytic = h2_budget(c).evaluate().unwrap().combined_uncertainty;
        assert!(
            (from_file - analytic).abs() < 1e-8,
            "{file}: {from_file} vs {analytic}"
        );
    }
}

// ------------------------------------------------------------------------------------------------
// Table 1 of Hibi et al. Published: u_c = 16.0 Pa, U = 31.9 Pa.

/// Published contributions c_i u_i of Table 1.
fn table1_contributions() -> [f64; 6] {
    [
        871.0 * 6.62e-5,
        9.9 * 0.342,
        -861.0 * 1.53e-2,
        861.0 * 2.16e-2,
        1.0 * 1.62,
        1.0 * 4.98,
    ]
}

#[test]
fn hibi_table1_as_published_combines_to_23_6_pa_not_16_0() {
    let b = load("hibi2021_table1.toml");
    let r = b.evaluate().unwrap();
    let by_hand = table1_contributions()
        .iter()
        .map(|x| x * x)
        .sum::<f64>()
        .sqrt();
    assert!((r.combined_uncertainty - by_hand).abs() < 1e-12);
    assert_eq!(format!("{:.1}", r.combined_uncertainty), "23.6");
    assert!(r.effective_dof.is_infinite());
    assert_eq!(r.dof_assumed_infinite.len(), 6);
    assert_eq!(r.coverage.k, 2.0);
}

#[test]
fn hibi_table1_correlation_of_the_voltages_reconciles_the_published_values() {
    let b = load("hibi2021_table1.toml");
    let r16 = b.correlation_for("V0", "V100", 16.0).unwrap();
    let cu = table1_contributions();
    let rest: f64 = cu.iter().map(|x| x * x).sum();
    let by_hand = (16.0f64.powi(2) - rest) / (2.0 * cu[2] * cu[3]);
    assert!((r16 - by_hand).abs() < 1e-12);
    assert_eq!(format!("{r16:.3}"), "0.617");

    let corr = load("hibi2021_table1_correlated.toml");
    let r = corr.evaluate().unwrap();
    assert_eq!(corr.correlations.len(), 1);
    assert_eq!(format!("{:.1}", r.combined_uncertainty), "16.0");
    assert_eq!(format!("{:.1}", r.expanded_uncertainty), "31.9");
    // the published inputs are unchanged in the correlated file
    let plain = load("hibi2021_table1.toml");
    assert_eq!(plain.inputs, corr.inputs);
}

// ------------------------------------------------------------------------------------------------
// Student t quantiles at huge and infinite degrees of freedom (statrs' inverse_cdf would hang).

#[test]
fn t_quantile_returns_promptly_for_huge_and_infinite_dof() {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let v: Vec<f64> = [1e4, 1e5, 1e6, 1e8, 1e12, f64::INFINITY]
            .iter()
            .map(|&nu| t_quantile(0.975, nu).unwrap())
            .collect();
        let _ = tx.send(v);
    });
    let v = rx
        .recv_timeout(Duration::from_secs(20))
        .expect("t_quantile did not return within 20 s");
    let z: f64 = 1.959963984540054;
    // large-dof behaviour t = z + (z^3 + z)/(4 nu) + (5 z^5 + 16 z^3 + 3 z)/(96 nu^2) + O(1/nu^3),
    // the O(1/nu^3) coefficient being about 2.6 at this z
    for (t, nu) in v.iter().zip([1e4, 1e5, 1e6, 1e8, 1e12]) {
        let second_order = z
            + (z.powi(3) + z) / (4.0 * nu)
            + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * nu * nu);
        assert!(
            (t - second_order).abs() < 10.0 / nu.powi(3) + 1e-15,
            "dof {nu}: {t}"
        );
    }
    assert!((v[5] - z).abs() < 1e-15, "{}", v[5]);
}

// ------------------------------------------------------------------------------------------------
// Filter (section 4.2) and eq. (11) through the public API.

#[test]
fn paper_filter_500_steps_attenuates_a_sine_by_the_dirichlet_factor() {
    let (dt, period) = (1e-4, 0.25);
    let n = 6000;
    let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let p: Vec<f64> = t
        .iter()
        .map(|&x| 1000.0 + 200.0 * (2.0 * PI * x / period).sin())
        .collect();
    let f = moving_average(&t, &p, Window::default()).unwrap();
    assert_eq!(f.values.len(), n);
    let m = 1001.0;
    let factor = (PI * m * dt / period).sin() / (m * (PI * dt / period).sin());
    for (i, (v, x)) in f.values.iter().zip(&p).enumerate().take(n - 500).skip(500) {
        let expect = 1000.0 + factor * (x - 1000.0);
        assert!((v - expect).abs() < 1e-8, "i = {i}");
    }
    // ends: the window shrinks symmetrically; the first and last samples are unchanged
    assert_eq!(f.values[0], p[0]);
    assert_eq!(f.values[n - 1], p[n - 1]);
}

#[test]
fn seconds_filter_on_adaptive_steps_matches_the_continuous_average() {
    // dt shrinking tenfold around an "impact" at t = 0.5, as an adaptive time step would
    let mut t = vec![0.0f64];
    while *t.last().unwrap() < 1.0 {
        let x = *t.last().unwrap();
        let dt = 1e-4 * (1.0 - 0.9 * (-((x - 0.5) / 0.05).powi(2)).exp());
        t.push(x + dt);
    }
    let (w, h) = (2.0 * PI * 4.0, 0.05);
    let p: Vec<f64> = t.iter().map(|&x| (w * x).cos()).collect();
    let f = moving_average(&t, &p, Window::Seconds(h)).unwrap();
    let factor = (w * h).sin() / (w * h);
    let last = *t.last().unwrap();
    for (i, &ti) in t.iter().enumerate() {
        if ti - h >= 0.0 && ti + h <= last {
            assert!((f.values[i] - factor * p[i]).abs() < 2e-6, "t = {ti}");
        }
    }
    // the sample mean over the same number of samples would be biased where dt is small: check that
    // the seconds form differs from a steps form there (it is not just a sample mean)
    let g = moving_average(&t, &p, Window::Steps(500)).unwrap();
    let i = t.iter().position(|&x| x >= 0.5).unwrap();
    assert!((f.values[i] - g.values[i]).abs() > 1e-3);
}

#[test]
fn eq_11_time_average_over_two_seconds() {
    // (1/2) int_0^2 (1 + t^2) dt = 7/3, uneven samples, trapezoid error <= max(dt)^2 f''/12
    let n = 3001;
    let t: Vec<f64> = (0..n)
        .map(|k| {
            let s = k as f64 / (n - 1) as f64;
            2.0 * s.powf(1.5)
        })
        .collect();
    let p: Vec<f64> = t.iter().map(|x| 1.0 + x * x).collect();
    let avg = time_average(&t, &p, 0.0, 2.0).unwrap();
    let max_dt = t.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(
        (avg - 7.0 / 3.0).abs() <= max_dt * max_dt * 2.0 / 12.0,
        "{avg}"
    );
    assert!(avg >= 7.0 / 3.0); // the trapezoid rule overestimates a convex function
    assert!(time_average(&t, &p, 0.0, 2.5).is_err());
}

// ------------------------------------------------------------------------------------------------
// Command line: fvp gum

#[test]
fn cli_gum_prints_the_table_1_budget() {
    let path = experiment("hibi2021_table1.toml");
    let o = fvp(&["gum", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    let header = out
        .lines()
        .find(|l| l.starts_with("input"))
        .expect("table header");
    for col in [
        "estimate",
        "u",
        "type",
        "distribution",
        "c",
        "c*u",
        "dof",
        "share %",
    ] {
        assert!(header.contains(col), "{header}");
    }
    let v0 = out.lines().find(|l| l.starts_with("V0 ")).expect("V0 row");
    assert!(v0.contains("-13.17") && v0.contains("normal"), "{v0}");
    assert!(out.contains("u_c    = 23.63 Pa"), "{out}");
    assert!(out.contains("U      = 47.26 Pa"), "{out}");
    assert!(out.contains("nu_eff = inf"), "{out}");

    let path = experiment("hibi2021_table1_correlated.toml");
    let o = fvp(&["gum", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("u_c    = 15.95 Pa"), "{out}");
    assert!(out.contains("U      = 31.91 Pa"), "{out}");
}

#[test]
fn cli_gum_json_and_overrides() {
    let path = experiment("jcgm_h1_end_gauge.toml");
    let o = fvp(&["gum", path.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    assert_eq!(v["combined_uncertainty"].as_f64().unwrap().round(), 32.0);
    assert_eq!(v["coverage"]["dof"].as_f64(), Some(16.0));
    assert!((v["expanded_uncertainty"].as_f64().unwrap() - 93.0).abs() < 1.0);
    assert_eq!(
        format!("{:.2}", v["coverage"]["k"].as_f64().unwrap()),
        "2.92"
    );
    assert_eq!(v["inputs"].as_array().unwrap().len(), 8);
    assert_eq!(v["inputs"][5]["dof"], "inf"); // theta: not given

    // --level overrides the file's k; infinite nu_eff gives the normal quantile
    let path = experiment("hibi2021_table1.toml");
    let o = fvp(&["gum", path.to_str().unwrap(), "--json", "--level", "0.95"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["effective_dof"], "inf");
    assert!((v["coverage"]["k"].as_f64().unwrap() - 1.959963984540054).abs() < 1e-12);

    // --solve-r reports the reconciling correlation
    let o = fvp(&[
        "gum",
        path.to_str().unwrap(),
        "--solve-r",
        "V0,V100",
        "--target-uc",
        "16.0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("r(V0, V100) = 0.6170 would give u_c = 16 Pa"));
}

/// Writes `text` to a budget file, runs `fvp gum` on it and returns (stderr, exit success).
fn gum_on(text: &str) -> (String, bool) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("budget.toml");
    std::fs::write(&path, text).unwrap();
    let o = fvp(&["gum", path.to_str().unwrap()]);
    let err = stderr(&o);
    if !o.status.success() {
        assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
        assert!(err.contains("budget.toml"), "does not name the file: {err}");
    }
    (err, o.status.success())
}

#[test]
fn cli_gum_rejects_bad_budget_files_with_one_line_messages() {
    let two = "[[input]]\nname = \"V0\"\nu = 0.015\nc = -861\n\n[[input]]\nname = \"V100\"\nu = 0.02\nc = 861\n";
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            "[[input]]\nname = \"rho\"\nu = -6.62e-5\nc = 871\n".into(),
            vec!["input 'rho'", "negative standard uncertainty"],
        ),
        (
            format!("{two}\n[[correlation]]\nbetween = [\"V0\", \"V100\"]\nr = 1.2\n"),
            vec!["'V0' and 'V100'", "r = 1.2 is outside [-1, 1]"],
        ),
        (
            "[[input]]\nname = \"V_p\"\ndistribution = \"uniform\"\nc = 1.0\n".into(),
            vec!["input 'V_p' has no uncertainty", "give `u`"],
        ),
        (
            "[[input]]\nname = \"V_p\"\nu = 1.62\n".into(),
            vec!["input 'V_p' has no sensitivity coefficient `c`"],
        ),
        (
            "[[input]]\nname = \"a\"\nu = 0.342\nc = 9.9\nstd_uncertainty = 0.3\n".into(),
            vec![
                "line 5",
                "[[input]] #1 (\"a\")",
                "unknown field `std_uncertainty`",
            ],
        ),
        (
            format!("{two}\n[[correlation]]\nbetween = [\"V0\", \"V200\"]\nr = 0.5\n"),
            vec!["no input named 'V200'"],
        ),
        (
            "[[input]]\nname = \"x\"\nu = \"small\"\nc = 1\n".into(),
            vec!["line 3", "invalid type"],
        ),
    ];
    for (text, needles) in cases {
        let (err, ok) = gum_on(&text);
        assert!(!ok, "accepted:\n{text}");
        for n in needles {
            assert!(err.contains(n), "message lacks {n:?}: {err}");
        }
    }
    let o = fvp(&["gum", "/nonexistent/budget.toml"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("cannot read budget file /nonexistent/budget.toml"));
}

// ------------------------------------------------------------------------------------------------
// Command line: fvp ci

#[test]
fn cli_ci_on_values_by_eq_10() {
    let o = fvp(&["ci", "--json", "1.0", "2.0", "3.0", "4.0", "5.0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let ci = &v["interval"];
    assert_eq!(ci["n"], 5);
    assert!((ci["mean"].as_f64().unwrap() - 3.0).abs() < 1e-14);
    let hw = 2.7764451051977935 * 2.5f64.sqrt() / 5f64.sqrt();
    assert!((ci["half_width"].as_f64().unwrap() - hw).abs() < 1e-9);
    assert!((ci["lower"].as_f64().unwrap() - (3.0 - hw)).abs() < 1e-9);

    let o = fvp(&["ci", "--level", "0.99", "-1.5", "-2.5", "-2.0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("N          = 3"), "{out}");
    assert!(out.contains("t          = 9.924843"), "{out}"); // t_2(0.995)
    assert!(out.contains("mean       = -2"), "{out}");
}

#[test]
fn cli_ci_on_trial_series_reduced_by_eq_11_and_by_peak() {
    let dir = tempfile::tempdir().unwrap();
    let offsets = [100.0, 104.0, 98.0, 102.0];
    let mut paths = Vec::new();
    for (k, a) in offsets.iter().enumerate() {
        // p = a + 50 sin(2 pi t / 2) sampled unevenly on [0, 2.2]; its eq. (11) mean over [0, 2] is a
        let mut text = String::from("# trial\nt,p\n");
        let n = 4000;
        for j in 0..=n {
            let s = j as f64 / n as f64;
            let t = 2.2 * s * s;
            let p = a + 50.0 * (PI * t).sin();
            text.push_str(&format!("{t},{p}\n"));
        }
        let path = dir.path().join(format!("trial{k}.csv"));
        std::fs::write(&path, text).unwrap();
        paths.push(path.to_str().unwrap().to_string());
    }
    let mut args = vec!["ci", "--json", "--t0", "0", "--t1", "2", "--series"];
    args.extend(paths.iter().map(String::as_str));
    let o = fvp(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let trials = v["trials"].as_array().unwrap();
    for (t, a) in trials.iter().zip(offsets) {
        assert!((t["value"].as_f64().unwrap() - a).abs() < 1e-3, "{t}");
    }
    let mean = offsets.iter().sum::<f64>() / 4.0;
    assert!((v["interval"]["mean"].as_f64().unwrap() - mean).abs() < 1e-3);

    let mut args = vec!["ci", "--json", "--reduce", "peak", "--series"];
    args.extend(paths.iter().map(String::as_str));
    let o = fvp(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for (t, a) in v["trials"].as_array().unwrap().iter().zip(offsets) {
        assert!(
            (t["value"].as_f64().unwrap() - (a + 50.0)).abs() < 1e-4,
            "{t}"
        );
        assert!((t["time_s"].as_f64().unwrap() - 0.5).abs() < 2e-3, "{t}");
    }
}

#[test]
fn cli_ci_rejects_bad_input() {
    let o = fvp(&["ci", "3.0"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("at least 2 trial values"),
        "{}",
        stderr(&o)
    );

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("values.txt");
    std::fs::write(&path, "1.0\n2.0\nabc\n").unwrap();
    let o = fvp(&["ci", "--file", path.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("values.txt") && err.contains("line 3"),
        "{err}"
    );

    let o = fvp(&["ci", "--level", "1.5", "1", "2"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("confidence level must lie strictly between 0 and 1"));
}
