//! The comparison of the models, and of the atlas, with our precise values: one row per point
//! a rung predicts, its relative errors and verdicts, and `models.csv`.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use anyhow::{Context, Result};
use csm_atlas::Atlas;
use csm_models::{LAMBDA_V_MIN_GAMMA_H, MODELS, Model, Quantity, hydrodynamic_ratio};
use csm_shared::service::AtlasValue;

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

/// What a row sets beside our values: a closed form, or the atlas's interpolation of its
/// nodes (docs/atlas.md), the rung between the closed forms and a job.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum Rung {
    Closed(Model),
    Atlas,
}

/// Every rung, in output order: the closed forms, then the atlas.
pub(super) fn rungs() -> impl Iterator<Item = Rung> {
    MODELS
        .into_iter()
        .map(Rung::Closed)
        .chain(std::iter::once(Rung::Atlas))
}

impl Rung {
    /// The name in `models.csv` and in file names.
    pub(super) fn slug(self) -> &'static str {
        match self {
            Rung::Closed(m) => m.slug(),
            Rung::Atlas => "atlas",
        }
    }
    /// A one-line description, for titles.
    pub(super) fn title(self) -> &'static str {
        match self {
            Rung::Closed(m) => m.title(),
            Rung::Atlas => "The atlas (csm estimate: interpolated between its nodes)",
        }
    }
    /// The quantities the rung predicts.
    pub(super) fn quantities(self) -> &'static [Quantity] {
        match self {
            Rung::Closed(m) => m.quantities(),
            Rung::Atlas => &Quantity::ALL,
        }
    }
    /// Why a point has no value, for legends and the summary.
    pub(super) fn no_value(self) -> String {
        match self {
            Rung::Closed(_) => {
                format!("the model gives no value (gamma_h < {LAMBDA_V_MIN_GAMMA_H})")
            }
            Rung::Atlas => "they lie beyond the atlas's range in phi (a job computes them)".into(),
        }
    }
}

/// One compared point.
#[derive(Clone, Copy, Debug)]
pub(super) struct Row {
    pub(super) rung: Rung,
    pub(super) quantity: Quantity,
    pub(super) particle: Particle,
    pub(super) phi: f64,
    pub(super) gamma_h: f64,
    pub(super) value: f64,
    pub(super) ours: Measured,
    /// The atlas's answer, with its own total error (closed forms state none).
    pub(super) atlas: Option<AtlasValue>,
}

impl Row {
    pub(super) fn relative_error(&self) -> f64 {
        (self.value - self.ours.value) / self.ours.value
    }
    fn relative_error_published(&self) -> Option<f64> {
        self.ours.published.map(|p| (self.value - p) / p)
    }
    /// Whether the rung's own stated error covers its deviation from ours (combined with
    /// ours); `None` for a rung that states none.
    pub(super) fn agrees(&self) -> Option<bool> {
        self.atlas
            .map(|a| a.agrees_with(self.ours.value, self.ours.total))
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

/// The comparison: the rows, and the points of the input where a rung covering the quantity
/// gives no value (the viscosity of the annulus model below gamma_h = 0.7, the atlas beyond
/// its largest phi).
pub(super) struct Comparison {
    pub(super) rows: Vec<Row>,
    pub(super) undefined: BTreeSet<(Rung, Quantity, Particle, Key)>,
    pub(super) gamma_h: BTreeMap<Particle, f64>,
    /// The atlas compared, if any: its node count, largest phi and when it was written.
    pub(super) atlas: Option<csm_shared::service::AtlasInfo>,
}

pub(super) fn compare(precise: &Precise, atlas: Option<&Atlas>) -> Result<Comparison> {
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
                        rung: Rung::Closed(model),
                        quantity,
                        particle,
                        phi: phi.0,
                        gamma_h: gamma_h[&particle],
                        value,
                        ours,
                        atlas: None,
                    }),
                    None => {
                        undefined.insert((Rung::Closed(model), quantity, particle, phi));
                    }
                }
            }
        }
    }
    if let Some(atlas) = atlas {
        for &(particle, phi) in &points {
            let (gamma, y) = (particle.gamma(), particle.y());
            let estimate = if phi.0 <= atlas.info().phi_max {
                Some(atlas.estimate(gamma, y, phi.0, None).with_context(|| {
                    format!("the atlas at gamma = {gamma}, y = {y}, phi = {}", phi.0)
                })?)
            } else {
                None
            };
            for &quantity in Rung::Atlas.quantities() {
                let Some(&ours) = precise.get(&(particle, phi, quantity)) else {
                    continue;
                };
                let answer = estimate
                    .as_ref()
                    .and_then(|e| e.coefficients.get(quantity.key()));
                match answer {
                    Some(a) => rows.push(Row {
                        rung: Rung::Atlas,
                        quantity,
                        particle,
                        phi: phi.0,
                        gamma_h: gamma_h[&particle],
                        value: a.value,
                        ours,
                        atlas: Some(*a),
                    }),
                    None => {
                        undefined.insert((Rung::Atlas, quantity, particle, phi));
                    }
                }
            }
        }
    }
    Ok(Comparison {
        rows,
        undefined,
        gamma_h,
        atlas: atlas.map(|a| a.info().clone()),
    })
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(String::new, |v| format!("{v:.digits$}"))
}

pub(super) fn models_csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "model,quantity,y,gamma,phi,gamma_h,model_value,ours,ours_total,published,\
relative_error,relative_error_published,within_1pct,within_5pct,model_total,\
within_model_and_our_error\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{},{:.6},{},{},{},{},{}",
            r.rung.slug(),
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
            opt(r.atlas.map(|a| a.total), 6),
            r.agrees().map_or(String::new(), |w| w.to_string()),
        );
    }
    s
}
