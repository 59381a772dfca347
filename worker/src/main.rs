//! `csm-worker --server URL --token T [--threads N]`: a worker process (the same as `csm work`).

use clap::Parser;

#[derive(Parser)]
#[command(
    name = "csm-worker",
    version,
    about = "Lease configuration batches from a csm server and solve them"
)]
struct Args {
    /// Server URL (or CSM_SERVER).
    #[arg(long)]
    server: Option<String>,
    /// Worker bearer token (or CSM_WORKER_TOKEN).
    #[arg(long)]
    token: Option<String>,
    /// Batches solved at once, and solver threads (default: the number of cores).
    #[arg(long)]
    threads: Option<usize>,
}

fn main() -> anyhow::Result<()> {
    csm_physics::multipole::matrix_pool::retain_freed_memory();
    // Colours only on a terminal and without NO_COLOR, so that log files stay plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr())
        && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .init();
    let args = Args::parse();
    let server = args
        .server
        .or_else(|| std::env::var("CSM_SERVER").ok())
        .unwrap_or_else(|| "http://127.0.0.1:8080".to_string());
    let token = args
        .token
        .or_else(|| std::env::var("CSM_WORKER_TOKEN").ok());
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global();
    let stop = csm_worker::stop_on_signals()?;
    let options = csm_worker::WorkerOptions::new(&server, token, threads);
    tracing::info!(server = %server, threads, name = %options.name, "worker started");
    let report = csm_worker::run(&options, stop)?;
    tracing::info!(?report, "worker stopped");
    Ok(())
}
