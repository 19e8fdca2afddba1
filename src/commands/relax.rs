use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct RelaxArgs {
    /// The case file (TOML).
    pub case: PathBuf,
    /// Output folder (default: runs/<case name>/).
    #[arg(short = 'o', long = "out")]
    pub out: Option<PathBuf>,
}

pub fn run(_a: RelaxArgs) -> anyhow::Result<()> {
    anyhow::bail!("relax not built yet")
}
