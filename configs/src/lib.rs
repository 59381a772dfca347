//! Equilibrium hard-sphere configurations (in progress).
