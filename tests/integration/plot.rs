//! The plot stage end to end on a tiny 2D dam break with its relaxation and a self-made experiment (two
//! trials and a percentile band): every file index.json lists is a readable, non-blank PNG of the
//! expected size, the set of plots matches what the folder holds, a relax-only folder gets the still-water
//! plots only, and folders without archives or with missing experiment data are refused with a message
//! that says what to do.

use super::support::{fvp, fvp_ok, run_stage, small_dam_break, write_case, WALL_AND_GAUGE};
use fvp::plot::PlotFile;
use std::collections::BTreeSet;
use std::ffi::OsStr;
use std::path::Path;
use std::sync::LazyLock;

static CASE: LazyLock<String> = LazyLock::new(|| {
    small_dam_break(
        "tiny_plot",
        &format!(
            r#"
[relax]
min_time_s = 0.02
end_time_s = 0.05
kinetic_energy_jpkg = 1.0
pressure_change_rel = 1.0
[simulate]
end_time_s = 0.3
snapshot_interval_s = 0.05
[validation]
snapshot_times_s = [0.1, 0.25, 0.26]
{WALL_AND_GAUGE}[[probe]]
kind = "front"
name = "front"
"#
        ),
    )
});

const MANIFEST: &str = r#"
name = "self"
citation = "the run itself"
data_folder = "exp"
time_scale_s = 0.001
[[series]]
probe = "wall_low"
files = ["p_a.dat", "p_b.dat"]
band_file = "p_band.csv"
value_scale = 1000.0
[[series]]
probe = "gauge"
files = ["h_a.dat", "h_b.dat"]
value_scale = 1.0
[[series]]
probe = "front"
files = ["x.dat"]
value_scale = 1.0
"#;

fn arg(s: &str) -> &OsStr {
    OsStr::new(s)
}

