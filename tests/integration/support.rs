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

/// Writes case text to `dir/case.toml` and returns its path.
pub fn write_case(dir: &Path, text: &str) -> std::path::PathBuf {
    let p = dir.join("case.toml");
    std::fs::write(&p, text).unwrap();
    p
}
