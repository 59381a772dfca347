//! `csm atlas validate`: held-out state points, random in (gamma, y, phi) and off every node,
//! computed by jobs of the service with their own seeds (stream 1 of `node_seed`; at the
//! published accuracy, that with K to 0.5 %, or at the nodes' targets, `--accuracy`), against the atlas's answers;
//! never used to build it. Writes `validation.csv` (one row per point and coefficient) and
//! `summary.md`, both rewritten as each job finishes (marked partial until the last).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use csm_atlas::{Atlas, NodeGrid, SplitMix64, node_seed};
use csm_shared::service::{COEFFICIENTS, JobView, held_out_bound};

use crate::atlas_jobs::{
    K_PUBLISHED_PHI_MAX, NODE_PHI_MAX, Service, ServiceArgs, node_targets, published_targets,
    run_requests, targeted_request, write_atomic,
};

/// The accuracy of the held-out jobs in `[0.02, --phi-max]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Accuracy {
    /// The published tables' accuracy: Dt, Dr and eta_inf 0.5 %, K 1 %, so that a job's own
    /// error is well below the 1 % (K 2 %) the atlas is judged by.
    Published,
    /// The published accuracy with K to 0.5 % as well, so that a held-out job's K error lies
    /// well below the 2 % bound on the atlas's K: at K's published 1 % a job's own
    /// fluctuation, combined with the atlas's, exceeds 2 % at about one point in ten.
    PreciseK,
    /// The nodes' targets at the point's phi (the draws before seed 2035).
    Nodes,
}

#[derive(Args, Debug)]
pub struct ValidateArgs {
    #[command(flatten)]
    service: ServiceArgs,
    /// Points with phi in [0.02, --phi-max].
    #[arg(long, default_value_t = 40)]
    points: usize,
    /// Volume fraction bound of those points.
    #[arg(long, default_value_t = 0.45)]
    phi_max: f64,
    /// Points with phi in (--phi-max, --dense-max], reported apart.
    #[arg(long, default_value_t = 10)]
    dense_points: usize,
    /// Volume fraction bound of the dense points (at most 0.55, the largest a job computes).
    #[arg(long, default_value_t = 0.55)]
    dense_max: f64,
    /// Seed of the points' draw.
    #[arg(long, default_value_t = 2026)]
    draw_seed: u64,
    /// Targets of the held-out jobs in [0.02, --phi-max]; the dense points always run at the
    /// dense band's node targets (the published accuracy there would cost hours a point).
    #[arg(long, value_enum, default_value_t = Accuracy::Published)]
    accuracy: Accuracy,
    /// The atlas compared (default: the embedded atlas of record).
    #[arg(long)]
    atlas: Option<PathBuf>,
    /// Folder of the CSV and the summary.
    #[arg(long, default_value = "results/atlas")]
    out: PathBuf,
}

/// The held-out points: gamma uniform in [0, 1], y = 3u / (1 - u) with u uniform in [0, 1)
/// (median y = 3, every decade of y from 0.03 to 300 drawn), phi uniform in the band; rounded
/// to 4 digits, and drawn again when a point falls on a node's gamma and y.
fn held_out(n: usize, phi_lo: f64, phi_hi: f64, draw: &mut SplitMix64) -> Vec<(f64, f64, f64)> {
    let grid = NodeGrid::of_record();
    let round = |x: f64| (x * 1e4).round() / 1e4;
    let mut out = Vec::new();
    while out.len() < n {
        let gamma = round(draw.uniform());
        let u = draw.uniform();
        let y = round(3.0 * u / (1.0 - u));
        let phi = round(phi_lo + (phi_hi - phi_lo) * draw.uniform());
        let on_node = grid
            .particles()
            .iter()
            .any(|&(g, yy)| (g == gamma && yy == y) || gamma == 1.0);
        if !on_node {
            out.push((gamma, y, phi));
        }
    }
    out
}

/// K's target of `--accuracy precise-k`, that of the other coefficients at the published
/// accuracy.
const PRECISE_K: f64 = 0.005;

fn precise_k_targets() -> BTreeMap<String, f64> {
    let mut targets = published_targets();
    targets.insert("k".to_string(), PRECISE_K);
    targets
}

