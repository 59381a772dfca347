//! `csm configs` (generate equilibrium hard-sphere configuration files) and `csm structure`
//! (g(r) and S(k) of a set of such files).
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use csm_configs::structure::{PairCorrelation, StructureFactor, extrapolate_s0};
use csm_configs::theory::{contact_carnahan_starling, s0_carnahan_starling, z_carnahan_starling};
use csm_configs::{Config, check_request, generate, read_config, write_config};

/// Arguments of `csm configs`.
#[derive(Args)]
pub struct ConfigsArgs {
    /// Spheres per configuration (1..=2000).
    #[arg(long)]
    pub n: usize,
    /// Volume fraction, 0 < phi <= 0.55 (above 0.494: metastable fluid, with a warning).
    #[arg(long)]
    pub phi: f64,
    /// Job seed; configuration k uses ChaCha8 stream k of this seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of configurations.
    #[arg(long, default_value_t = 1)]
    pub count: u64,
    /// Index of the first configuration (to split a job across workers).
    #[arg(long, default_value_t = 0)]
    pub first: u64,
    /// Output directory (created if missing); files are config_<index, 6 digits>.txt.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `csm structure`.
#[derive(Args)]
pub struct StructureArgs {
    /// Configuration files (all with the same box edge).
    #[arg(required = true, num_args = 1..)]
    pub files: Vec<PathBuf>,
    /// Histogram bin width of g(r), units of b.
    #[arg(long, default_value_t = 0.05)]
    pub bin: f64,
    /// Largest r of g(r), units of b (default: half the box edge).
    #[arg(long)]
    pub r_max: Option<f64>,
    /// Largest |k| of S(k), units of 1/b (default: 10, or less in boxes over 20 b wide).
    #[arg(long)]
    pub k_max: Option<f64>,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// Generates `count` configurations and writes one file each into `out`.
pub fn run_configs(args: ConfigsArgs) -> anyhow::Result<()> {
    let warnings = check_request(args.n, args.phi)?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating output directory {}", args.out.display()))?;
    let last = args
        .first
        .checked_add(args.count)
        .context("--first + --count overflows")?;
    let start = Instant::now();
    let (mut acceptance, mut compression) = (0.0, 0u64);
    let mut report = None;
    for k in args.first..last {
        let g = generate(args.seed, k, args.n, args.phi)?;
        let path = args.out.join(format!("config_{k:06}.txt"));
        write_config(&path, &g.config)?;
        acceptance += g.report.acceptance;
        compression += g.report.compression_sweeps;
        report = Some(g.report);
    }
    let secs = start.elapsed().as_secs_f64();
    if let Some(r) = report {
        let c = args.count as f64;
        println!(
            "wrote {} configurations (N = {}, phi = {}, seed = {}, indices {}..{}) to {}",
            args.count,
            args.n,
            args.phi,
            args.seed,
            args.first,
            last,
            args.out.display()
        );
        println!(
            "sweeps per configuration: compression {:.0} (mean), tuning {}, equilibration {} (= 30 x tau {:.1} sweeps)",
            compression as f64 / c,
            r.tuning_sweeps,
            r.equilibration_sweeps,
            r.tau_sweeps
        );
        println!(
            "step {:.4} b, acceptance {:.3} (mean); {:.3} s total, {:.3} s per configuration",
            r.step,
            acceptance / c,
            secs,
            secs / c
        );
    } else {
        println!("--count 0: nothing written");
    }
    Ok(())
}

/// Reads configuration files and prints g(r), its contact value and S(k).
pub fn run_structure(args: StructureArgs) -> anyhow::Result<()> {
    let configs: Vec<Config> = args
        .files
        .iter()
        .map(|p| read_config(p))
        .collect::<Result<_, _>>()?;
    let l = configs[0].box_length;
    if let Some((p, c)) = args
        .files
        .iter()
        .zip(&configs)
        .find(|(_, c)| c.box_length != l)
    {
        anyhow::bail!(
            "{}: box edge {} differs from {} in {}; structure needs one box size",
            p.display(),
            c.box_length,
            l,
            args.files[0].display()
        );
    }
    if l.is_nan() || l <= 0.0 {
        anyhow::bail!(
            "{}: unbounded fluid (L = 0); g(r) and S(k) need a periodic box",
            args.files[0].display()
        );
    }
    let r_max = args.r_max.unwrap_or(0.5 * l);
    let mut g = PairCorrelation::new(r_max, args.bin)?;
    let k_max = args
        .k_max
        .unwrap_or_else(|| 10.0f64.min(2.0 * std::f64::consts::PI * 32.0 / l));
    let mut s = StructureFactor::new(l, k_max)?;
    for c in &configs {
        g.add(c)?;
        s.add(c)?;
    }
    let n = configs[0].n();
    let phi = configs[0].volume_fraction().unwrap_or(0.0);
    let bins = g.bins();
    let shells = s.shells();
    let contact = g.contact_value(0.1_f64.max(4.0 * args.bin));
    let s0 = extrapolate_s0(&shells, 1.0);
    if args.json {
        let out = serde_json::json!({
            "files": args.files.len(), "n": n, "box_length": l, "phi": phi,
            "g": bins.iter().map(|b| serde_json::json!({"r": 0.5 * (b.r_lo + b.r_hi), "g": b.g, "pairs": b.pairs})).collect::<Vec<_>>(),
            "s": shells.iter().map(|x| serde_json::json!({"k": x.k, "s": x.s, "std_err": x.std_err, "vectors": x.vectors})).collect::<Vec<_>>(),
            "contact": contact.map(|c| serde_json::json!({"g": c.g_contact, "std_err": c.std_err, "z": g.virial_pressure(&c),
                "g_cs": contact_carnahan_starling(phi), "z_cs": z_carnahan_starling(phi)})),
            "s0": s0.map(|(v, e)| serde_json::json!({"s0": v, "std_err": e, "s0_cs": s0_carnahan_starling(phi)})),
        });
        return emit(&(serde_json::to_string_pretty(&out)? + "\n"));
    }
    let mut out = String::new();
    out.push_str(&format!(
        "# {} files, N = {n}, L = {l}, phi = {phi:.6}\n",
        args.files.len()
    ));
    if let Some(c) = contact {
        out.push_str(&format!(
            "# contact g(2+) = {:.4} +- {:.4} (Carnahan-Starling {:.4}); Z = {:.4} (CS {:.4})\n",
            c.g_contact,
            c.std_err,
            contact_carnahan_starling(phi),
            g.virial_pressure(&c),
            z_carnahan_starling(phi)
        ));
    }
    if let Some((v, e)) = s0 {
        out.push_str(&format!(
            "# S(k->0) = {v:.4} +- {e:.4} (fit S0 + a k^2 for k <= 1/b; Carnahan-Starling {:.4})\n",
            s0_carnahan_starling(phi)
        ));
    }
    out.push_str("# g(r)\n# r_mid g pairs\n");
    for b in &bins {
        out.push_str(&format!(
            "{:.4} {:.5} {}\n",
            0.5 * (b.r_lo + b.r_hi),
            b.g,
            b.pairs
        ));
    }
    out.push_str("\n# S(k), shells of lattice wavevectors\n# k S std_err vectors\n");
    for x in &shells {
        out.push_str(&format!(
            "{:.5} {:.5} {:.5} {}\n",
            x.k, x.s, x.std_err, x.vectors
        ));
    }
    emit(&out)
}

/// Writes to stdout; a closed pipe (`| head`) ends quietly instead of panicking.
fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}
