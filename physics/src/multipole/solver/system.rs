//! The bordered system of one configuration: assembled, factored in place by Cholesky, and
//! projected onto the mobility, the friction, the grand resistance and the strain problem.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    LltRegularization, cholesky_in_place, cholesky_in_place_scratch,
};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Mat, MatMut, MatRef, Par};

use super::assembly::{Green, Operator, assemble};
use super::layout::Layout;
use super::types::{Boundary, GrandResistance, SolveOptions, inverse_spd};
use crate::multipole::basis::{block_size, has_stresslets, index, q_tensors};
use crate::multipole::error::SolveError;
use crate::multipole::matrix_pool;
use crate::multipole::periodic_setup::cache::shared_setup;
use crate::multipole::scaling::{SqrtBlock, apply_sqrt, rigid_motion_basis, sqrt_blocks};
use crate::single_particle::Coefficients;

/// The bordered system of one configuration, assembled and then factored in place: `M`
/// (lower triangle, column-major with a padded leading dimension) bordered by the strain
/// fields `E`.
pub(super) struct System {
    np: usize,
    order: usize,
    sqrt: Vec<SqrtBlock>,
    layout: Layout,
    data: Vec<f64>,
    /// The rows of `M` of the sampled particles, kept before the factor overwrites them (for
    /// the residual).
    sample: Vec<usize>,
    sampled_rows: Vec<f64>,
    /// The strain fields (`c_{2k2} = 1` on every particle, strain k in column k) in the
    /// trailing rows from `tail2` on (the l = 2 rows).
    e: Mat<f64>,
    tail2: usize,
    /// `Lambda` of a unit translation and of a unit rotation ([`rigid_motion_scales`]).
    lambda_u: f64,
    lambda_o: f64,
    pub(super) seconds_ewald_setup: f64,
}

/// What the factor gives about the rigid motions.
pub(super) struct RigidProjections {
    /// `mu ~ Lambda^-1 L_R L_R^T Lambda^-1` (6N x 6N, both triangles), before the unit
    /// normalization of the module docs.
    pub(super) mobility: Mat<f64>,
    pub(super) friction: Option<Mat<f64>>,
    pub(super) grand: Option<GrandResistance>,
    pub(super) condition_estimate: f64,
}

/// The response to the imposed strains of force- and torque-free particles.
pub(super) struct StrainResponse {
    pub(super) stresslets: Vec<Vec<[f64; 9]>>,
    pub(super) viscosity_per_particle: Option<f64>,
    pub(super) residual: f64,
}

impl System {
    /// Assembles `M` and its border for `positions` at `order` (the request already checked).
    pub(super) fn assemble(
        positions: &[[f64; 3]],
        boundary: &Boundary,
        coefficients: &Coefficients,
        order: usize,
    ) -> Result<System, SolveError> {
        let sqrt = rigid_motion_basis(&sqrt_blocks(coefficients, order)?)?;
        let mut seconds_ewald_setup = 0.0;
        let green = match *boundary {
            Boundary::Unbounded => Green::Unbounded,
            Boundary::Periodic {
                box_length,
                tolerance,
            } => {
                let t_ewald = std::time::Instant::now();
                let (setup, _built) = shared_setup(box_length, order, tolerance);
                seconds_ewald_setup = t_ewald.elapsed().as_secs_f64();
                let plan = setup.green_plan().scaled(&sqrt, order);
                let phases = setup.phases(positions);
                Green::Periodic {
                    setup,
                    plan,
                    phases,
                }
            }
        };
        let op = Operator {
            sqrt: &sqrt,
            order,
            green,
        };
        let np = positions.len();
        let layout = Layout::new(np, order);
        let mut data = matrix_pool::take(
            matrix_pool::Kind::Matrix,
            layout.leading_dimension() * layout.stored(),
        );
        let sample = residual_sample(np);
        let sampled_rows = assemble(positions, &op, &layout, &sample, &mut data);
        let tail2 = if has_stresslets(order) {
            layout.start_of(2)
        } else {
            layout.rigid_start()
        };
        let (lambda_u, lambda_o) = rigid_motion_scales(&sqrt, order);
        let mut system = System {
            np,
            order,
            sqrt,
            e: Mat::<f64>::zeros(layout.n() - tail2, 5),
            layout,
            data,
            sample,
            sampled_rows,
            tail2,
            lambda_u,
            lambda_o,
            seconds_ewald_setup,
        };
        if has_stresslets(order) {
            let mut e = Mat::<f64>::zeros(system.layout.n() - tail2, 5);
            for p in 0..np {
                for k in 0..5 {
                    system.scatter_strain(p, k, &mut e, k);
                }
            }
            write_border(&mut system.data, &system.layout, &e, tail2);
            system.e = e;
        }
        Ok(system)
    }

