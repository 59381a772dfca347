//! Metropolis Monte Carlo of hard spheres in a periodic cube: single-sphere displacement
//! moves, overlap tests through a cell list (or all pairs in tiny boxes), and the box
//! rescaling used for compression.
use rand_chacha::ChaCha8Rng;

use crate::cells::Cells;
use crate::geometry::{dist2_periodic, wrap};
use crate::rng::uniform;

/// Squared contact distance of two unit spheres.
const CONTACT2: f64 = 4.0;

/// A hard-sphere Markov chain: positions in [0, L)^3, a fixed maximum displacement, and the
/// random stream that drives it.
///
/// One sweep visits spheres 0, 1, …, N-1 in order; each visit draws three uniforms u_x, u_y,
/// u_z ([`crate::rng::uniform`]) and proposes `r + step * (2u - 1)` (wrapped into the box),
/// accepted if and only if it overlaps no other sphere (`|r_ij|^2 >= 4`, minimum image). Every
/// single-sphere update leaves the uniform distribution over non-overlapping states invariant,
/// so the ordered sweep does too.
pub struct Chain {
    pos: Vec<[f64; 3]>,
    l: f64,
    half: f64,
    step: f64,
    cells: Option<Cells>,
    rng: ChaCha8Rng,
    sweeps: u64,
}

impl Chain {
    /// A chain from non-overlapping positions in [0, l)^3 (not checked here).
    pub(crate) fn new(pos: Vec<[f64; 3]>, l: f64, step: f64, rng: ChaCha8Rng) -> Chain {
        let cells = Cells::build(&pos, l);
        Chain {
            pos,
            l,
            half: 0.5 * l,
            step,
            cells,
            rng,
            sweeps: 0,
        }
    }

    /// Sphere centres, units of b, in [0, L)^3.
    pub fn positions(&self) -> &[[f64; 3]] {
        &self.pos
    }

    /// Current cube edge.
    pub fn box_length(&self) -> f64 {
        self.l
    }

    /// Maximum displacement per Cartesian component.
    pub fn step(&self) -> f64 {
        self.step
    }

    /// Sweeps done since the chain was created.
    pub fn sweeps(&self) -> u64 {
        self.sweeps
    }

    pub(crate) fn set_step(&mut self, step: f64) {
        self.step = step;
    }

    /// Whether a sphere at `p` would overlap any sphere other than `skip`.
    #[inline]
    fn overlaps(&self, skip: usize, p: &[f64; 3]) -> bool {
        match &self.cells {
            Some(cells) => {
                // Per axis and neighbour offset (0, +1, -1): the cell coordinate, the image
                // shift of its members (+-L across the boundary) and the gap from p to that
                // slab of cells. Cells whose gap is >= 2 cannot hold an overlapping sphere and
                // are skipped; the shift replaces a minimum-image test per pair.
                let m = cells.per_side();
                let side = cells.side();
                let mut idx = [[0usize; 3]; 3];
                let mut pp = [[0.0f64; 3]; 3];
                let mut gap2 = [[0.0f64; 3]; 3];
                for a in 0..3 {
                    let c = cells.axis_of(p[a]);
                    let lo = p[a] - c as f64 * side;
                    let hi = (c + 1) as f64 * side - p[a];
                    // Cell assignment rounds; a 1e-9 allowance keeps the skip conservative.
                    let g = |x: f64| {
                        let y = (x - 1e-9).max(0.0);
                        y * y
                    };
                    idx[a] = [
                        c,
                        if c + 1 == m { 0 } else { c + 1 },
                        if c == 0 { m - 1 } else { c - 1 },
                    ];
                    pp[a] = [
                        p[a],
                        if c + 1 == m { p[a] - self.l } else { p[a] },
                        if c == 0 { p[a] + self.l } else { p[a] },
                    ];
                    gap2[a] = [0.0, g(hi), g(lo)];
                }
                for a in 0..3 {
                    for b in 0..3 {
                        let gab = gap2[0][a] + gap2[1][b];
                        if gab >= CONTACT2 {
                            continue;
                        }
                        for d in 0..3 {
                            if gab + gap2[2][d] >= CONTACT2 {
                                continue;
                            }
                            let c = (idx[0][a] * m + idx[1][b]) * m + idx[2][d];
                            let (x, y, z) = (pp[0][a], pp[1][b], pp[2][d]);
                            let (ids, ps) = cells.members(c as u32);
                            for (&j, q) in ids.iter().zip(ps) {
                                let (dx, dy, dz) = (x - q[0], y - q[1], z - q[2]);
                                if dx * dx + dy * dy + dz * dz < CONTACT2 && j as usize != skip {
                                    return true;
                                }
                            }
                        }
                    }
                }
                false
            }
            None => self
                .pos
                .iter()
                .enumerate()
                .any(|(j, q)| j != skip && dist2_periodic(p, q, self.l, self.half) < CONTACT2),
        }
    }

    /// One sweep (N trial moves); returns the number accepted.
    pub fn sweep(&mut self) -> usize {
        let mut accepted = 0;
        for i in 0..self.pos.len() {
            let old = self.pos[i];
            let mut new = [0.0; 3];
            for (a, x) in new.iter_mut().enumerate() {
                let u = uniform(&mut self.rng);
                *x = wrap(old[a] + self.step * (2.0 * u - 1.0), self.l);
            }
            if !self.overlaps(i, &new) {
                self.pos[i] = new;
                if let Some(cells) = &mut self.cells {
                    cells.relocate(i, &new, &self.pos);
                }
                accepted += 1;
            }
        }
        self.sweeps += 1;
        accepted
    }

    /// Smallest squared minimum-image distance between two spheres (infinity for N < 2).
    pub fn min_dist2(&self) -> f64 {
        let mut best = f64::INFINITY;
        match &self.cells {
            Some(cells) => {
                for c in 0..cells.len() {
                    let (ids, ps) = cells.members(c as u32);
                    for (a, p) in ps.iter().enumerate() {
                        for q in &ps[a + 1..] {
                            best = best.min(dist2_periodic(p, q, self.l, self.half));
                        }
                    }
                    let _ = ids;
                    for c2 in cells.half_around(c).skip(1) {
                        let (_, qs) = cells.members(c2);
                        for p in ps {
                            for q in qs {
                                best = best.min(dist2_periodic(p, q, self.l, self.half));
                            }
                        }
                    }
                }
            }
            None => {
                for i in 0..self.pos.len() {
                    for j in i + 1..self.pos.len() {
                        best = best.min(dist2_periodic(
                            &self.pos[i],
                            &self.pos[j],
                            self.l,
                            self.half,
                        ));
                    }
                }
            }
        }
        best
    }

    /// Scales the box to edge `new_l` and all positions with it. The caller guarantees that
    /// the scaled minimum distance stays >= 2 (with margin for rounding).
    pub(crate) fn rescale(&mut self, new_l: f64) {
        let f = new_l / self.l;
        for p in &mut self.pos {
            for x in p.iter_mut() {
                *x = wrap(*x * f, new_l);
            }
        }
        self.l = new_l;
        self.half = 0.5 * new_l;
        // The cell grid depends on L; rebuilding is O(N), as cheap as the sweep before it.
        self.cells = Cells::build(&self.pos, new_l);
    }

    pub(crate) fn into_positions(self) -> Vec<[f64; 3]> {
        self.pos
    }
}
