//! `csm-lab`: the service's test tooling, kept out of the user's `csm` binary. Each run prints
//! a report (`--json` for a machine-readable one) and fails when a check fails:
//!
//! * `loadtest`: a loopback server and many in-process workers solving tiny batches;
//!   throughput, lease latency, exact bookkeeping;
//! * `chaos`: a job run while `csm work` processes and the `csm serve` process are killed
//!   (SIGKILL), against the fault-free run; a poisoned batch;
//! * `fuzz`: requests generated from the server's own OpenAPI document, valid and invalid;
//! * `partition`: a job run while the links between in-process workers and the server are
//!   cut, delayed or half-open (each worker behind its own loopback fault proxy), against the
//!   fault-free run.

mod chaos;
mod fuzz;
mod loadtest;
mod partition;
mod proxy;
mod runs;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "csm-lab",
    version,
    about = "Load, fault-injection and fuzz runs against the csm job service"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Load test: a loopback server and many workers solving tiny batches; throughput, lease latency, exact bookkeeping.
    Loadtest(loadtest::LoadtestArgs),
    /// Fault injection: a job run while workers and the server are killed (SIGKILL), against the fault-free run; a poisoned batch.
    Chaos(chaos::ChaosArgs),
    /// Schema-driven fuzzing of the HTTP API from its OpenAPI document.
    Fuzz(fuzz::FuzzArgs),
    /// Network faults: each worker behind its own fault proxy (cut, delayed, half-open links, the server unreachable), against the fault-free run.
    Partition(partition::PartitionArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Loadtest(args) => loadtest::run(args),
        Command::Chaos(args) => chaos::run(args),
        Command::Fuzz(args) => fuzz::run(args),
        Command::Partition(args) => partition::run(args),
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
