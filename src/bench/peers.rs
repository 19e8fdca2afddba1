//! The peers comparison beside the sweep: fvp against PySPH on the Lobovsky 2D dam break, read from the
//! `peers.json` that `peers/run.py` writes (reports/peers). Its runs go to 1.25 s from a relaxed layout
//! (fvp) or a lattice (PySPH) on one thread each, not 0.7 s from the lattice like the sweep's dam-break
//! points, so they get panels and a table of their own ([`PEER_MEASURES`]) instead of joining the sweep's.

use super::BenchError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The title of the peers panels and of their table.
pub const PEERS_TITLE: &str =
    "Lobovsky 2D to 1.25 s, one thread each: fvp against PySPH (reports/peers)";

/// The sensor estimator whose filtered RMS the pressure panel shows: `sensorN`, the wall sensor (fvp's
/// `wall_surface`; each peer's as its peer.json says), like the sweep's pressure panel.
pub const WALL_SENSORS: &str = "sensorN";

/// peers.json as `peers/run.py` writes it (only what the bench reads; other keys are ignored).
#[derive(Debug, Clone, Deserialize)]
struct PeersFile {
    #[serde(default)]
    stamp: String,
    runs: Vec<PeerRun>,
}

/// One run of the harness: a row of its tables.
#[derive(Debug, Clone, Deserialize)]
struct PeerRun {
    code: String,
    #[serde(default)]
    case: String,
    spacing_m: Option<f64>,
    run: String,
    wall_time_s: Option<f64>,
    relax_s: Option<f64>,
    steps: Option<u64>,
    simulated_to_s: Option<f64>,
    #[serde(default)]
    ended: String,
    #[serde(default)]
    completed: bool,
    #[serde(default)]
    load: String,
    threads: Option<usize>,
    /// The water column's H and rho g H, the units of the panels.
    h_m: f64,
    rho_g_h_pa: f64,
    front_rms_m: Option<f64>,
    #[serde(default)]
    sensors: BTreeMap<String, SensorFigures>,
}

/// One sensor estimator's figures of a run.
#[derive(Debug, Clone, Deserialize)]
struct SensorFigures {
    #[serde(default)]
    read_as: String,
    arrival_error_s: Option<f64>,
    filtered_rms_mean_pa: Option<f64>,
}

/// One run as the peers panels and table show it: errors in units of the water column.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerPoint {
    /// `fvp`, `fvp-paper`, `PySPH EDAC`, ...
    pub code: String,
    pub case: String,
    pub spacing_m: Option<f64>,
    /// The run folder's name (`fvp-1`, `edac-2`: the ABBA repeats).
    pub run: String,
    /// Wall time of the time loop, s (fvp's relaxation not included: `relax_s`).
    pub wall_time_s: Option<f64>,
    pub relax_s: Option<f64>,
    pub steps: Option<u64>,
    pub simulated_to_s: Option<f64>,
    pub ended: String,
    /// Reached the case's end time.
    pub completed: bool,
    pub load: String,
    pub threads: Option<usize>,
    /// RMS front error over the measured front's window, in H.
    pub front_rms_h: Option<f64>,
    /// Filtered pressure RMS error of the wall sensors, mean of sensors 1-4, in rho g H.
    pub pressure_rms_rho_g_h: Option<f64>,
    /// How the wall sensors were read (`wall_surface`, or `fluid_kernel` for a code without wall
    /// pressures).
    pub sensors_read_as: String,
    pub arrival_error_s: Option<f64>,
}

/// The peers file's points, and where they came from.
#[derive(Debug, Clone)]
pub struct Peers {
    /// The file, as the sweep names it (resolved against the sweep file's folder).
    pub path: String,
    /// The harness's stamp: when, where and how the runs were made.
    pub stamp: String,
    pub points: Vec<PeerPoint>,
}

/// One error measure of the peers: a panel.
pub struct PeerMeasure {
    pub title: &'static str,
    pub axis: &'static str,
    pub value: fn(&PeerPoint) -> Option<f64>,
    /// The figure is a sensor estimator's: a run whose `sensorN` is not the wall's surface pressure says so
    /// in its label (PySPH's IISPH has no wall pressures, and reads the fluid's).
    pub sensors: bool,
}

/// The peers panels, in order: the sweep's pressure and front measures in the same units.
pub const PEER_MEASURES: [PeerMeasure; 2] = [
    PeerMeasure {
        title: "Filtered wall pressure, sensors 1-4 (sensorN)",
        axis: "mean RMS pressure error / ρgH",
        value: |p| p.pressure_rms_rho_g_h,
        sensors: true,
    },
    PeerMeasure {
        title: "Surge front against the experiment",
        axis: "RMS front error / H",
        value: |p| p.front_rms_h,
        sensors: false,
    },
];

