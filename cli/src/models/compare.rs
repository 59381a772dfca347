//! The comparison of the models with our precise values: one row per point a model predicts,
//! its relative errors and verdicts, and `models.csv`.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use anyhow::{Context, Result};
use csm_models::{MODELS, Model, Quantity, hydrodynamic_ratio};

use super::data::{Key, Measured, Particle, Precise};

/// The band edges of the summary and heat maps.
pub(super) const BANDS: [f64; 2] = [0.01, 0.05];

/// How many of our total errors a model must clear a band edge by for a verdict.
const VERDICT_SIGMAS: f64 = 2.0;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Verdict {
    Inside,
    Outside,
    Undecided,
}

impl Verdict {
    fn csv(self) -> &'static str {
        match self {
            Verdict::Inside => "yes",
            Verdict::Outside => "no",
            Verdict::Undecided => "undecided",
        }
    }
}

/// One compared point.
#[derive(Clone, Copy, Debug)]
pub(super) struct Row {
    pub(super) model: Model,
    pub(super) quantity: Quantity,
    pub(super) particle: Particle,
    pub(super) phi: f64,
    pub(super) gamma_h: f64,
    pub(super) value: f64,
    pub(super) ours: Measured,
}

impl Row {
    pub(super) fn relative_error(&self) -> f64 {
        (self.value - self.ours.value) / self.ours.value
    }
    fn relative_error_published(&self) -> Option<f64> {
        self.ours.published.map(|p| (self.value - p) / p)
    }
    pub(super) fn verdict(&self, edge: f64) -> Verdict {
        let margin = VERDICT_SIGMAS * self.ours.total / self.ours.value.abs();
        let error = self.relative_error().abs();
        if error + margin <= edge {
            Verdict::Inside
        } else if error - margin > edge {
            Verdict::Outside
        } else {
            Verdict::Undecided
        }
    }
}

/// The comparison: the rows, and the points of the input where a model covering the quantity
/// gives no value (the viscosity of the annulus model below gamma_h = 0.7).
pub(super) struct Comparison {
    pub(super) rows: Vec<Row>,
    pub(super) undefined: BTreeSet<(Model, Quantity, Particle, Key)>,
    pub(super) gamma_h: BTreeMap<Particle, f64>,
}

pub(super) fn compare(precise: &Precise) -> Result<Comparison> {
    let mut gamma_h = BTreeMap::new();
    for &(particle, _, _) in precise.keys() {
        if let std::collections::btree_map::Entry::Vacant(e) = gamma_h.entry(particle) {
            e.insert(
                hydrodynamic_ratio(particle.gamma(), particle.y()).with_context(|| {
                    format!(
                        "the hydrodynamic radius of gamma = {}, y = {}",
                        particle.gamma(),
                        particle.y()
                    )
                })?,
            );
        }
    }
    let points: BTreeSet<(Particle, Key)> = precise.keys().map(|&(p, phi, _)| (p, phi)).collect();
    let mut rows = Vec::new();
    let mut undefined = BTreeSet::new();
    for model in MODELS {
        for &quantity in model.quantities() {
            for &(particle, phi) in &points {
                let Some(&ours) = precise.get(&(particle, phi, quantity)) else {
                    continue;
                };
                let eta_ours = precise
                    .get(&(particle, phi, Quantity::Eta))
                    .map(|m| m.value);
                if model == Model::StokesEinstein && eta_ours.is_none() {
                    continue;
                }
                let prediction = model
                    .predict(particle.gamma(), particle.y(), phi.0, eta_ours)
                    .with_context(|| {
                        format!(
                            "model {} at gamma = {}, y = {}, phi = {}",
                            model.slug(),
                            particle.gamma(),
                            particle.y(),
                            phi.0
                        )
                    })?;
                match prediction.get(quantity) {
                    Some(value) => rows.push(Row {
                        model,
                        quantity,
                        particle,
                        phi: phi.0,
                        gamma_h: gamma_h[&particle],
                        value,
                        ours,
                    }),
                    None => {
                        undefined.insert((model, quantity, particle, phi));
                    }
                }
            }
        }
    }
    Ok(Comparison {
        rows,
        undefined,
        gamma_h,
    })
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(String::new, |v| format!("{v:.digits$}"))
}

pub(super) fn models_csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "model,quantity,y,gamma,phi,gamma_h,model_value,ours,ours_total,published,\
relative_error,relative_error_published,within_1pct,within_5pct\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{},{:.6},{},{},{}",
            r.model.slug(),
            r.quantity.name(),
            r.particle.y(),
            r.particle.gamma(),
            r.phi,
            r.gamma_h,
            r.value,
            r.ours.value,
            r.ours.total,
            opt(r.ours.published, 6),
            r.relative_error(),
            opt(r.relative_error_published(), 6),
            r.verdict(BANDS[0]).csv(),
            r.verdict(BANDS[1]).csv(),
        );
    }
    s
}
