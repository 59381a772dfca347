//! `csm models`: the closed-form ("cheap") models that users pick instead of a multipole code,
//! and the atlas, the rung above them (docs/atlas.md), charted against our precise values
//! (docs/models.md).
//!
//! Input: `--precise FILE.csv`, columns `quantity,y,gamma,phi,value,total,published` (extra
//! columns are ignored; `total` is the absolute total error of our value, `published` may be
//! empty). Output in `--out DIR`:
//!
//! * `models.csv`: one row per (model, quantity, y, gamma, phi) where the model gives a value
//!   and the input has ours: model value, ours, our total error, published, the relative errors
//!   of the model against ours and against published, and the verdicts at the 1 % and 5 % band
//!   edges (`yes`, `no`, `undecided`); for the atlas (model `atlas`) also its own total error
//!   and whether it covers the deviation from ours (combined with ours);
//! * `<model>_<quantity>.svg`: heat maps of the signed relative error against ours, rows the
//!   particles (gamma, y), columns phi, cells coloured by band (< 1 %, 1–5 %, > 5 %);
//! * `summary.md` (also printed): per model and quantity, the fractions within 1 % and 5 % and
//!   the region, in words, where the model stays within each band and where it fails.
//!
//! A verdict at band edge `e` is `yes` where the model's relative error plus twice our own
//! relative total error stays below `e`, `no` where it minus twice ours exceeds `e`, and
//! `undecided` in between: our value is then not precise enough to say on which side of the
//! edge the model lies.

mod compare;
mod data;
mod heat_map;
mod summary;

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use compare::{compare, models_csv, rungs};
use data::read_precise;
use heat_map::heat_map;
use summary::summary;

#[derive(Args, Debug)]
pub struct ModelsArgs {
    /// Our precise values: CSV with columns quantity,y,gamma,phi,value,total,published
    /// (quantity in Dt, Dr, K, eta; y may be "inf"; total = absolute total error; published
    /// may be empty).
    #[arg(long, value_name = "FILE.csv")]
    precise: PathBuf,
    /// Output directory (created): models.csv, one SVG heat map per model and quantity,
    /// summary.md.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// An atlas file to compare instead of the embedded atlas of record.
    #[arg(long, value_name = "FILE.json", conflicts_with = "no_atlas")]
    atlas: Option<PathBuf>,
    /// Compare the closed forms only.
    #[arg(long)]
    no_atlas: bool,
}

pub fn run(args: ModelsArgs) -> Result<()> {
    let precise = read_precise(&args.precise)?;
    let atlas = if args.no_atlas {
        None
    } else {
        Some(crate::estimate::load(args.atlas.as_ref())?)
    };
    let comparison = compare(&precise, atlas.as_deref())?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let write = |name: &str, body: &str| -> Result<()> {
        let path = args.out.join(name);
        std::fs::write(&path, body).with_context(|| format!("writing {}", path.display()))
    };
    write("models.csv", &models_csv(&comparison.rows))?;
    for rung in rungs() {
        for &quantity in rung.quantities() {
            if let Some(svg) = heat_map(&comparison, rung, quantity) {
                write(&format!("{}_{}.svg", rung.slug(), quantity.name()), &svg)?;
            }
        }
    }
    let text = summary(&comparison, &args.precise);
    write("summary.md", &text)?;
    print!("{text}");
    Ok(())
}
