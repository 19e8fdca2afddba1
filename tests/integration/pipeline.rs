//! `fvp pipeline` end to end on a small 2D dam break: every stage runs in order and writes its files; a
//! second call reuses every stage; changing one table of the case reruns exactly the stages that read
//! it; a failing stage stops the pipeline with its error and keeps the stamps of the stages before it;
//! the report holds the metrics with the case's tolerances and pass or fail.

use super::support::{fvp, run_stage, small_dam_break, write_case, WALL_AND_GAUGE};
use std::path::Path;
use std::sync::LazyLock;

/// The small 2D dam break (100 fluid particles) with a level gauge compared with a synthetic
/// "experiment": the still-water depth, 0.2 m, at all times.
static CASE: LazyLock<String> = LazyLock::new(|| {
    small_dam_break(
        "pipeline_dam_break",
        &format!(
            r#"
[relax]
min_time_s = 0.05
end_time_s = 0.1
kinetic_energy_jpkg = 1.0
pressure_change_rel = 1.0
[simulate]
end_time_s = 0.2
snapshot_interval_s = 0.05
[validation]
experiment = "manifest.toml"
data_dir = "data"
snapshot_times_s = [0.1]
[[validation.metric]]
probe = "gauge"
metric = "rms_error"
max_abs = 0.5
[[validation.metric]]
probe = "gauge"
metric = "rms_error"
max_abs = 1e-9
{WALL_AND_GAUGE}"#
        ),
    )
});

const MANIFEST: &str = r#"
name = "still water"
citation = "the initial depth of the case"
data_folder = "still"
[[series]]
probe = "gauge"
files = ["depth.dat"]
"#;

fn setup(dir: &Path) -> std::path::PathBuf {
    std::fs::write(dir.join("manifest.toml"), MANIFEST).unwrap();
    let data = dir.join("data").join("still");
    std::fs::create_dir_all(&data).unwrap();
    std::fs::write(data.join("depth.dat"), "0.0 0.2\n0.1 0.2\n0.3 0.2\n").unwrap();
    write_case(dir, &CASE)
}

fn pipeline(case: &Path, out: &Path) -> String {
    let o = run_stage("pipeline", case, out);
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The status (`ran` or `reused`) of each stage in pipeline.json.
fn statuses(out: &Path) -> Vec<(String, String)> {
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("pipeline.json")).unwrap()).unwrap();
    r["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["stage"].as_str().unwrap().to_string(),
                s["status"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

fn status_list(out: &Path) -> Vec<String> {
    statuses(out).into_iter().map(|(_, s)| s).collect()
}

#[test]
fn pipeline_runs_every_stage_then_reuses_what_is_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let case = setup(dir.path());
    let out = dir.path().join("run");
    pipeline(&case, &out);
    let stages: Vec<String> = statuses(&out).into_iter().map(|(s, _)| s).collect();
    assert_eq!(stages, ["relax", "simulate", "analyze", "plot", "report"]);
    assert_eq!(status_list(&out), ["ran"; 5]);
    for f in [
        "relax.h5",
        "relax.json",
        "run.h5",
        "simulate.json",
        "analysis.json",
        "plots/index.json",
        "report.md",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // The dam break started from the relaxed layout.
    let sim: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("simulate.json")).unwrap()).unwrap();
    assert!(
        sim["initial_layout"].as_str().unwrap().contains("relax.h5"),
        "{}",
        sim["initial_layout"]
    );
    // The report: the case's two tolerances, one met and one not, and the plots it links exist.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("1 of 2 tolerances met"), "{report}");
    assert!(report.contains("| pass |") && report.contains("| **fail** |"));
    let links: Vec<&str> = report
        .split("](")
        .skip(1)
        .map(|s| &s[..s.find(')').unwrap()])
        .collect();
    assert!(!links.is_empty());
    for l in &links {
        assert!(
            out.join(l).exists(),
            "report links {l}, which does not exist"
        );
    }

    // Nothing changed: every stage is reused and says so; the relax file is the same file.
    let relax_hash = content_hash(&out.join("relax.h5"));
    let said = pipeline(&case, &out);
    assert_eq!(status_list(&out), ["reused"; 5]);
    assert_eq!(said.matches("reused").count(), 5, "{said}");
    assert_eq!(content_hash(&out.join("relax.h5")), relax_hash);

    // A longer dam break: relax is reused, everything after it reruns.
    let longer = CASE.replace("end_time_s = 0.2", "end_time_s = 0.25");
    std::fs::write(&case, longer).unwrap();
    pipeline(&case, &out);
    assert_eq!(
        status_list(&out),
        ["reused", "ran", "ran", "ran", "ran"],
        "after changing simulate.end_time_s"
    );

    // A tolerance only: the plots and the report rerun, the stages before them do not.
    let looser = CASE
        .replace("end_time_s = 0.2", "end_time_s = 0.25")
        .replace("max_abs = 1e-9", "max_abs = 2e-9");
    std::fs::write(&case, looser).unwrap();
    pipeline(&case, &out);
    assert_eq!(
        status_list(&out),
        ["reused", "reused", "reused", "ran", "ran"]
    );

    // A relax file edited behind the pipeline's back is not reused.
    let mut bytes = std::fs::read(out.join("relax.json")).unwrap();
    bytes.extend_from_slice(b" ");
    std::fs::write(out.join("relax.json"), bytes).unwrap();
    pipeline(&case, &out);
    assert_eq!(status_list(&out)[0], "ran");
}

fn content_hash(path: &Path) -> Vec<u8> {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    std::fs::read(path).unwrap().hash(&mut h);
    h.finish().to_le_bytes().to_vec()
}

#[test]
fn a_failing_stage_stops_the_pipeline_with_its_error() {
    let dir = tempfile::tempdir().unwrap();
    let case = setup(dir.path());
    std::fs::remove_file(dir.path().join("manifest.toml")).unwrap();
    let out = dir.path().join("run");
    let o = fvp()
        .arg("pipeline")
        .arg(&case)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("stage analyze") && err.contains("manifest.toml"),
        "{err}"
    );
    // The stages before it completed and are recorded; nothing after it ran.
    assert_eq!(status_list(&out), ["ran", "ran"]);
    assert!(!out.join("report.md").exists());
}

#[test]
fn report_of_an_empty_folder_says_what_to_run() {
    let dir = tempfile::tempdir().unwrap();
    let o = fvp().arg("report").arg(dir.path()).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("fvp pipeline"));
}
