//! `csm estimate`: the atlas's answer at one state point, at once, with its error, the nodes
//! it came from and whether a job would be needed for a target (docs/atlas.md).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use csm_atlas::{Atlas, AtlasFile};
use csm_shared::args as parse;
use csm_shared::service::AtlasEstimate;

#[derive(Args, Debug)]
pub struct EstimateArgs {
    /// a/b in [0, 1].
    #[arg(long, value_parser = parse::unit_interval)]
    gamma: f64,
    /// kappa b in [0, inf].
    #[arg(long, value_parser = parse::non_negative_or_inf)]
    y: f64,
    /// Volume fraction at the outer radius b.
    #[arg(long, value_parser = parse::non_negative)]
    phi: f64,
    /// Relative total error a job would be run for: says whether the atlas meets it or a job
    /// is needed.
    #[arg(long, value_parser = parse::positive)]
    target: Option<f64>,
    /// An atlas file instead of the embedded atlas of record.
    #[arg(long)]
    atlas: Option<PathBuf>,
    /// Print the estimate as JSON (the form of `GET /v1/estimate`).
    #[arg(long)]
    json: bool,
}

/// The atlas of `--atlas FILE`, or the embedded one.
pub fn load(path: Option<&PathBuf>) -> Result<std::borrow::Cow<'static, Atlas>> {
    Ok(match path {
        None => std::borrow::Cow::Borrowed(Atlas::embedded()?),
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let file: AtlasFile = serde_json::from_str(&text)
                .with_context(|| format!("reading the atlas {}", p.display()))?;
            std::borrow::Cow::Owned(Atlas::new(file)?)
        }
    })
}

pub fn run(args: EstimateArgs) -> Result<()> {
    let atlas = load(args.atlas.as_ref())?;
    let e = atlas.estimate(args.gamma, args.y, args.phi, args.target)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&e)?);
    } else {
        print!("{}", render(&e));
    }
    Ok(())
}

/// The estimate as a table.
pub fn render(e: &AtlasEstimate) -> String {
    let mut out = format!(
        "atlas estimate at gamma = {}, y = {}, phi = {} ({} nodes, phi <= {}, written {})\n",
        e.gamma, e.y, e.phi, e.atlas.nodes, e.atlas.phi_max, e.atlas.written_at
    );
    if e.extrapolated {
        out += &format!(
            "phi beyond the densest nodes ({}): extrapolated in phi (docs/atlas.md §5), a preview only\n",
            e.atlas.phi_max
        );
    }
    if let Some(from) = e.atlas.dense_from
        && e.nodes.iter().any(|w| w.phi >= from && w.weight != 0.0)
    {
        out += &format!(
            "phi in the dense band: the answer reads nodes at phi >= {from}, computed at the looser targets {:?}\n",
            e.atlas.dense_node_targets
        );
    }
    out += "coefficient      value      total   (rel.)   node err.  interp. err.";
    out += if e.extrapolated {
        "  extrap. err.\n"
    } else {
        "\n"
    };
    for (q, v) in &e.coefficients {
        let name = match q.as_str() {
            "dt" => "Dt/D0t",
            "dr" => "Dr/D0r",
            "k" => "K",
            "eta" => "eta_inf/eta0",
            other => other,
        };
        let rel = if v.value != 0.0 {
            v.total / v.value.abs()
        } else {
            f64::NAN
        };
        out += &format!(
            "{name:<12} {:>9.5}  {:>9.5}  {:>6.2} %  {:>9.5}  {:>9.5}{}{}\n",
            v.value,
            v.total,
            100.0 * rel,
            v.node_error,
            v.interpolation_error,
            v.extrapolation_error
                .map_or(String::new(), |x| format!("  {x:>11.5}")),
            match v.met {
                Some(true) => "   meets the target",
                Some(false) => "   misses the target",
                None => "",
            }
        );
    }
    if let Some(needed) = e.job_needed {
        out += if needed && e.extrapolated {
            "a job is needed for any target beyond the nodes (csm run ... --target T)\n"
        } else if needed {
            "a job is needed for this target (csm run ... --target T)\n"
        } else {
            "the atlas meets this target: no job needed\n"
        };
    }
    out += "largest weights:";
    for n in e.nodes.iter().take(6) {
        out += &format!(
            " (gamma {}, y {}, phi {}: {:.3})",
            n.gamma, n.y, n.phi, n.weight
        );
    }
    out += "\n";
    out
}