/// The targets of a held-out job at `phi`: the published accuracy (or the nodes' targets) up
/// to `phi_max`, the dense band's node targets beyond.
fn held_out_targets(accuracy: Accuracy, phi: f64, phi_max: f64) -> BTreeMap<String, f64> {
    match accuracy {
        Accuracy::Published if phi <= phi_max => published_targets(),
        Accuracy::PreciseK if phi <= phi_max => precise_k_targets(),
        _ => node_targets(phi),
    }
}

pub fn run(args: ValidateArgs) -> Result<()> {
    crate::service_cmd::init_tracing("warn");
    if !(0.02 < args.phi_max && args.phi_max < 0.55) {
        bail!("--phi-max must lie in (0.02, 0.55), got {}", args.phi_max);
    }
    if !(args.phi_max < args.dense_max && args.dense_max <= csm_configs::PHI_MAX) {
        bail!(
            "--dense-max must lie in (--phi-max, {}], got {}",
            csm_configs::PHI_MAX,
            args.dense_max
        );
    }
    let atlas = crate::estimate::load(args.atlas.as_ref())?;
    let mut draw = SplitMix64::new(args.draw_seed);
    let mut points = held_out(args.points, 0.02, args.phi_max, &mut draw);
    points.extend(held_out(
        args.dense_points,
        args.phi_max,
        args.dense_max,
        &mut draw,
    ));
    let jobs: Vec<(f64, f64, f64, u64)> = points
        .iter()
        .map(|&(g, y, p)| (g, y, p, node_seed(g, y, p, 1)))
        .collect();
    let service = Service::open(&args.service, "csm-atlas.sqlite")?;
    eprintln!(
        "atlas validate: {} held-out jobs on {}",
        jobs.len(),
        service.label
    );
    let targets_at = |phi: f64| held_out_targets(args.accuracy, phi, args.phi_max);
    let requests: Vec<_> = jobs
        .iter()
        .map(|&(g, y, p, seed)| targeted_request(g, y, p, seed, targets_at(p)))
        .collect();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bands = (args.phi_max, args.dense_max);
    // Both files are rewritten as each job finishes, so that an interrupted run (a crash, a
    // lost machine, Ctrl-C) leaves every finished point on disk, marked partial.
    let write = |views: &[Option<JobView>]| -> Result<String> {
        let (csv, mut summary) = compare(&atlas, &jobs, views, bands, args.accuracy)?;
        let finished = views.iter().filter(|v| v.is_some()).count();
        if finished < views.len() {
            summary = format!(
                "**Partial: {finished} of {} held-out jobs have succeeded**; the others are running (the same command resumes them) or failed (it names them).\n\n{summary}",
                views.len()
            );
        }
        write_atomic(&args.out.join("validation.csv"), &csv)?;
        write_atomic(&args.out.join("summary.md"), &summary)?;
        Ok(summary)
    };
    let mut views: Vec<Option<JobView>> = vec![None; jobs.len()];
    let outcome = run_requests(&service, &requests, |i, job| {
        views[i] = Some(job.clone());
        write(&views).map(|_| ())
    });
    service.close();
    let failures = outcome?;
    let summary = write(&views)?;
    print!("{summary}");
    if !failures.is_empty() {
        bail!(
            "{} held-out jobs did not succeed:\n{}",
            failures.len(),
            failures.join("\n")
        );
    }
    Ok(())
}

/// The band of a held-out point: 0 up to `phi_max`, 1 (the dense band) beyond.
fn band_of(phi: f64, phi_max: f64) -> usize {
    usize::from(phi > phi_max)
}

/// One coefficient at one held-out point.
struct Row {
    band: usize,
    q: &'static str,
    dev: Option<f64>,
    within: Option<bool>,
}

