//! `csm-lab fuzz`: a schema-driven fuzzer of the HTTP API, the in-Rust counterpart of
//! `scripts/fuzz.sh` (schemathesis). It reads the OpenAPI document from the live server
//! (`/v1/openapi.json`), and for `--requests` requests picks an operation in turn and builds a
//! request from its schemas: valid values (boundaries included) or a mutation of them (a
//! required field dropped, an unknown field added, a wrong type, a value out of range,
//! malformed or oversized JSON, a bad path id, a missing or wrong token). Every answer must be
//! below 500, have a status the document lists for the operation, carry an `ApiError` body when
//! it is an error, match the documented schema when it succeeded, be a 4xx when the request
//! was invalid and a 401 when the token was wrong. At the end every stored job is read back
//! and must be a valid, normalized spec. Without `--server` it starts its own server (with
//! tokens) on a temporary store. Findings are listed and make the command fail.

mod check;
mod document;
mod fuzzer;
mod generate;
mod report;
mod stored;

use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use csm_client::Client;
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde_json::Value;

use document::{nullable_as_one_of, operations};
use fuzzer::Fuzzer;
use generate::Gen;
pub use report::FuzzReport;
use stored::check_stored;

#[derive(Args, Debug)]
pub struct FuzzArgs {
    /// Server to fuzz (default: start one on a temporary store).
    #[arg(long)]
    server: Option<String>,
    /// Client token of that server (or CSM_CLIENT_TOKEN).
    #[arg(long)]
    client_token: Option<String>,
    /// Worker token of that server (or CSM_WORKER_TOKEN).
    #[arg(long)]
    worker_token: Option<String>,
    /// Requests to send.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..=10_000_000))]
    requests: u32,
    /// Seed of the generator (a run is reproducible against a fresh store).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: FuzzArgs) -> Result<()> {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "off".into()),
        )
        .with_writer(std::io::stderr)
        .try_init();
    let report = fuzz(&args)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "fuzz: {} requests ({} valid, {} invalid) in {:.1} s over {} operations",
            report.requests,
            report.valid_requests,
            report.invalid_requests,
            report.seconds,
            report.operations.len()
        );
        println!("  statuses: {:?}", report.statuses);
        println!(
            "  {} jobs stored (all valid unless listed below), {} results merged",
            report.jobs_stored, report.results_merged
        );
    }
    crate::runs::no_problems("the fuzzer", &report.findings)?;
    if !args.json {
        println!(
            "  no 5xx, every status documented, every invalid request refused, no invalid job stored"
        );
    }
    Ok(())
}

fn fuzz(args: &FuzzArgs) -> Result<FuzzReport> {
    let env = |flag: &Option<String>, var: &str| {
        flag.clone()
            .or_else(|| std::env::var(var).ok())
            .filter(|s| !s.is_empty())
    };
    let (mut client_token, mut worker_token) = (
        env(&args.client_token, "CSM_CLIENT_TOKEN"),
        env(&args.worker_token, "CSM_WORKER_TOKEN"),
    );
    let mut own = None;
    let url = match &args.server {
        Some(u) => u.clone(),
        None => {
            let dir = tempfile::tempdir()?;
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()?;
            let mut config = csm_server::ServerConfig::new(
                "127.0.0.1:0".parse().expect("literal address"),
                dir.path().join("fuzz.sqlite"),
            );
            client_token = Some(format!("client-{:x}", rand::random::<u64>()));
            worker_token = Some(format!("worker-{:x}", rand::random::<u64>()));
            config.client_token = client_token.clone();
            config.worker_token = worker_token.clone();
            let running = rt
                .block_on(csm_server::start(config))
                .context("starting the server")?;
            let url = format!("http://{}", running.addr);
            own = Some((rt, running, dir));
            url
        }
    };
    let anon = Client::new(&url, None);
    let (_, text) = anon
        .raw("GET", "/v1/openapi.json", None)
        .context("reading the OpenAPI document")?;
    let mut doc: Value = serde_json::from_str(&text).context("parsing the OpenAPI document")?;
    nullable_as_one_of(&mut doc);
    let ops = operations(&doc);
    if ops.is_empty() {
        bail!("the document lists no operations");
    }
    let clients = [
        Client::new(&url, client_token.clone()),
        Client::new(&url, worker_token.clone()),
        Client::new(&url, None),
        Client::new(&url, Some("wrong-token".into())),
    ];
    let mut f = Fuzzer {
        doc: &doc,
        schema: Gen {
            doc: &doc,
            rng: StdRng::seed_from_u64(args.seed),
        },
        clients,
        jobs: Vec::new(),
        leases: Vec::new(),
        report: FuzzReport::default(),
    };
    let start = Instant::now();
    for i in 0..args.requests as usize {
        f.one(&ops[i % ops.len()]);
    }
    f.report.seconds = start.elapsed().as_secs_f64();
    let mut report = f.report;
    check_stored(&Client::new(&url, client_token.clone()), &mut report)?;
    if let Ok((_, page)) = Client::new(&url, client_token).raw("GET", "/metrics", None)
        && let Some(n) =
            crate::runs::metric(&page, "csm_http_server_errors_total").filter(|n| *n > 0.0)
    {
        report
            .findings
            .push(format!("the server counted {n} 5xx answers"));
    }
    if let Some((rt, running, _dir)) = own {
        let _ = rt.block_on(running.shutdown());
    }
    Ok(report)
}
