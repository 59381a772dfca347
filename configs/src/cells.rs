//! Cell list for the periodic cube: cells of edge >= 2 (the contact distance), so every sphere
//! that can overlap a point lies in the 27 cells around it.
//!
//! Each cell holds up to `cap` members in flat arrays, with a copy of their coordinates, so the
//! overlap scan reads contiguous memory; `cap` grows (by a rebuild) if a cell ever fills.

/// Cell list over `m^3` cells of a cube of edge `l`, `m >= 3`.
pub(crate) struct Cells {
    m: usize,
    inv_side: f64,
    /// The 27 cells around each cell, its own first (most overlaps are found there).
    neighbours: Vec<u32>,
    cap: usize,
    count: Vec<u32>,
    slot_id: Vec<u32>,
    slot_pos: Vec<[f64; 3]>,
    cell_of: Vec<u32>,
    slot_of: Vec<u32>,
}

impl Cells {
    /// A cell list for these positions, or `None` when the box is too small for three cells of
    /// edge 2 per side (the caller then compares all pairs).
    pub(crate) fn build(positions: &[[f64; 3]], l: f64) -> Option<Cells> {
        let by_contact = (l / 2.0).floor();
        if by_contact.is_nan() || by_contact < 3.0 {
            return None;
        }
        // More cells than about 2 per sphere only costs memory (dilute, huge boxes).
        let mut limit = 3usize;
        while limit * limit * limit < 2 * positions.len() {
            limit += 1;
        }
        let m = (by_contact as usize).min(limit);
        let mut neighbours = Vec::with_capacity(m * m * m * 27);
        for cx in 0..m {
            for cy in 0..m {
                for cz in 0..m {
                    for dx in [0, 1, m - 1] {
                        for dy in [0, 1, m - 1] {
                            for dz in [0, 1, m - 1] {
                                let c = ((cx + dx) % m * m + (cy + dy) % m) * m + (cz + dz) % m;
                                neighbours.push(c as u32);
                            }
                        }
                    }
                }
            }
        }
        let mut cells = Cells {
            m,
            inv_side: m as f64 / l,
            neighbours,
            cap: 0,
            count: Vec::new(),
            slot_id: Vec::new(),
            slot_pos: Vec::new(),
            cell_of: vec![0; positions.len()],
            slot_of: vec![0; positions.len()],
        };
        cells.fill(positions, 8);
        Some(cells)
    }

    /// Re-bins all positions with room for at least `min_cap` members per cell.
    fn fill(&mut self, positions: &[[f64; 3]], min_cap: usize) {
        let cells = self.m * self.m * self.m;
        let mut count = vec![0u32; cells];
        for (i, p) in positions.iter().enumerate() {
            let c = self.cell_index(p);
            self.cell_of[i] = c as u32;
            count[c] += 1;
        }
        let cap = (*count.iter().max().unwrap_or(&0) as usize + 2).max(min_cap);
        self.cap = cap;
        self.count = vec![0; cells];
        self.slot_id = vec![0; cells * cap];
        self.slot_pos = vec![[0.0; 3]; cells * cap];
        for (i, p) in positions.iter().enumerate() {
            let c = self.cell_of[i] as usize;
            let s = self.count[c] as usize;
            self.slot_id[c * cap + s] = i as u32;
            self.slot_pos[c * cap + s] = *p;
            self.slot_of[i] = s as u32;
            self.count[c] += 1;
        }
    }

    #[inline(always)]
    fn axis(&self, x: f64) -> usize {
        // Rounding can put x * m / l at m for x just below l.
        ((x * self.inv_side) as usize).min(self.m - 1)
    }

    /// The cell that contains point `p` (coordinates in [0, l)).
    #[inline(always)]
    pub(crate) fn cell_index(&self, p: &[f64; 3]) -> usize {
        (self.axis(p[0]) * self.m + self.axis(p[1])) * self.m + self.axis(p[2])
    }

    /// The cell itself and 13 of its neighbours: one of each pair of opposite neighbours, so
    /// that visiting it for every cell meets every pair of adjacent cells once.
    #[inline(always)]
    pub(crate) fn half_around(&self, c: usize) -> impl Iterator<Item = u32> + '_ {
        // `around` index is 9 a + 3 b + d with a, b, d in {0, 1, 2} for offsets {0, +1, -1}
        // (x slowest). Kept: (0,0,0) and the offsets whose first non-zero component is +1.
        const HALF: [usize; 14] = [0, 1, 3, 4, 5, 9, 10, 11, 12, 13, 14, 15, 16, 17];
        HALF.iter().map(move |&k| self.neighbours[c * 27 + k])
    }

    /// Cells per side.
    #[inline(always)]
    pub(crate) fn per_side(&self) -> usize {
        self.m
    }

    /// Cell coordinate of `x` along one axis.
    #[inline(always)]
    pub(crate) fn axis_of(&self, x: f64) -> usize {
        self.axis(x)
    }

    /// Edge of one cell.
    #[inline(always)]
    pub(crate) fn side(&self) -> f64 {
        1.0 / self.inv_side
    }

    /// Number of cells.
    pub(crate) fn len(&self) -> usize {
        self.count.len()
    }

    /// Ids and positions of the members of cell `c`.
    #[inline(always)]
    pub(crate) fn members(&self, c: u32) -> (&[u32], &[[f64; 3]]) {
        let start = c as usize * self.cap;
        let end = start + self.count[c as usize] as usize;
        (&self.slot_id[start..end], &self.slot_pos[start..end])
    }

    /// Records that sphere `i` moved to `p`; `positions` (already updated) is used for a rebuild
    /// when the destination cell is full.
    #[inline]
    pub(crate) fn relocate(&mut self, i: usize, p: &[f64; 3], positions: &[[f64; 3]]) {
        let from = self.cell_of[i] as usize;
        let to = self.cell_index(p);
        let cap = self.cap;
        if from == to {
            self.slot_pos[from * cap + self.slot_of[i] as usize] = *p;
            return;
        }
        if self.count[to] as usize == cap {
            self.fill(positions, cap + 4);
            return;
        }
        // Remove from the old cell by moving its last member into the hole.
        let hole = self.slot_of[i] as usize;
        let last = self.count[from] as usize - 1;
        if hole != last {
            let moved = self.slot_id[from * cap + last];
            self.slot_id[from * cap + hole] = moved;
            self.slot_pos[from * cap + hole] = self.slot_pos[from * cap + last];
            self.slot_of[moved as usize] = hole as u32;
        }
        self.count[from] -= 1;
        let s = self.count[to] as usize;
        self.slot_id[to * cap + s] = i as u32;
        self.slot_pos[to * cap + s] = *p;
        self.slot_of[i] = s as u32;
        self.cell_of[i] = to as u32;
        self.count[to] += 1;
    }
}
