//! What the integration tests share: running the fvp binary.

use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Output};

/// The fvp binary under test.
pub fn fvp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fvp"))
}

/// Runs fvp with `args` and asserts that it succeeds.
pub fn fvp_ok<S: AsRef<OsStr>>(args: &[S]) -> Output {
    let out = fvp().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "fvp {:?} failed: {}",
        args.iter()
            .map(|a| a.as_ref().to_string_lossy().into_owned())
            .collect::<Vec<_>>(),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `fvp STAGE CASE -o OUT` and asserts that it succeeds.
pub fn run_stage(stage: &str, case: &Path, out: &Path) -> Output {
    fvp_ok(&[
        OsStr::new(stage),
        case.as_os_str(),
        OsStr::new("-o"),
        out.as_os_str(),
    ])
}

/// Asserts that `fvp STAGE CASE -o OUT` refuses to replace the existing output and names `--force`.
pub fn assert_refuses_overwrite(stage: &str, case: &Path, out: &Path) {
    let again = fvp()
        .arg(stage)
        .arg(case)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        !again.status.success(),
        "{stage} replaced its output without --force"
    );
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
}

/// Asserts that fvp failed with exit code 1 and one `error:` line holding every word of `words`.
pub fn assert_fails_with(out: &Output, words: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("error:"))
        .unwrap_or_else(|| panic!("no error line: {stderr}"));
    for what in words {
        assert!(line.contains(what), "{what:?} missing from {line:?}");
    }
}

/// Writes case text to `dir/case.toml` and returns its path.
pub fn write_case(dir: &Path, text: &str) -> std::path::PathBuf {
    let p = dir.join("case.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The tank, water and gate of the small 2D dam break the stage tests share: a 0.2 m square column behind
/// a gate at x = 0.2 m in a 0.6 x 0.4 m tank, D = 20 mm (100 fluid particles), negative pressures clipped
/// (docs/method.md §6: in paper mode this coarse surge blows up at the wall impact).
const SMALL_DAM_BREAK: &str = include_str!("../fixtures/small_dam_break_2d.toml");

/// A pressure sensor low on the far wall and a level gauge in the column.
pub const WALL_AND_GAUGE: &str = include_str!("../fixtures/wall_and_gauge_probes.toml");

/// The small dam break named `name`, with the tables a test adds (`[relax]`, `[simulate]`, probes...).
pub fn small_dam_break(name: &str, tables: &str) -> String {
    format!(
        "name = \"{name}\"\n{}{tables}",
        SMALL_DAM_BREAK.trim_start()
    )
}
