//! `csm single` (in progress).
use clap::Args;

#[derive(Args)]
pub struct SingleArgs {}

pub fn run(_args: SingleArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