fn compare(
    atlas: &Atlas,
    jobs: &[(f64, f64, f64, u64)],
    views: &[Option<JobView>],
    (phi_max, dense_max): (f64, f64),
    accuracy: Accuracy,
) -> Result<(String, String)> {
    let mut csv = String::from(
        "gamma,y,phi,seed,job,quantity,job_value,job_total,atlas_value,atlas_total,relative_deviation,combined_total,within,configurations,base_n\n",
    );
    let mut rows = Vec::new();
    for (&(g, y, phi, seed), view) in jobs.iter().zip(views) {
        let Some(view) = view else { continue };
        let c = view
            .result
            .coefficients
            .as_ref()
            .context("a held-out job without coefficients")?;
        let est = atlas.estimate(g, y, phi, None).ok();
        let configurations: u64 = view.result.provenance.counts.iter().sum();
        // The particles per cell of the plan's base level: held-out jobs at different targets
        // may run at different N, whose finite-size errors differ.
        let base_n = view.spec.plan.first().map_or(0, |l| l.n);
        for q in COEFFICIENTS {
            let e = match q {
                "dt" => Some(&c.dt),
                "dr" => Some(&c.dr),
                "k" => Some(&c.k),
                _ => c.eta.as_ref(),
            };
            let Some(e) = e else { continue };
            let job_total = e.total.unwrap_or(0.0);
            let a = est.as_ref().and_then(|x| x.coefficients.get(q));
            let (dev, comb, within) = match a {
                Some(a) => {
                    let comb = a.total.hypot(job_total);
                    let d = a.value - e.value;
                    (
                        Some(d / e.value),
                        Some(comb),
                        Some(a.agrees_with(e.value, job_total)),
                    )
                }
                None => (None, None, None),
            };
            let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.6e}"));
            writeln!(
                csv,
                "{g},{y},{phi},{seed},{},{q},{:.8},{:.3e},{},{},{},{},{},{configurations},{base_n}",
                view.id,
                e.value,
                job_total,
                a.map_or(String::new(), |a| format!("{:.8}", a.value)),
                a.map_or(String::new(), |a| format!("{:.3e}", a.total)),
                opt(dev),
                opt(comb),
                within.map_or("outside the atlas".to_string(), |w| w.to_string()),
            )?;
            rows.push(Row {
                band: band_of(phi, phi_max),
                q,
                dev,
                within,
            });
        }
    }
    let targets = match accuracy {
        Accuracy::Published => format!(
            "jobs at the published accuracy {:?} up to phi {phi_max}, at the dense band's node targets {:?} beyond",
            published_targets(),
            node_targets(1.0)
        ),
        Accuracy::PreciseK => format!(
            "jobs at the published accuracy with K to {} % as well {:?} up to phi {phi_max}, at the dense band's node targets {:?} beyond",
            100.0 * PRECISE_K,
            precise_k_targets(),
            node_targets(1.0)
        ),
        Accuracy::Nodes => format!(
            "jobs at the nodes' targets at their phi ({:?} up to phi {}, {:?} up to {}, {:?} in the dense band beyond)",
            node_targets(K_PUBLISHED_PHI_MAX),
            K_PUBLISHED_PHI_MAX,
            node_targets(NODE_PHI_MAX),
            NODE_PHI_MAX,
            node_targets(1.0),
        ),
    };
    let mut md = format!(
        "# Atlas validation on held-out points\n\n`csm atlas validate` (atlas of {} nodes, phi <= {}, written {}): {targets}, with their own seeds, against the atlas's answers. `within`: |atlas - job| <= sqrt(atlas total^2 + job total^2).\n\n",
        atlas.info().nodes,
        atlas.info().phi_max,
        atlas.info().written_at,
    );
    for (band, title) in [
        (0, format!("phi in [0.02, {phi_max}]")),
        (1, format!("phi in ({phi_max}, {dense_max}]")),
    ] {
        let in_band = |phi: f64| band_of(phi, phi_max) == band;
        let drawn = jobs.iter().filter(|j| in_band(j.2)).count();
        let finished = jobs
            .iter()
            .zip(views)
            .filter(|(j, v)| in_band(j.2) && v.is_some())
            .count();
        if finished == 0 {
            md += &match drawn {
                0 => format!("## {title}\n\nNo held-out points were drawn in this band.\n\n"),
                1 => format!(
                    "## {title}\n\n1 held-out point was drawn in this band; its job has not succeeded yet.\n\n"
                ),
                n => format!(
                    "## {title}\n\n{n} held-out points were drawn in this band; none of their jobs has succeeded yet.\n\n"
                ),
            };
            continue;
        }
        md += &format!("## {title}\n\n");
        if band == 1 {
            md += &dense_band_note(atlas.info());
        }
        md += "| coefficient | points | answered | largest |deviation| | within 1 % (K: 2 %) | within the combined error |\n|---|---|---|---|---|---|\n";
        for q in COEFFICIENTS {
            let r: Vec<&Row> = rows.iter().filter(|r| r.band == band && r.q == q).collect();
            let answered: Vec<f64> = r.iter().filter_map(|r| r.dev).collect();
            let bound = held_out_bound(q);
            let within = r.iter().filter(|r| r.within == Some(true)).count();
            let largest = answered.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            md += &format!(
                "| {q} | {} | {} | {:.2} % | {} | {} ({:.0} %) |\n",
                r.len(),
                answered.len(),
                100.0 * largest,
                answered.iter().filter(|d| d.abs() <= bound).count(),
                within,
                if answered.is_empty() {
                    0.0
                } else {
                    100.0 * within as f64 / answered.len() as f64
                }
            );
        }
        md += "\n";
    }
    Ok((csv, md))
}

