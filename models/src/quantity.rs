//! The transport coefficients the models predict, with their names.

/// A transport coefficient, normalized as in `csm-physics`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Quantity {
    /// `Dt/D0t`.
    Dt,
    /// `Dr/D0r`.
    Dr,
    /// `K = U/U0`.
    K,
    /// `eta_inf/eta0`.
    Eta,
}

impl Quantity {
    /// Every quantity, in table order.
    pub const ALL: [Quantity; 4] = [Quantity::Dt, Quantity::Dr, Quantity::K, Quantity::Eta];

    /// The quantity named by [`Quantity::name`], if any.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "Dt" => Some(Quantity::Dt),
            "Dr" => Some(Quantity::Dr),
            "K" => Some(Quantity::K),
            "eta" => Some(Quantity::Eta),
            _ => None,
        }
    }
    /// The short name of CSV columns and file names.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Dt => "Dt",
            Quantity::Dr => "Dr",
            Quantity::K => "K",
            Quantity::Eta => "eta",
        }
    }
    /// The key of the coefficient in the service's maps (`csm_shared::service::COEFFICIENTS`:
    /// job results, atlas estimates).
    pub fn key(self) -> &'static str {
        match self {
            Quantity::Dt => "dt",
            Quantity::Dr => "dr",
            Quantity::K => "k",
            Quantity::Eta => "eta",
        }
    }
    /// The name with its normalization, for titles.
    pub fn long_name(self) -> &'static str {
        match self {
            Quantity::Dt => "Dt/D0t",
            Quantity::Dr => "Dr/D0r",
            Quantity::K => "K = U/U0",
            Quantity::Eta => "eta_inf/eta0",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_keys_name_each_quantity_once() {
        for q in Quantity::ALL {
            assert_eq!(Quantity::parse(q.name()), Some(q));
            assert_eq!(q.key(), q.name().to_lowercase());
        }
    }
}
