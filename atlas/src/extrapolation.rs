//! Beyond the densest nodes: the atlas answers up to [`MAX_EXTRAPOLATION`] further in phi for
//! the coefficients of [`EXTRAPOLATED`], by a straight line in phi through its two densest
//! layers of each coefficient's ratio to its baseline (`baseline`), and reports as the error
//! of doing so the size of the line's own step: how far the answer moved from the baseline
//! times the ratio held at its densest value (the first term of an expansion kept, taken as
//! the measure of what the next one may hold).
//!
//! Both choices were made on the nodes alone (`examples/extrapolation_check.rs`: the atlas
//! rebuilt without its densest layers, extrapolating onto them; docs/atlas.md §2). The ratio
//! rather than the difference to the baseline halved eta_inf's miss; K is not extrapolated,
//! because its curvature in phi nearly tripled from the layer at 0.40 to the one at 0.45 and
//! no measure taken below the densest nodes bounded its miss there (it fell outside its
//! reported error at 20 of the 46 particles); and the reach is one layer spacing (0.05),
//! because 0.10 beyond the nodes Dt and eta_inf fell outside their reported errors at a third
//! of the particles.

/// How far beyond its densest nodes the atlas extrapolates in phi.
pub(crate) const MAX_EXTRAPOLATION: f64 = 0.05;

/// The densest volume fraction the atlas answers at all, by interpolation or extrapolation:
/// the densest a job computes (the configurations' bound), beyond which nothing could check
/// an answer.
pub(crate) const PHI_LIMIT: f64 = csm_configs::PHI_MAX;

/// The densest volume fraction answered when the nodes end at `phi_max` with `layers` covered
/// volume fractions besides phi = 0: a line needs two.
pub(crate) fn extrapolates_to(phi_max: f64, layers: usize) -> f64 {
    if layers < 2 {
        return phi_max;
    }
    // Rounded: 0.4 + 0.05 is 0.45000000000000007.
    let reach = ((phi_max + MAX_EXTRAPOLATION) * 1e9).round() / 1e9;
    reach.min(PHI_LIMIT).max(phi_max)
}

/// The coefficients the atlas extrapolates (K is not: module doc).
pub(crate) const EXTRAPOLATED: [&str; 3] = ["dt", "dr", "eta"];