/// How the atlas answers in the dense band: from dense nodes, by extrapolation, or not.
fn dense_band_note(info: &csm_shared::service::AtlasInfo) -> String {
    let mut note = match info.dense_from {
        Some(from) if info.phi_max >= from => format!(
            "The atlas's dense band has nodes from phi = {from} to {} at the targets {:?}: it interpolates up to phi = {}",
            info.phi_max, info.dense_node_targets, info.phi_max
        ),
        _ => format!("The atlas's nodes end at phi = {}", info.phi_max),
    };
    if info.extrapolates_to > info.phi_max {
        note += &format!(
            "; it extrapolates Dt, Dr and eta_inf (no K) up to phi = {}",
            info.extrapolates_to
        );
    }
    note + "; it answers nothing beyond.\n\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Held-out jobs up to --phi-max run at the published accuracy (Dt, Dr, eta_inf 0.5 %,
    /// K 1 %), tighter than every node's targets (K's as tight up to phi 0.25); the dense
    /// points at the dense band's.
    #[test]
    fn held_out_jobs_run_at_the_published_accuracy_below_the_dense_band() {
        let published = held_out_targets(Accuracy::Published, 0.3, 0.45);
        let expected: BTreeMap<String, f64> =
            [("dt", 0.005), ("dr", 0.005), ("k", 0.01), ("eta", 0.005)]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect();
        assert_eq!(published, expected);
        for phi in [0.05, 0.3, 0.45] {
            let nodes = node_targets(phi);
            for (q, t) in &published {
                assert!(*t <= nodes[q], "{q} at {phi}: {t} against {}", nodes[q]);
                assert!(q == "k" || *t < nodes[q], "{q} at {phi}");
            }
            assert_eq!(held_out_targets(Accuracy::Nodes, phi, 0.45), nodes);
        }
        assert_eq!(
            held_out_targets(Accuracy::Published, 0.5, 0.45),
            node_targets(0.5)
        );
        let precise = held_out_targets(Accuracy::PreciseK, 0.3, 0.45);
        for (q, t) in &published {
            let expected = if q == "k" { 0.005 } else { *t };
            assert_eq!(precise[q], expected, "{q}");
        }
        assert_eq!(
            held_out_targets(Accuracy::PreciseK, 0.5, 0.45),
            node_targets(0.5)
        );
    }

    /// A band whose points are drawn but whose jobs have not finished says so, not that none
    /// were drawn (a partial summary is written after each job).
    #[test]
    fn a_band_waiting_for_its_jobs_is_not_called_empty() {
        let atlas = csm_atlas::Atlas::embedded().unwrap();
        let jobs = [(0.5, 3.0, 0.2, 1), (0.5, 3.0, 0.5, 2), (0.6, 3.0, 0.52, 3)];
        let (_, summary) = compare(
            atlas,
            &jobs,
            &[None, None, None],
            (0.45, 0.55),
            Accuracy::Nodes,
        )
        .unwrap();
        assert!(
            summary.contains(
                "## phi in [0.02, 0.45]\n\n1 held-out point was drawn in this band; its job has not succeeded yet."
            ),
            "{summary}"
        );
        assert!(
            summary.contains("## phi in (0.45, 0.55]\n\n2 held-out points were drawn in this band; none of their jobs"),
            "{summary}"
        );
        let (_, summary) =
            compare(atlas, &jobs[..1], &[None], (0.45, 0.55), Accuracy::Nodes).unwrap();
        assert!(
            summary
                .contains("## phi in (0.45, 0.55]\n\nNo held-out points were drawn in this band."),
            "{summary}"
        );
    }
}