impl PeerMeasure {
    /// (wall time, error) of a point, when both are there, finite and positive (log axes).
    pub fn of(&self, p: &PeerPoint) -> Option<(f64, f64)> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        let w = p.wall_time_s.filter(|&w| ok(w))?;
        let e = (self.value)(p).filter(|&e| ok(e))?;
        Some((w, e))
    }

    /// A point's label in this panel: its code and D, and how its sensors were read where that is not
    /// the wall's surface pressure.
    pub fn label(&self, p: &PeerPoint) -> String {
        let read = p.sensors_read_as.as_str();
        if self.sensors && !read.is_empty() && read != "wall_surface" {
            format!("{} ({read})", p.label())
        } else {
            p.label()
        }
    }
}

impl Peers {
    /// Reads a peers.json.
    pub fn read(path: &Path) -> Result<Peers, BenchError> {
        let text = super::read_text(path)?;
        Peers::parse(&text, &path.display().to_string())
    }

    /// Parses peers.json text; `origin` names it in messages.
    pub fn parse(text: &str, origin: &str) -> Result<Peers, BenchError> {
        let bad = |message: String| BenchError::Peers {
            path: origin.to_string(),
            message,
        };
        let file: PeersFile = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        let mut points = Vec::with_capacity(file.runs.len());
        for (k, r) in file.runs.into_iter().enumerate() {
            // Without a valid scale every error figure of the run would be meaningless.
            if !(r.h_m.is_finite() && r.h_m > 0.0 && r.rho_g_h_pa.is_finite() && r.rho_g_h_pa > 0.0)
            {
                return Err(bad(format!(
                    "runs[{k}] ({} {}): h_m = {} and rho_g_h_pa = {} must be > 0",
                    r.code, r.run, r.h_m, r.rho_g_h_pa
                )));
            }
            points.push(PeerPoint::of(r));
        }
        Ok(Peers {
            path: origin.to_string(),
            stamp: file.stamp,
            points,
        })
    }

    /// The codes in the order of the legend: fvp's first, then the peers', each once.
    pub fn codes(&self) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        for p in &self.points {
            if !out.contains(&p.code.as_str()) {
                out.push(&p.code);
            }
        }
        out.sort_by_key(|c| !c.starts_with("fvp"));
        out
    }
}

impl PeerPoint {
    fn of(r: PeerRun) -> PeerPoint {
        let wall = r.sensors.get(WALL_SENSORS);
        PeerPoint {
            front_rms_h: r.front_rms_m.map(|v| v / r.h_m),
            pressure_rms_rho_g_h: wall
                .and_then(|s| s.filtered_rms_mean_pa)
                .map(|v| v / r.rho_g_h_pa),
            sensors_read_as: wall.map(|s| s.read_as.clone()).unwrap_or_default(),
            arrival_error_s: wall.and_then(|s| s.arrival_error_s),
            code: r.code,
            case: r.case,
            spacing_m: r.spacing_m,
            run: r.run,
            wall_time_s: r.wall_time_s,
            relax_s: r.relax_s,
            steps: r.steps,
            simulated_to_s: r.simulated_to_s,
            ended: r.ended,
            completed: r.completed,
            load: r.load,
            threads: r.threads,
        }
    }