    /// Writes the (scaled) unit strain `k` of particle `p` into column `col` of `out`, whose
    /// rows are the trailing rows from `tail2`.
    fn scatter_strain(&self, p: usize, k: usize, out: &mut Mat<f64>, col: usize) {
        let mut block = vec![0.0; self.layout.nb];
        block[index(2, k as i32 - 2, 2)] = 1.0;
        apply_sqrt(&mut block, &self.sqrt, self.order);
        for (q, v) in block.iter().enumerate() {
            if *v != 0.0 {
                out[(self.layout.global(p, q) - self.tail2, col)] = *v;
            }
        }
    }

    /// Cholesky in place (lower triangle) of M bordered by E: `[[M, E], [E^T, D]] =
    /// [[L, 0], [(L^-1 E)^T, *]] [[L, 0], [(L^-1 E)^T, *]]^T`, so the factor's last rows are
    /// `(L^-1 E)^T`, for 5 more rows of factorization instead of a triangular solve.
    pub(super) fn factor(&mut self) -> Result<(), SolveError> {
        let (stored, ld) = (self.layout.stored(), self.layout.leading_dimension());
        let par = Par::rayon(0);
        let a = MatMut::from_column_major_slice_with_stride_mut(&mut self.data, stored, stored, ld);
        let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
            stored,
            par,
            Default::default(),
        ));
        let stack = MemStack::new(&mut mem);
        cholesky_in_place(
            a,
            LltRegularization::default(),
            par,
            stack,
            Default::default(),
        )
        .map_err(|e| SolveError::NotPositiveDefinite {
            pivot: match e {
                faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index } => index,
            },
        })?;
        Ok(())
    }

    /// The whole factor `[[L, 0], [(L^-1 E)^T, *]]`.
    fn factor_all(&self) -> MatRef<'_, f64> {
        let (stored, ld) = (self.layout.stored(), self.layout.leading_dimension());
        MatRef::from_column_major_slice_with_stride(&self.data, stored, stored, ld)
    }

    /// The rigid-motion scale of unknown `r` (`Lambda`, diagonal: `Z^(1/2) c` of a unit U or
    /// Omega, turned).
    fn lambda(&self, r: usize) -> f64 {
        if r % 6 < 3 {
            self.lambda_u
        } else {
            self.lambda_o
        }
    }

    /// `X^T M^-1` of trailing-row fields `m` (rows from `tail2`): `Lambda L_R^-T (L^-1 m)_R`.
    fn rigid_rows(&self, m: &Mat<f64>) -> Mat<f64> {
        let (n, nr) = (self.layout.n(), 6 * self.np);
        let rigid = self.layout.rigid_start();
        let l_rigid = self.factor_all().submatrix(rigid, rigid, nr, nr);
        let nt2 = n - self.tail2;
        let mut z = m.subrows(nt2 - nr, nr).to_owned();
        // faer's triangular solves with a few right-hand sides run faster on one thread (about
        // at n = 1536, 5 columns: 0.77 ms against 1.16 ms on two).
        let par = if m.ncols() > 5 {
            Par::rayon(0)
        } else {
            Par::Seq
        };
        solve_upper_triangular_in_place(l_rigid.transpose(), z.as_mut(), par);
        Mat::<f64>::from_fn(nr, m.ncols(), |r_, c| self.lambda(r_) * z[(r_, c)])
    }

    /// The mobility and, as asked, the friction and the grand resistance, all from the
    /// factor.
    pub(super) fn rigid_projections(
        &self,
        options: SolveOptions,
    ) -> Result<RigidProjections, SolveError> {
        let (n, nr) = (self.layout.n(), 6 * self.np);
        let (rigid, tail2) = (self.layout.rigid_start(), self.tail2);
        let nt2 = n - tail2;
        let par = Par::rayon(0);
        let l_all = self.factor_all();
        let l_factor = l_all.submatrix(0, 0, n, n);
        let (mut lmin, mut lmax) = (f64::INFINITY, 0.0f64);
        for k in 0..n {
            let v = l_factor[(k, k)];
            lmin = lmin.min(v);
            lmax = lmax.max(v);
        }
        let condition_estimate = (lmax / lmin).powi(2);
        let l_rigid = l_factor.submatrix(rigid, rigid, nr, nr);
        // The friction is X^T M^-1 X = Lambda (L_R L_R^T)^-1 Lambda; its inverse, the
        // mobility, is a triangular product.
        let mobility = {
            use faer::linalg::matmul::triangular::{BlockStructure, matmul};
            let mut m = Mat::<f64>::zeros(nr, nr);
            matmul(
                m.as_mut(),
                BlockStructure::TriangularLower,
                faer::Accum::Replace,
                l_rigid,
                BlockStructure::TriangularLower,
                l_rigid.transpose(),
                BlockStructure::TriangularUpper,
                1.0,
                par,
            );
            // Only the lower triangle is formed (the product is symmetric).
            let inv: Vec<f64> = (0..nr).map(|r_| 1.0 / self.lambda(r_)).collect();
            for c in 0..nr {
                let col = m.col_as_slice_mut(c);
                for r_ in c..nr {
                    col[r_] *= inv[r_] * inv[c];
                }
            }
            for c in 0..nr {
                for r_ in 0..c {
                    m[(r_, c)] = m[(c, r_)];
                }
            }
            m
        };
        let keep_grand = options.keep_grand && has_stresslets(self.order);
        // The friction itself (force and torque on the fluid per unit velocity) only where
        // the pair corrections are added to it or the grand resistance is kept.
        let friction = if keep_grand || options.keep_friction {
            Some(inverse_spd(&mobility)?)
        } else {
            None
        };
        let grand = if keep_grand {
            // Strain k on particle p alone: column 5p + k.
            let mut e_full = Mat::<f64>::zeros(nt2, 5 * self.np);
            for p in 0..self.np {
                for k in 0..5 {
                    self.scatter_strain(p, k, &mut e_full, 5 * p + k);
                }
            }
            let l_tail2 = l_factor.submatrix(tail2, tail2, nt2, nt2);
            solve_lower_triangular_in_place(l_tail2, e_full.as_mut(), par);
            let ue = self.rigid_rows(&e_full);
            let ee: Mat<f64> = e_full.transpose() * &e_full;
            Some(GrandResistance {
                uu: friction
                    .clone()
                    .expect("computed with the grand resistance"),
                ue,
                ee,
            })
        } else {
            None
        };
        Ok(RigidProjections {
            mobility,
            friction,
            grand,
            condition_estimate,
        })
    }

    /// The stresslets of force- and torque-free particles in each unit strain (zero, and no
    /// viscosity, unless `stresslets`: the caller takes them from elsewhere), and the residual
    /// of those solves (at order 1, of a uniform translation instead).
    pub(super) fn strain_response(
        &self,
        rigid: &RigidProjections,
        stresslets: bool,
    ) -> StrainResponse {
        let (np, order, nb) = (self.np, self.order, self.layout.nb);
        if !has_stresslets(order) {
            return self.no_strain_response();
        }
        let (n, nr) = (self.layout.n(), 6 * np);
        let (rigid_start, tail2) = (self.layout.rigid_start(), self.tail2);
        let nt2 = n - tail2;
        let thin = Par::Seq;
        let l_all = self.factor_all();
        let l_factor = l_all.submatrix(0, 0, n, n);
        let l_rigid = l_factor.submatrix(rigid_start, rigid_start, nr, nr);
        // `L^-1 e` in the trailing rows, from the factor's border, and `X^T M^-1 e`.
        let ye: Mat<f64> = l_all.submatrix(n, tail2, 5, nt2).transpose().to_owned();
        let coupling = self.rigid_rows(&ye);
        // Rigid velocities that make the particles force- and torque-free in the strains.
        let mut q = Mat::<f64>::zeros(nr, 5);
        faer::linalg::matmul::matmul(
            q.as_mut(),
            faer::Accum::Replace,
            rigid.mobility.as_ref(),
            coupling.as_ref(),
            1.0,
            thin,
        );
        // Full solves of the strain problems, M m~ = Z^(1/2)(c_rig(q) - c_ext) = X q - e:
        // forward L^-1 (X q - e) = [0; L_R^-1 Lambda q] - ye, as X q lives in the rigid rows
        // alone; then backward over everything.
        let lq = Mat::<f64>::from_fn(nr, 5, |r_, c| self.lambda(r_) * q[(r_, c)]);
        let mut b_full = Mat::<f64>::zeros(n, 5);
        {
            let mut rows = b_full.as_mut().submatrix_mut(tail2, 0, nt2, 5);
            rows -= &self.e;
            let mut rows = b_full.as_mut().submatrix_mut(rigid_start, 0, nr, 5);
            rows += &lq;
        }
        // Stored row-major (as the transpose of a 5 x n matrix): faer's solve with L^T
        // (row-major itself) is then a column-major solve, measured 0.58 ms against 1.10 ms
        // at n = 1536.
        let mut sol_t = Mat::<f64>::zeros(5, n);
        {
            let mut sol = sol_t.as_mut().transpose_mut();
            let mut yq = lq.clone();
            solve_lower_triangular_in_place(l_rigid, yq.as_mut(), thin);
            let mut rows = sol.as_mut().submatrix_mut(tail2, 0, nt2, 5);
            rows -= &ye;
            let mut rows = sol.as_mut().submatrix_mut(rigid_start, 0, nr, 5);
            rows += &yq;
            solve_upper_triangular_in_place(l_factor.transpose(), sol, thin);
        }
        let sol = sol_t.transpose();
        let residual = residual_of(
            &self.sampled_rows,
            &self.sample,
            &self.layout,
            sol,
            b_full.as_ref(),
        );
        if !stresslets {
            // The solves stay: their residual is the check of the factor.
            return StrainResponse {
                stresslets: self.zero_stresslets(),
                viscosity_per_particle: None,
                residual,
            };
        }

        // Stresslets: m = Z^(1/2) x; S_f = (4pi/15) sum_k m_{2k2} Q_k, in units of (20/3) pi.
        // Only the l = 2 entries are read, where the turned Z^(1/2) is Z^(1/2) itself.
        let qs = q_tensors();
        let mut stresslets = self.zero_stresslets();
        let mut total = 0.0;
        for (k, per_strain) in stresslets.iter_mut().enumerate() {
            for (p, s_out) in per_strain.iter_mut().enumerate() {
                let mut v: Vec<f64> = (0..nb)
                    .map(|qq| sol[(self.layout.global(p, qq), k)])
                    .collect();
                apply_sqrt(&mut v, &self.sqrt, order);
                for (kp, qt) in qs.iter().enumerate() {
                    let mk = v[index(2, kp as i32 - 2, 2)];
                    for c in 0..9 {
                        s_out[c] += (4.0 * std::f64::consts::PI / 15.0) * mk * qt[c]
                            / (20.0 * std::f64::consts::PI / 3.0);
                    }
                }
                total += v[index(2, k as i32 - 2, 2)];
            }
        }
        // sum_k S:E_k = sum_k m_{2k2}; E_k:E_k = 15/(2 pi); isolated hard sphere: m = -50.
        StrainResponse {
            stresslets,
            viscosity_per_particle: Some(-total / (5.0 * np as f64 * 50.0)),
            residual,
        }
    }

    /// No strain problem (order 1): zero stresslets, no viscosity, and the residual of a
    /// uniform translation as the check of the factor.
    fn no_strain_response(&self) -> StrainResponse {
        StrainResponse {
            stresslets: self.zero_stresslets(),
            viscosity_per_particle: None,
            residual: self.translation_residual(),
        }
    }

    /// Each of the 5 strains' stresslets of every particle, zero.
    fn zero_stresslets(&self) -> Vec<Vec<[f64; 9]>> {
        vec![vec![[0.0; 9]; self.np]; 5]
    }

    /// The residual of the solve of all particles translating along x.
    fn translation_residual(&self) -> f64 {
        let n = self.layout.n();
        let rigid_start = self.layout.rigid_start();
        let l_factor = self.factor_all().submatrix(0, 0, n, n);
        let lambda_u = self.lambda_u;
        let b1 = Mat::<f64>::from_fn(n, 1, |r_, _| {
            if r_ >= rigid_start && (r_ - rigid_start).is_multiple_of(6) {
                lambda_u
            } else {
                0.0
            }
        });
        let mut x1 = b1.clone();
        solve_lower_triangular_in_place(l_factor, x1.as_mut(), Par::Seq);
        solve_upper_triangular_in_place(l_factor.transpose(), x1.as_mut(), Par::Seq);
        residual_of(
            &self.sampled_rows,
            &self.sample,
            &self.layout,
            x1.as_ref(),
            b1.as_ref(),
        )
    }

    /// Returns the buffers to their pools.
    pub(super) fn release(self) {
        matrix_pool::give(matrix_pool::Kind::Matrix, self.data);
        matrix_pool::give(matrix_pool::Kind::Rows, self.sampled_rows);
    }
}

