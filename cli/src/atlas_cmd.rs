//! `csm atlas build`: the atlas's nodes computed by the job service (one target job per node,
//! through `--server` or the embedded service), written to the atlas file as they finish, so
//! that an interrupted build resumes where it stopped; `csm atlas validate`: held-out points
//! off every node, computed the same way and compared with the atlas's answers.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use csm_atlas::{AtlasFile, CoordinateTable, MadeBy, Node, NodeGrid, NodeValue, node_seed};
use csm_shared::service::JobView;

use crate::atlas_jobs::{
    NODE_MAX_CONFIGS, Service, ServiceArgs, node_targets, run_jobs, write_atomic,
};

#[derive(Args, Debug)]
pub struct AtlasArgs {
    #[command(subcommand)]
    command: AtlasCommand,
}

#[derive(Subcommand, Debug)]
enum AtlasCommand {
    /// Compute the atlas's nodes through the job service and write the atlas file (resumes).
    Build(BuildArgs),
    /// Held-out points off every node, computed by jobs with their own seeds, against the
    /// atlas's answers: CSV and summary.
    Validate(crate::atlas_validate::ValidateArgs),
}

#[derive(Args, Debug)]
pub struct BuildArgs {
    #[command(flatten)]
    service: ServiceArgs,
    /// The atlas file written (read first: nodes already in it with the same seed and
    /// targets are kept).
    #[arg(long, default_value = "atlas/data/atlas.json")]
    out: PathBuf,
    /// Only these volume fractions of the node plan (comma-separated; default: all).
    #[arg(long, value_delimiter = ',')]
    phis: Option<Vec<f64>>,
}

pub fn run(args: AtlasArgs) -> Result<()> {
    match args.command {
        AtlasCommand::Build(a) => build(a),
        AtlasCommand::Validate(a) => crate::atlas_validate::run(a),
    }
}

/// The node a finished job gives.
pub fn node_of(job: &JobView) -> Result<Node> {
    let c = job
        .result
        .coefficients
        .as_ref()
        .with_context(|| format!("job {} succeeded without coefficients", job.id))?;
    let mut values = BTreeMap::new();
    let mut put = |name: &str, e: &csm_shared::service::Estimate| {
        let stderr = e.stderr.unwrap_or(0.0);
        let total = e
            .total
            .unwrap_or_else(|| stderr.hypot(e.systematic.unwrap_or(0.0)));
        values.insert(
            name.to_string(),
            NodeValue {
                value: e.value,
                total,
                stderr,
            },
        );
    };
    put("dt", &c.dt);
    put("dr", &c.dr);
    put("k", &c.k);
    if let Some(eta) = &c.eta {
        put("eta", eta);
    }
    let build = job.result.provenance.build.as_ref();
    Ok(Node {
        gamma: job.spec.gamma,
        y: job.spec.y,
        phi: job.spec.phi,
        seed: job.spec.seed,
        values,
        source: "job".into(),
        job: Some(job.id),
        targets: job.spec.targets.clone(),
        plan: job.spec.plan.clone(),
        configurations: job.result.provenance.counts.iter().sum(),
        solve_seconds: job.result.solve_seconds(),
        commit: build.map(|b| b.short_commit().to_string()),
        numerics: build.map(|b| b.numerics.clone()),
    })
}

/// The exact node of a particle that does not disturb the flow.
fn exact_node(gamma: f64, y: f64, phi: f64) -> Node {
    let one = NodeValue {
        value: 1.0,
        total: 0.0,
        stderr: 0.0,
    };
    Node {
        gamma,
        y,
        phi,
        seed: node_seed(gamma, y, phi, 0),
        values: csm_shared::service::COEFFICIENTS
            .iter()
            .map(|q| (q.to_string(), one))
            .collect(),
        source: "exact".into(),
        job: None,
        targets: BTreeMap::new(),
        plan: Vec::new(),
        configurations: 0,
        solve_seconds: 0.0,
        commit: None,
        numerics: None,
    }
}

/// The single-particle ratio tables of the atlas (`Omega_t` and `[eta] / (5/2)`) from the
/// exact single-particle solution (a few seconds).
pub fn coordinate_table() -> Result<CoordinateTable> {
    CoordinateTable::tabulate(|g, y| {
        if csm_physics::single_particle::is_invisible(g, y) {
            Ok((0.0, 0.0))
        } else {
            csm_models::single_particle_ratios(g, y)
                .map_err(|e| anyhow::anyhow!("single-particle ratios at gamma {g}, y {y}: {e}"))
        }
    })
}

/// Whether a node was computed at today's targets for its volume fraction (an exact node
/// always is).
fn is_current(n: &Node) -> bool {
    n.source == "exact" || n.targets == node_targets(n.phi)
}