/// The rows of probes.csv: time, wall_low (Pa), gauge (m), front (m).
fn probe_rows(dir: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(dir.join("probes.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Experiment files made from the run itself: trials scaled by 1 and 1.1 (times in ms, pressure in
/// kPa), a band of 0.8 / 1 / 1.2 times the pressure, every 50th sample of the front.
fn write_experiment(rows: &[Vec<f64>], data: &Path) {
    std::fs::create_dir_all(data).unwrap();
    let series = |col: usize, f: f64, scale: f64, step: usize| -> String {
        rows.iter()
            .step_by(step)
            .map(|r| format!("{} {}\n", r[0] * 1e3, r[col] * f / scale))
            .collect()
    };
    for (name, col, f, scale, step) in [
        ("p_a.dat", 1, 1.0, 1e3, 1),
        ("p_b.dat", 1, 1.1, 1e3, 1),
        ("h_a.dat", 2, 1.0, 1.0, 10),
        ("h_b.dat", 2, 0.95, 1.0, 10),
        ("x.dat", 3, 1.0, 1.0, 50),
    ] {
        std::fs::write(
            data.join(name),
            format!("# t, value\n{}", series(col, f, scale, step)),
        )
        .unwrap();
    }
    let band: String = rows
        .iter()
        .map(|r| {
            let p = r[1] / 1e3;
            format!("{} {} {} {}\n", r[0] * 1e3, 0.8 * p, p, 1.2 * p)
        })
        .collect();
    std::fs::write(
        data.join("p_band.csv"),
        format!("# t, lower, median, upper\n{band}"),
    )
    .unwrap();
}

/// Asserts that `path` is a PNG of `width` x a height in `heights`, with a drawing on it: some pixels
/// off the white background and several colours.
fn assert_drawn_png(path: &Path, width: u32, heights: std::ops::RangeInclusive<u32>) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{} is not a readable PNG: {e}", path.display()))
        .to_rgb8();
    assert_eq!(img.width(), width, "{}", path.display());
    assert!(
        heights.contains(&img.height()),
        "{} is {} pixels high, expected {heights:?}",
        path.display(),
        img.height()
    );
    let total = (img.width() * img.height()) as f64;
    let drawn = img.pixels().filter(|p| p.0 != [255, 255, 255]).count() as f64;
    assert!(
        drawn / total > 0.03,
        "{} is almost blank ({:.2} % drawn)",
        path.display(),
        100.0 * drawn / total
    );
    let colours: BTreeSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    assert!(
        colours.len() >= 8,
        "{} has {} colours",
        path.display(),
        colours.len()
    );
}

/// Runs `fvp plot dir` and checks every file of its index; returns the file names.
fn plot_and_check(dir: &Path) -> BTreeSet<String> {
    let out = fvp_ok(&[arg("plot"), dir.as_os_str()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let index: Vec<PlotFile> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plots/index.json")).unwrap())
            .unwrap();
    assert!(
        stdout.contains(&format!("{} PNG file(s)", index.len())),
        "{stdout}"
    );
    for f in &index {
        assert!(!f.title.is_empty() && !f.caption.is_empty(), "{f:?}");
        let heights = if f.group == "snapshots" || f.file.ends_with("still_water_snapshot.png") {
            400..=800
        } else {
            800..=800
        };
        assert_drawn_png(&dir.join(&f.file), 1200, heights);
    }
    index
        .iter()
        .map(|f| f.file.trim_start_matches("plots/").to_string())
        .collect()
}

fn names(list: &[&str]) -> BTreeSet<String> {
    list.iter().map(|s| s.to_string()).collect()
}

#[test]
fn plot_draws_every_figure_the_folder_supports() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), &CASE);
    let run = dir.path().join("run");
    for stage in ["relax", "simulate"] {
        run_stage(stage, &case, &run);
    }
    let data = dir.path().join("data");
    write_experiment(&probe_rows(&run), &data.join("exp"));
    let manifest = dir.path().join("m.toml");
    std::fs::write(&manifest, MANIFEST).unwrap();
    fvp_ok(&[
        arg("analyze"),
        run.as_os_str(),
        arg("--experiment"),
        manifest.as_os_str(),
        arg("--data-dir"),
        data.as_os_str(),
    ]);

    let still_water = [
        "still_water_bottom_pressure.png",
        "still_water_hydrostatic.png",
        "still_water_snapshot.png",
        "still_water_diagnostics.png",
    ];
    let mut expected = names(&still_water);
    // One pressure plot per pressure sensor; the case's snapshot times 0.25 and 0.26 s share a snapshot.
    expected.extend(names(&[
        "pressure_wall_low.png",
        "levels.png",
        "front.png",
        "confidence_intervals.png",
        "snapshot_t0.100.png",
        "snapshot_t0.250.png",
        "diagnostics.png",
    ]));
    assert_eq!(plot_and_check(&run), expected);
    // The index is in reading order: still water first, the dam break's diagnostics after its snapshots.
    let index: Vec<PlotFile> =
        serde_json::from_str(&std::fs::read_to_string(run.join("plots/index.json")).unwrap())
            .unwrap();
    assert_eq!(index[0].file, "plots/still_water_bottom_pressure.png");
    let pos = |name: &str| index.iter().position(|f| f.file.ends_with(name)).unwrap();
    assert!(pos("pressure_wall_low.png") < pos("snapshot_t0.100.png"));
    assert!(pos("snapshot_t0.250.png") < pos("/diagnostics.png"));
    let clipped = &index[pos("pressure_wall_low.png")];
    assert_eq!(clipped.group, "pressure");
    assert!(clipped.caption.contains("self"), "{}", clipped.caption);

    // A folder with the relaxation only gets the still-water plots.
    let relaxed = dir.path().join("relaxed");
    std::fs::create_dir_all(&relaxed).unwrap();
    for f in ["relax.h5", "relax.json"] {
        std::fs::copy(run.join(f), relaxed.join(f)).unwrap();
    }
    // A plot an earlier index listed that is not drawn again is removed; other files are left alone.
    std::fs::create_dir_all(relaxed.join("plots")).unwrap();
    let stale = relaxed.join("plots/snapshot_t0.100.png");
    let mine = relaxed.join("plots/mine.png");
    for f in [&stale, &mine] {
        std::fs::copy(run.join("plots/snapshot_t0.100.png"), f).unwrap();
    }
    let old: Vec<&PlotFile> = index.iter().filter(|f| f.group == "snapshots").collect();
    std::fs::write(
        relaxed.join("plots/index.json"),
        serde_json::to_string(&old).unwrap(),
    )
    .unwrap();
    assert_eq!(plot_and_check(&relaxed), names(&still_water));
    assert!(!stale.exists() && mine.exists());

    // Experiment data that cannot be read is an error that names the remedy.
    let res = fvp()
        .arg("plot")
        .arg(&run)
        .arg("--data-dir")
        .arg(dir.path().join("nowhere"))
        .output()
        .unwrap();
    assert!(!res.status.success());
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(
        err.contains("experiment data") && err.contains("--data-dir"),
        "{err}"
    );
}

#[test]
fn plot_of_a_folder_without_archives_names_the_command_to_run() {
    let dir = tempfile::tempdir().unwrap();
    let res = fvp().arg("plot").arg(dir.path()).output().unwrap();
    assert!(!res.status.success());
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(
        err.contains("fvp simulate") && err.contains("fvp relax"),
        "{err}"
    );
    assert!(!dir.path().join("plots").exists(), "nothing is written");
}