/// Writes the border of the stored matrix: rows `n..n + 5` hold `E^T` (zero outside the
/// l = 2 rows of `E`, which start at `tail2`), and the corner `D = delta I`, with `delta`
/// 1e10 times `|E|^2`: the corner of the factor is `D - E^T M^-1 E`, positive unless the
/// smallest eigenvalue of `M` is below 1e-10 (a matrix no solve can be trusted with; the
/// Cholesky then reports a pivot at or beyond `n`).
fn write_border(data: &mut [f64], layout: &Layout, e: &Mat<f64>, tail2: usize) {
    let (n, ld, border) = (layout.n(), layout.leading_dimension(), layout.border);
    for c in 0..n {
        data[c * ld + n..c * ld + n + border].fill(0.0);
    }
    let mut norm2 = 0.0;
    for k in 0..border {
        for (r, v) in e.col_as_slice(k).iter().enumerate() {
            data[(tail2 + r) * ld + n + k] = *v;
            norm2 += v * v;
        }
    }
    let delta = 1e10 * norm2.max(f64::MIN_POSITIVE);
    for k in 0..border {
        let col = &mut data[(n + k) * ld + n..(n + k) * ld + n + border];
        col.fill(0.0);
        col[k] = delta;
    }
}

/// The diagonal of `Lambda` (the turned `Z^(1/2) c` of a unit translation, `c_{1m2}`
/// = sqrt(4 pi / 3), and of a unit rotation, `c_{1m1} = -sqrt(4 pi / 3)`): the same for every
/// particle and direction.
fn rigid_motion_scales(sqrt: &[SqrtBlock], order: usize) -> (f64, f64) {
    let unit = (4.0 * std::f64::consts::PI / 3.0).sqrt();
    let nb = block_size(order);
    let along = |rho: usize, val: f64| {
        let mut block = vec![0.0; nb];
        block[index(1, 0, rho)] = val;
        apply_sqrt(&mut block, sqrt, order);
        debug_assert!(
            block
                .iter()
                .enumerate()
                .all(|(q, v)| q == index(1, 0, rho) || *v == 0.0)
        );
        block[index(1, 0, rho)]
    };
    (along(2, unit), along(1, -unit))
}