    /// The point's label in the panels: its code and D in mm.
    pub fn label(&self) -> String {
        match self.spacing_m {
            Some(d) => format!("{} {}", self.code, super::sweep::spacing_mm(d)),
            None => self.code.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two runs as peers/run.py writes them (trimmed): fvp relaxed at D = 20 mm, and EDAC at 10 mm
    /// without its fluid estimator.
    const PEERS: &str = r#"{
  "written_by": "peers/run.py",
  "stamp": "Written by `make peers`, test",
  "runs": [
    {"code": "fvp", "case": "lobovsky_h300_2d_coarse", "spacing_m": 0.02, "run": "fvp-1",
     "wall_time_s": 40.5, "relax_s": 3.2, "steps": 12500, "particles": {"fluid": 450, "wall": 531},
     "simulated_to_s": 1.25, "ended": "completed", "completed": true, "load": "2.24 -> 2.64",
     "threads": 1, "h_m": 0.3, "rho_g_h_pa": 2943.0, "front_rms_m": 0.0214,
     "gauge_rms_m": {"H1": 0.0054, "H2": 0.0039, "H3": 0.0054, "H4": 0.0088},
     "sensors": {
       "sensorN": {"read_as": "wall_surface", "probes": ["sensor1", "sensor2", "sensor3", "sensor4"],
                   "arrival_error_s": -0.0022, "filtered_peak_error_rel": [0.03, 0.07, -0.11, 0.02],
                   "impulse_error_rel": [0.09, 0.17, 0.03, -0.48],
                   "filtered_rms_pa": [549.0, 493.0, 361.0, 488.0], "filtered_rms_mean_pa": 472.75},
       "sensorN_fluid": {"read_as": "fluid_kernel", "filtered_rms_mean_pa": 425.9}}},
    {"code": "PySPH EDAC", "case": "lobovsky_h300_2d", "spacing_m": 0.01, "run": "edac-2",
     "wall_time_s": 416.4, "relax_s": null, "steps": 18663, "simulated_to_s": 1.25,
     "ended": "completed", "completed": true, "load": "2.59 -> 2.38", "threads": 1,
     "h_m": 0.3, "rho_g_h_pa": 2943.0, "front_rms_m": null,
     "sensors": {"sensorN": {"read_as": "wall_surface", "filtered_rms_mean_pa": 760.0}}}
  ]
}"#;

    #[test]
    fn a_peers_file_gives_the_points_of_the_panels() {
        let peers = Peers::parse(PEERS, "peers.json").unwrap();
        assert_eq!(peers.stamp, "Written by `make peers`, test");
        let [fvp, edac] = &peers.points[..] else {
            panic!("two points expected, got {:?}", peers.points);
        };
        assert_eq!((fvp.code.as_str(), fvp.run.as_str()), ("fvp", "fvp-1"));
        assert_eq!(fvp.label(), "fvp 20");
        assert_eq!(edac.label(), "PySPH EDAC 10");
        assert_eq!((fvp.relax_s, edac.relax_s), (Some(3.2), None));
        // The panels' units: the mean wall-sensor RMS in rho g H = 1000 * 9.81 * 0.3 Pa, the front in H.
        let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-12;
        assert!(close(fvp.pressure_rms_rho_g_h, 472.75 / 2943.0));
        assert!(close(fvp.front_rms_h, 0.0214 / 0.3));
        assert!(close(edac.pressure_rms_rho_g_h, 760.0 / 2943.0));
        assert_eq!(fvp.sensors_read_as, "wall_surface");
        assert_eq!(fvp.arrival_error_s, Some(-0.0022));
        let [pressure, front] = &PEER_MEASURES;
        let at = pressure.of(edac).unwrap();
        assert_eq!(at.0, 416.4);
        assert!((at.1 - 760.0 / 2943.0).abs() < 1e-12);
        // No front figure: no point in the front panel.
        assert_eq!(front.of(edac), None);
        assert!(front.of(fvp).is_some());
        assert_eq!(peers.codes(), ["fvp", "PySPH EDAC"]);
        // A code without wall pressures says how its sensors were read.
        let mut iisph = edac.clone();
        iisph.sensors_read_as = "fluid_kernel".into();
        assert_eq!(pressure.label(&iisph), "PySPH EDAC 10 (fluid_kernel)");
        assert_eq!(front.label(&iisph), "PySPH EDAC 10");
        assert_eq!(pressure.label(edac), "PySPH EDAC 10");
    }

    #[test]
    fn a_malformed_peers_file_is_an_error_naming_it() {
        let cut = &PEERS[..PEERS.len() / 2];
        let e = Peers::parse(cut, "reports/peers/peers.json").unwrap_err();
        let text = e.to_string();
        assert!(
            matches!(e, BenchError::Peers { .. }) && text.contains("reports/peers/peers.json"),
            "{text}"
        );
        let no_runs = Peers::parse(r#"{"stamp": "x"}"#, "p.json").unwrap_err();
        assert!(no_runs.to_string().contains("runs"), "{no_runs}");
        let wrong_type = PEERS.replace("\"wall_time_s\": 40.5", "\"wall_time_s\": \"slow\"");
        assert!(Peers::parse(&wrong_type, "p.json").is_err());
        let no_scale = PEERS.replace(
            "\"h_m\": 0.3, \"rho_g_h_pa\": 2943.0, \"front_rms_m\": 0.0214",
            "\"h_m\": 0.0, \"rho_g_h_pa\": 2943.0, \"front_rms_m\": 0.0214",
        );
        let e = Peers::parse(&no_scale, "p.json").unwrap_err().to_string();
        assert!(
            e.contains("runs[0] (fvp fvp-1)") && e.contains("h_m"),
            "{e}"
        );
    }
}
