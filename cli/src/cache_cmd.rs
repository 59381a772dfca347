//! `csm cache list | clear | build`: the on-disk two-body tables (`csm_compute::pair_cache`).

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use csm_compute::pair_cache::{self, ModelKey, Origin};
use csm_physics::CoreShell;

#[derive(Args, Debug)]
pub struct CacheArgs {
    #[command(subcommand)]
    what: CacheKind,
}

#[derive(Subcommand, Debug)]
enum CacheKind {
    /// List the stored tables (model, size, whether each is valid).
    List,
    /// Remove every stored table (only the cache's own files).
    Clear,
    /// Build (or check) the table of one particle model, e.g. before starting many workers.
    Build {
        /// Core-to-shell radius ratio a/b, in [0, 1].
        #[arg(long, value_parser = csm_shared::args::unit_interval)]
        gamma: f64,
        /// kappa*b, in [0, inf] ("inf" accepted).
        #[arg(long, value_parser = csm_shared::args::non_negative_or_inf)]
        y: f64,
    },
}

fn dir() -> Result<std::path::PathBuf> {
    pair_cache::cache_dir().context("no cache directory: give --cache-dir or CSM_CACHE_DIR (the platform has no cache directory)")
}

pub fn run(args: CacheArgs) -> Result<()> {
    crate::service_cmd::init_tracing("info");
    let dir = dir()?;
    match args.what {
        CacheKind::List => {
            let entries =
                pair_cache::list(&dir).with_context(|| format!("reading {}", dir.display()))?;
            println!("two-body tables in {}: {}", dir.display(), entries.len());
            for e in entries {
                let name = e
                    .path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                match e.model {
                    Ok(k) => println!("  {name}  {:.0} KiB  {k}", e.bytes as f64 / 1024.0),
                    Err(err) => println!(
                        "  {name}  {:.0} KiB  NOT USABLE ({err}; rebuilt on next use)",
                        e.bytes as f64 / 1024.0
                    ),
                }
            }
        }
        CacheKind::Clear => {
            let n =
                pair_cache::clear(&dir).with_context(|| format!("clearing {}", dir.display()))?;
            println!("removed {n} file(s) from {}", dir.display());
        }
        CacheKind::Build { gamma, y } => {
            if csm_physics::single_particle::is_invisible(gamma, y) {
                bail!(
                    "gamma = 0 and y = 0 is a hydrodynamically invisible particle: it has no two-body table"
                );
            }
            let coefficients = CoreShell::new(gamma, y)?.coefficients(2)?;
            let start = std::time::Instant::now();
            let (_, origin) = pair_cache::exact_table(&coefficients)?;
            let key = ModelKey::of(&coefficients);
            let what = match origin {
                Origin::Built => "built",
                Origin::Disk | Origin::Memory => "already cached (valid)",
            };
            println!(
                "{key}: {what} in {:.2} s: {}",
                start.elapsed().as_secs_f64(),
                dir.join(key.file_name()).display()
            );
        }
    }
    Ok(())
}
