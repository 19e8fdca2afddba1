use clap::Args;

#[derive(Args)]
pub struct CiArgs {}

pub fn run(_a: CiArgs) -> anyhow::Result<()> {
    anyhow::bail!("'fvp ci' is not available in this build")
}