/// Most particles whose rows enter the residual; beyond this they are sampled evenly.
pub const RESIDUAL_SAMPLE: usize = 8;

/// The particles whose rows enter the residual: all of them for small N, evenly spaced ones
/// otherwise.
fn residual_sample(np: usize) -> Vec<usize> {
    if np <= RESIDUAL_SAMPLE {
        (0..np).collect()
    } else {
        (0..RESIDUAL_SAMPLE)
            .map(|k| k * np / RESIDUAL_SAMPLE)
            .collect()
    }
}

/// `max_k |M x_k - b_k| / |b_k|` over the rows of the sampled particles ([`residual_sample`]),
/// with those rows of `M` kept from before the factorization: this checks the factor and the
/// solves against the matrix that was assembled, at the cost of a thin product.
fn residual_of(
    rows: &[f64],
    sample: &[usize],
    layout: &Layout,
    x: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
) -> f64 {
    let nb = layout.nb;
    let rows = MatRef::from_column_major_slice(rows, sample.len() * nb, layout.n());
    let prod: Mat<f64> = rows * x;
    let mut worst = 0.0f64;
    for c in 0..x.ncols() {
        let (mut num, mut den) = (0.0, 0.0);
        for r in 0..prod.nrows() {
            let bv = b[(layout.global(sample[r / nb], r % nb), c)];
            num += (prod[(r, c)] - bv).powi(2);
            den += bv * bv;
        }
        if den > 0.0 {
            worst = worst.max((num / den).sqrt());
        }
    }
    worst
}
