//! `csm configs` and `csm structure` (placeholder until the configurations issue lands).
use clap::Args;

#[derive(Args)]
pub struct ConfigsArgs {}
#[derive(Args)]
pub struct StructureArgs {}

pub fn run_configs(_args: ConfigsArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
pub fn run_structure(_args: StructureArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
