//! `csm`: the one user-facing binary. Each subcommand lives in its own module; `main` only
//! parses arguments and maps errors to exit codes: clap's usage errors (an argument out of
//! range, unparsable, missing) exit 2, every other error prints `error: ...` and exits 1.

mod accuracy_cost;
mod atlas_cmd;
mod atlas_jobs;
mod atlas_validate;
mod bench;
mod bench_planner;
mod cache_cmd;
mod configs_cmd;
mod coverage;
mod embedded;
mod error_model;
mod estimate;
mod figures;
mod fleet_output;
mod hq_output;
mod job_coverage;
mod models;
mod reproduce;
mod service_cmd;
mod single;
mod solve;
mod study;

use clap::{Parser, Subcommand};

/// `csm --version`; a build with the worker's fault hooks says so, so that `csm-lab chaos`
/// can refuse a binary it cannot inject faults into instead of reporting a failed run.
const VERSION: &str = if csm_worker::fault_hooks::ENABLED {
    concat!(env!("CARGO_PKG_VERSION"), " (fault-hooks)")
} else {
    env!("CARGO_PKG_VERSION")
};

#[derive(Parser)]
#[command(
    name = "csm",
    version = VERSION,
    about = "Transport coefficients of core-shell particle suspensions by the force multipole method"
)]
struct Cli {
    /// Directory of the stored two-body tables (default: $CSM_CACHE_DIR, else the platform
    /// cache directory, e.g. ~/.cache/csm).
    #[arg(long, global = true, value_name = "DIR")]
    cache_dir: Option<std::path::PathBuf>,
    /// Colours in the logs: auto (only on a terminal, and not when NO_COLOR is set), always,
    /// never.
    #[arg(long, global = true, value_enum, default_value = "auto")]
    color: service_cmd::Color,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Single-particle scattering coefficients A_l0, A_l1, A_l2, B_l2 and the isolated-particle transport properties.
    Single(single::SingleArgs),
    /// Generate equilibrium hard-sphere configurations in a periodic cube.
    Configs(configs_cmd::ConfigsArgs),
    /// Measure g(r) and S(k) of a set of configuration files.
    Structure(configs_cmd::StructureArgs),
    /// Solve one configuration file by the force multipole method (unbounded or periodic).
    Solve(solve::SolveArgs),
    /// Two-body virial coefficients lambda_t, lambda_r, lambda_K from high-order pair solves.
    Virial(solve::VirialArgs),
    /// Finite-size study: Dt, K, Dr, eta at several N and the fit in N^(-1/3).
    FiniteSize(study::FiniteSizeArgs),
    /// Reproduce (a subset of) the published tables locally: CSV of our values beside the published ones, SVG figures.
    Reproduce(reproduce::ReproduceArgs),
    /// Accuracy against cost of each level of theory (order, two-body, N) at a few state points: CSV and log-log SVG.
    AccuracyCost(accuracy_cost::AccuracyCostArgs),
    /// Coverage of the reported standard errors: the scheme on many independent seeds, chi-squared of their scatter.
    Coverage(coverage::CoverageArgs),
    /// The measured error models the planner reads: `csm error-model finite-size` (a ladder of N), `csm error-model table` (the embedded tables).
    ErrorModel(error_model::ErrorModelArgs),
    /// Closed-form models (hydrodynamic radius, effective hard spheres, Stokes–Einstein) against our precise values: CSV, SVG heat maps, summary.
    Models(models::ModelsArgs),
    /// The atlas of precise values: `csm atlas build` (its nodes, computed by the job service).
    Atlas(atlas_cmd::AtlasArgs),
    /// The atlas's answer at one state point, at once: value, error, nodes, whether a job is needed for --target.
    Estimate(estimate::EstimateArgs),
    /// Job-store maintenance: `csm db backup DEST`.
    Db(service_cmd::DbArgs),
    /// The stored two-body tables: `csm cache list`, `csm cache clear`, `csm cache build --gamma G --y Y`.
    Cache(cache_cmd::CacheArgs),
    /// Benchmarks: print timings (never asserted).
    Bench(bench::BenchArgs),
    /// Server + local workers in one process on an embedded SQLite file: submit, follow, print the results.
    Run(service_cmd::RunArgs),
    /// The job server (HTTP API over a SQLite store).
    Serve(service_cmd::ServeArgs),
    /// A worker: lease configuration batches from a server and solve them.
    Work(service_cmd::WorkArgs),
    /// Submit a job to a server; prints its id.
    Submit(service_cmd::SubmitArgs),
    /// Show a job (or list the latest jobs) of a server.
    Status(service_cmd::StatusArgs),
    /// Wait for a job to finish and print its results.
    Wait(service_cmd::WaitArgs),
}

/// Ends the process quietly when its output pipe is closed (`csm run --json | head`), as Unix
/// tools do: the default action of SIGPIPE, which Rust's runtime ignores (so that `println!`
/// panics instead). Not for the long-running server and worker, whose logs must never end them;
/// sockets are unaffected either way (their writes do not raise SIGPIPE).
fn end_quietly_on_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: resetting a signal's disposition at start-up, before any other thread runs.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() {
    csm_physics::multipole::matrix_pool::retain_freed_memory();
    let cli = Cli::parse();
    if !matches!(cli.command, Command::Serve(_) | Command::Work(_)) {
        end_quietly_on_closed_pipe();
    }
    service_cmd::set_color(cli.color);
    if let Some(dir) = cli.cache_dir {
        csm_compute::pair_cache::set_cache_dir(Some(dir));
    }
    let result = match cli.command {
        Command::Cache(args) => cache_cmd::run(args),
        Command::Single(args) => single::run(args),
        Command::Configs(args) => configs_cmd::run_configs(args),
        Command::Structure(args) => configs_cmd::run_structure(args),
        Command::Solve(args) => solve::run_solve(args),
        Command::Virial(args) => solve::run_virial(args),
        Command::FiniteSize(args) => study::run(args),
        Command::Reproduce(args) => reproduce::run(args),
        Command::AccuracyCost(args) => accuracy_cost::run(args),
        Command::Coverage(args) => coverage::run(args),
        Command::Models(args) => models::run(args),
        Command::ErrorModel(args) => error_model::run(args),
        Command::Atlas(args) => atlas_cmd::run(args),
        Command::Estimate(args) => estimate::run(args),
        Command::Db(args) => service_cmd::run_db(args),
        Command::Bench(args) => bench::run(args),
        Command::Run(args) => service_cmd::run_run(args),
        Command::Serve(args) => service_cmd::run_serve(args),
        Command::Work(args) => service_cmd::run_work(args),
        Command::Submit(args) => service_cmd::run_submit(args),
        Command::Status(args) => service_cmd::run_status(args),
        Command::Wait(args) => service_cmd::run_wait(args),
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
