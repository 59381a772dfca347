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