fn build(args: BuildArgs) -> Result<()> {
    crate::service_cmd::init_tracing("warn");
    let mut grid = NodeGrid::of_record();
    let dense_from = grid.dense_from();
    if let Some(phis) = &args.phis {
        for p in phis {
            if !grid.phis.contains(p) && !grid.dense_phis.contains(p) {
                bail!(
                    "--phis: {p} is not a volume fraction of the node plan {:?}",
                    grid.phis.iter().chain(&grid.dense_phis).collect::<Vec<_>>()
                );
            }
        }
        grid.phis.retain(|p| phis.contains(p));
        grid.dense_phis.retain(|p| phis.contains(p));
    }
    let old: Option<AtlasFile> = match std::fs::read_to_string(&args.out) {
        Ok(text) => Some(
            serde_json::from_str::<AtlasFile>(&text)
                .with_context(|| format!("reading the atlas {}", args.out.display()))?
                .upgraded(),
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(e).with_context(|| format!("reading {}", args.out.display())),
    };
    // A node is kept when its job ran at today's targets for its phi; the others are rerun
    // (same seed), and replace it when they finish.
    let (mut kept, stale): (Vec<Node>, Vec<Node>) = old
        .as_ref()
        .filter(|f| f.max_configs == NODE_MAX_CONFIGS)
        .map(|f| f.nodes.clone())
        .unwrap_or_default()
        .into_iter()
        .partition(is_current);
    let coordinate = match &old {
        Some(f) if !f.coordinate.viscosity.is_empty() => f.coordinate.clone(),
        _ => {
            eprintln!("tabulating the single-particle ratios Omega_t and [eta]/(5/2) ...");
            coordinate_table()?
        }
    };
    let mut todo = Vec::new();
    for (g, y, phi) in grid.points() {
        let seed = node_seed(g, y, phi, 0);
        if kept
            .iter()
            .any(|n| n.gamma == g && n.y == y && n.phi == phi && n.seed == seed)
        {
            continue;
        }
        if csm_physics::single_particle::is_invisible(g, y) {
            kept.push(exact_node(g, y, phi));
        } else {
            todo.push((g, y, phi, seed));
        }
    }
    let service = Service::open(&args.service, "csm-atlas.sqlite")?;
    let command = std::iter::once("csm".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    let server = service.label.clone();
    eprintln!(
        "atlas: {} nodes kept, {} jobs to run on {server} ({} of them rerun at new targets)",
        kept.len(),
        todo.len(),
        stale.len()
    );
    let mut server_build = old.as_ref().and_then(|f| f.made_by.server_build.clone());
    let write =
        |nodes: &[Node], server_build: &Option<csm_shared::service::BuildInfo>| -> Result<()> {
            // A node waiting for its rerun stays in the file until the rerun replaces it.
            let same = |a: &Node, b: &Node| (a.gamma, a.y, a.phi) == (b.gamma, b.y, b.phi);
            let mut nodes = nodes.to_vec();
            nodes.extend(
                stale
                    .iter()
                    .filter(|s| !nodes.iter().any(|n| same(n, s)))
                    .cloned()
                    .collect::<Vec<_>>(),
            );
            nodes.sort_by(|a, b| {
                (a.phi, a.gamma, a.y)
                    .partial_cmp(&(b.phi, b.gamma, b.y))
                    .unwrap_or(std::cmp::Ordering::Equal)
            });
            let file = AtlasFile {
                format: csm_atlas::FORMAT,
                targets: BTreeMap::new(),
                max_configs: NODE_MAX_CONFIGS,
                dense_from,
                made_by: MadeBy {
                    command: command.clone(),
                    server: server.clone(),
                    server_build: server_build.clone(),
                    written_at: csm_server::time::rfc3339(csm_server::time::now_ms()),
                },
                coordinate: coordinate.clone(),
                nodes,
            };
            write_atomic(&args.out, &(serde_json::to_string_pretty(&file)? + "\n"))
        };
    write(&kept, &server_build)?;
    let outcome = run_jobs(&service, &todo, |_, job| {
        kept.push(node_of(job)?);
        if let Some(b) = &job.result.provenance.build {
            server_build = Some(b.clone());
        }
        write(&kept, &server_build)
    });
    service.close();
    let failures = outcome?;
    eprintln!("atlas: {} nodes in {}", kept.len(), args.out.display());
    if !failures.is_empty() {
        bail!(
            "{} node jobs did not succeed:\n{}",
            failures.len(),
            failures.join("\n")
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A node whose job ran at other targets than today's for its phi is rerun; an exact node
    /// never is.
    #[test]
    fn a_node_at_old_targets_is_rerun() {
        let job = |phi: f64, k: f64| Node {
            targets: [("dt", 0.01), ("dr", 0.01), ("k", k), ("eta", 0.01)]
                .into_iter()
                .map(|(q, t)| (q.to_string(), t))
                .collect(),
            source: "job".into(),
            ..exact_node(0.6, 20.0, phi)
        };
        assert!(!is_current(&job(0.05, 0.02)), "K at 2 % where 1 % is asked");
        assert!(is_current(&job(0.05, 0.01)));
        assert!(is_current(&job(0.25, 0.01)));
        assert!(is_current(&job(0.35, 0.02)));
        assert!(!is_current(&job(0.35, 0.01)));
        assert!(is_current(&exact_node(0.0, 0.0, 0.05)));
        let mut untargeted = job(0.45, 0.02);
        untargeted.targets.clear();
        assert!(!is_current(&untargeted), "a job node naming no targets");
    }

    /// The node plan's layers at full targets end where the targets loosen, and its dense
    /// band, at the looser ones, starts beyond them: the file's `dense_from` says where.
    #[test]
    fn the_dense_band_starts_where_the_targets_loosen() {
        let grid = NodeGrid::of_record();
        assert_eq!(grid.phis.last(), Some(&crate::atlas_jobs::NODE_PHI_MAX));
        let from = grid.dense_from().expect("the plan has a dense band");
        assert!(from > crate::atlas_jobs::NODE_PHI_MAX);
        for &phi in &grid.phis {
            assert_eq!(node_targets(phi)["dt"], 0.01, "{phi}");
        }
        for &phi in &grid.dense_phis {
            assert_eq!(node_targets(phi)["dt"], 0.03, "{phi}");
        }
    }
}
