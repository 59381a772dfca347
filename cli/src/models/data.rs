//! The input of `csm models`: our precise values by particle, phi and quantity, and the
//! reader of the `--precise` CSV.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use csm_models::Quantity;

/// An f64 ordered by `total_cmp`, for map keys.
#[derive(Clone, Copy, Debug)]
pub(super) struct Key(pub(super) f64);

impl PartialEq for Key {
    fn eq(&self, other: &Self) -> bool {
        self.0.total_cmp(&other.0).is_eq()
    }
}
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Key {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// A particle model, ordered by y, then gamma.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(super) struct Particle {
    pub(super) y: Key,
    pub(super) gamma: Key,
}

impl Particle {
    pub(super) fn y(self) -> f64 {
        self.y.0
    }
    pub(super) fn gamma(self) -> f64 {
        self.gamma.0
    }
    pub(super) fn label(self) -> String {
        format!("γ = {}, y = {}", self.gamma(), self.y())
    }
}

/// One of our values with its absolute total error and the published value, if any.
#[derive(Clone, Copy, Debug)]
pub(super) struct Measured {
    pub(super) value: f64,
    pub(super) total: f64,
    pub(super) published: Option<f64>,
}

/// Our values by (particle, phi, quantity).
pub(super) type Precise = BTreeMap<(Particle, Key, Quantity), Measured>;

const COLUMNS: [&str; 7] = [
    "quantity",
    "y",
    "gamma",
    "phi",
    "value",
    "total",
    "published",
];

pub(super) fn read_precise(path: &Path) -> Result<Precise> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let headers = reader
        .headers()
        .with_context(|| format!("reading the header of {}", path.display()))?
        .clone();
    let index = |name: &str| headers.iter().position(|h| h == name);
    let missing: Vec<&str> = COLUMNS
        .iter()
        .copied()
        .filter(|c| index(c).is_none())
        .collect();
    if !missing.is_empty() {
        bail!(
            "{}: missing column(s) {} (expected the header {})",
            path.display(),
            missing.join(", "),
            COLUMNS.join(",")
        );
    }
    let col: Vec<usize> = COLUMNS.iter().map(|c| index(c).unwrap()).collect();
    let mut out = Precise::new();
    for record in reader.records() {
        let record = record.with_context(|| format!("reading {}", path.display()))?;
        let line = record.position().map_or(0, |p| p.line());
        let at = || format!("{} line {line}", path.display());
        let field = |i: usize| record.get(col[i]).unwrap_or("");
        let number = |i: usize| -> Result<f64> {
            let text = field(i);
            let v: f64 = text
                .parse()
                .map_err(|_| anyhow!("column {} is not a number: {text:?}", COLUMNS[i]))
                .with_context(at)?;
            if v.is_nan() {
                return Err(anyhow!("column {} is NaN", COLUMNS[i])).with_context(at);
            }
            Ok(v + 0.0) // -0 -> 0
        };
        let finite = |i: usize| -> Result<f64> {
            let v = number(i)?;
            if !v.is_finite() {
                return Err(anyhow!("column {} is not finite: {v}", COLUMNS[i])).with_context(at);
            }
            Ok(v)
        };
        let quantity = Quantity::parse(field(0))
            .ok_or_else(|| {
                anyhow!(
                    "unknown quantity {:?} (expected Dt, Dr, K or eta)",
                    field(0)
                )
            })
            .with_context(at)?;
        let y = number(1)?;
        if y < 0.0 {
            return Err(anyhow!("y = {y} is negative")).with_context(at);
        }
        let gamma = finite(2)?;
        if !(0.0..=1.0).contains(&gamma) {
            return Err(anyhow!("gamma = {gamma} is outside [0, 1]")).with_context(at);
        }
        let phi = finite(3)?;
        if !(phi > 0.0 && phi < 1.0) {
            return Err(anyhow!("phi = {phi} is outside (0, 1)")).with_context(at);
        }
        let value = finite(4)?;
        if value <= 0.0 {
            return Err(anyhow!("value = {value} is not positive")).with_context(at);
        }
        let total = finite(5)?;
        if total < 0.0 {
            return Err(anyhow!("total = {total} is negative")).with_context(at);
        }
        let published = if field(6).is_empty() {
            None
        } else {
            let p = finite(6)?;
            if p <= 0.0 {
                return Err(anyhow!("published = {p} is not positive")).with_context(at);
            }
            Some(p)
        };
        let particle = Particle {
            y: Key(y),
            gamma: Key(gamma),
        };
        let key = (particle, Key(phi), quantity);
        let measured = Measured {
            value,
            total,
            published,
        };
        if out.insert(key, measured).is_some() {
            return Err(anyhow!(
                "{} at gamma = {gamma}, y = {y}, phi = {phi} appears twice",
                quantity.name()
            ))
            .with_context(at);
        }
    }
    if out.is_empty() {
        bail!("{}: no data rows", path.display());
    }
    Ok(out)
}
