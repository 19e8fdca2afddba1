use clap::Args;

#[derive(Args)]
pub struct GumArgs {}

pub fn run(_a: GumArgs) -> anyhow::Result<()> {
    anyhow::bail!("'fvp gum' is not available in this build")
}
