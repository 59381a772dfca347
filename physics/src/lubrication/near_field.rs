//! The near-field theory of two equal hard spheres: the Jeffrey–Onishi power series (the
//! recurrences of JO sections 3-7, summed in the twin form that converges near contact) and the
//! exact bispherical-coordinate solutions of the axisymmetric motions.

use super::{
    CONTACT_CONSTANTS, G_XA, G_YA, G_YB, G_YC11, G_YC12, LubricationError, MAX_TERMS, MIN_TERMS,
    ResistanceFunctions, ZETA3, check_separation, near_contact_unchecked,
};

/// Coefficients `c_m`, `m = 0..=kmax`, of the JO series in `t = 2/s` at lambda = 1:
/// `X^A_11 = sum_even xa_m t^m`, `X^A_12 = -sum_odd xa_m t^m`, `Y^A_11 = sum_even ya_m t^m`,
/// `Y^A_12 = -sum_odd ya_m t^m`, `Y^B_11 = sum_odd yb_m t^m`, `Y^B_12 = -sum_even yb_m t^m`,
/// `Y^C_11 = sum_even yc_m t^m`, `Y^C_12 = sum_odd yc_m t^m`.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesCoefficients {
    pub xa: Vec<f64>,
    pub ya: Vec<f64>,
    pub yb: Vec<f64>,
    pub yc: Vec<f64>,
}

/// One family `P`, `Q` or `V` of recurrence coefficients `(n, p, q)` with `p + q <= kmax`.
/// Only `1 <= n <= p + 1` can be non-zero (every term of the recurrences carries an index
/// `p - n + 1 >= 0`), so just those are stored.
struct Table {
    kmax: usize,
    base: Vec<usize>,
    data: Vec<f64>,
}

impl Table {
    fn new(kmax: usize) -> Self {
        let mut base = vec![0; (kmax + 1) * (kmax + 1)];
        let mut len = 0;
        for p in 0..=kmax {
            for q in 0..=kmax - p {
                base[p * (kmax + 1) + q] = len;
                len += p + 1;
            }
        }
        Table {
            kmax,
            base,
            data: vec![0.0; len],
        }
    }
    /// The element `(n, p, q)`, zero outside the stored range (negative `p` or `q` included).
    #[inline]
    fn get(&self, n: usize, p: isize, q: isize) -> f64 {
        if p < 0 || q < 0 {
            return 0.0;
        }
        let (p, q) = (p as usize, q as usize);
        if n > p + 1 || p + q > self.kmax {
            return 0.0;
        }
        self.data[self.base[p * (self.kmax + 1) + q] + n - 1]
    }
    #[inline]
    fn set(&mut self, n: usize, p: usize, q: usize, v: f64) {
        let i = self.base[p * (self.kmax + 1) + q] + n - 1;
        self.data[i] = v;
    }
    /// `2^-k sum_{q=0..k} T(1, k - q, q)`: the lambda = 1 value of JO's `f_k(lambda)/(1+lambda)^k`
    /// (JO (3.15); Townsend eq (9)) divided by `2^k`, i.e. the coefficient of `t^k = (2/s)^k`.
    fn series(&self) -> Vec<f64> {
        (0..=self.kmax)
            .map(|k| {
                (0..=k)
                    .map(|q| self.get(1, (k - q) as isize, q as isize))
                    .sum::<f64>()
                    * 0.5f64.powi(k as i32)
            })
            .collect()
    }
}

/// Pascal's triangle as f64 (exact up to 2^53, within 1 ulp beyond; C(800, 400) ~ 1e240).
fn binomials(nmax: usize) -> Vec<Vec<f64>> {
    let mut c = vec![vec![0.0; nmax + 1]; nmax + 1];
    for n in 0..=nmax {
        c[n][0] = 1.0;
        for k in 1..=n {
            c[n][k] = c[n - 1][k - 1] + if k < n { c[n - 1][k] } else { 0.0 };
        }
    }
    c
}

/// `n x s` table of a coefficient of the recurrences (they depend on `n` and the summation
/// index `s` only, so they are computed once, not in the inner loop).
fn coefficient_table(kmax: usize, f: impl Fn(f64, f64) -> f64) -> Vec<Vec<f64>> {
    (0..=kmax + 1)
        .map(|n| {
            (0..=kmax + 1)
                .map(|s| {
                    if n == 0 || s == 0 {
                        0.0
                    } else {
                        f(n as f64, s as f64)
                    }
                })
                .collect()
        })
        .collect()
}

/// The X^A (axisymmetric translation) recurrences, JO (3.9)-(3.10) with `P_100 = V_100 = 1`,
/// in the corrected form of Townsend (2018) eqs (5)-(8): for `s = 1..=q`,
/// `P_npq = sum C(n+s, n) [n(2n+1)(2ns-n-s+2)/(2(n+1)(2s-1)(n+s)) P_s(q-s)(p-n+1)
///   - n(2n-1)/(2(n+1)) P_s(q-s)(p-n-1) - n(4n^2-1)/(2(n+1)(2s+1)) V_s(q-s-2)(p-n+1)]`,
/// `V_npq = P_npq - 2n/((n+1)(2n+3)) sum C(n+s, n) P_s(q-s)(p-n-1)`.
/// Every term has a lower `p + q`, so the tables fill in order of `p + q`.
fn recurrence_xa(kmax: usize, c: &[Vec<f64>]) -> Vec<f64> {
    let a1 = coefficient_table(kmax, |n, s| {
        c[(n + s) as usize][n as usize] * n * (2.0 * n + 1.0) * (2.0 * n * s - n - s + 2.0)
            / (2.0 * (n + 1.0) * (2.0 * s - 1.0) * (n + s))
    });
    let a2 = coefficient_table(kmax, |n, s| {
        c[(n + s) as usize][n as usize] * n * (2.0 * n - 1.0) / (2.0 * (n + 1.0))
    });
    let a3 = coefficient_table(kmax, |n, s| {
        c[(n + s) as usize][n as usize] * n * (4.0 * n * n - 1.0)
            / (2.0 * (n + 1.0) * (2.0 * s + 1.0))
    });
    let av = coefficient_table(kmax, |n, s| {
        c[(n + s) as usize][n as usize] * 2.0 * n / ((n + 1.0) * (2.0 * n + 3.0))
    });
    let mut pt = Table::new(kmax);
    let mut vt = Table::new(kmax);
    pt.set(1, 0, 0, 1.0);
    vt.set(1, 0, 0, 1.0);
    for w in 1..=kmax {
        for p in 0..=w {
            let q = w - p;
            for n in 1..=p + 1 {
                let (pi, qi, ni) = (p as isize, q as isize, n as isize);
                let (mut sp, mut sv) = (0.0, 0.0);
                // P_s(q-s)(.) vanishes for s > q - s + 1.
                for s in 1..=q.div_ceil(2) {
                    let si = s as isize;
                    let pm = pt.get(s, qi - si, pi - ni - 1);
                    sp += a1[n][s] * pt.get(s, qi - si, pi - ni + 1)
                        - a2[n][s] * pm
                        - a3[n][s] * vt.get(s, qi - si - 2, pi - ni + 1);
                    sv += av[n][s] * pm;
                }
                pt.set(n, p, q, sp);
                vt.set(n, p, q, sp - sv);
            }
        }
    }
    pt.series()
}

/// The Y recurrences (transverse translation and rotation, coupled P, Q, V): JO (4.6)-(4.11)
/// and (7.3)-(7.5), as corrected in Townsend (2018) eq (18): for `s = 1..=q`, with
/// `C = C(n+s, n+1)`,
/// `P_npq = sum C [(2n+1)/(2(n+1)) (3(n+s) - (ns+1)(2ns-s-n+2))/(s(n+s)(2s-1)) P_s(q-s)(p-n+1)
///   + n(2n-1)/(2(n+1)) P_s(q-s)(p-n-1) + n(4n^2-1)/(2(n+1)(2s+1)) V_s(q-s-2)(p-n+1)
///   - 2(4n^2-1)/(3(n+1)) Q_s(q-s-1)(p-n+1)]`,
/// `Q_npq = sum C [s/(n+1) Q_s(q-s-1)(p-n) - 3/(2ns(n+1)) P_s(q-s)(p-n)]`,
/// `V_npq = P_npq + 2n/((n+1)(2n+3)) sum C P_s(q-s)(p-n-1)`.
/// Translation (Y^A, Y^B) starts from `P_100 = V_100 = 1, Q_100 = 0`, rotation (Y^C) from
/// `P_100 = V_100 = 0, Q_100 = 1`. Returns the P and Q series.
fn recurrence_y(kmax: usize, c: &[Vec<f64>], p0: f64, q0: f64) -> (Vec<f64>, Vec<f64>) {
    let bin = |n: f64, s: f64| c[(n + s) as usize][n as usize + 1];
    let b1 = coefficient_table(kmax, |n, s| {
        bin(n, s) * (2.0 * n + 1.0) / (2.0 * (n + 1.0))
            * (3.0 * (n + s) - (n * s + 1.0) * (2.0 * n * s - s - n + 2.0))
            / (s * (n + s) * (2.0 * s - 1.0))
    });
    let b2 = coefficient_table(kmax, |n, s| {
        bin(n, s) * n * (2.0 * n - 1.0) / (2.0 * (n + 1.0))
    });
    let b3 = coefficient_table(kmax, |n, s| {
        bin(n, s) * n * (4.0 * n * n - 1.0) / (2.0 * (n + 1.0) * (2.0 * s + 1.0))
    });
    let b4 = coefficient_table(kmax, |n, s| {
        bin(n, s) * 2.0 * (4.0 * n * n - 1.0) / (3.0 * (n + 1.0))
    });
    let bq1 = coefficient_table(kmax, |n, s| bin(n, s) * s / (n + 1.0));
    let bq2 = coefficient_table(kmax, |n, s| bin(n, s) * 3.0 / (2.0 * n * s * (n + 1.0)));
    let bv = coefficient_table(kmax, |n, s| {
        bin(n, s) * 2.0 * n / ((n + 1.0) * (2.0 * n + 3.0))
    });
    let mut pt = Table::new(kmax);
    let mut qt = Table::new(kmax);
    let mut vt = Table::new(kmax);
    pt.set(1, 0, 0, p0);
    vt.set(1, 0, 0, p0);
    qt.set(1, 0, 0, q0);
    for w in 1..=kmax {
        for p in 0..=w {
            let q = w - p;
            for n in 1..=p + 1 {
                let (pi, qi, ni) = (p as isize, q as isize, n as isize);
                let (mut sp, mut sq, mut sv) = (0.0, 0.0, 0.0);
                for s in 1..=q.div_ceil(2) {
                    let si = s as isize;
                    let pm = pt.get(s, qi - si, pi - ni - 1);
                    sp += b1[n][s] * pt.get(s, qi - si, pi - ni + 1)
                        + b2[n][s] * pm
                        + b3[n][s] * vt.get(s, qi - si - 2, pi - ni + 1)
                        - b4[n][s] * qt.get(s, qi - si - 1, pi - ni + 1);
                    sq += bq1[n][s] * qt.get(s, qi - si - 1, pi - ni)
                        - bq2[n][s] * pt.get(s, qi - si, pi - ni);
                    sv += bv[n][s] * pm;
                }
                pt.set(n, p, q, sp);
                qt.set(n, p, q, sq);
                vt.set(n, p, q, sp + sv);
            }
        }
    }
    (pt.series(), qt.series())
}

/// The JO series coefficients up to `t^kmax` (see [`SeriesCoefficients`]); `kmax` in
/// `MIN_TERMS..=MAX_TERMS`. The cost grows like `kmax^4` (release: 0.07 s at 100, 0.5 s at
/// 150, 2 s at 200, 100 s and 0.7 GB at 400).
/// Y^B's series is twice the Q series of the translation problem (Townsend eq (21)), Y^C's the
/// Q series of the rotation problem (eq (29)).
pub fn series_coefficients(kmax: usize) -> Result<SeriesCoefficients, LubricationError> {
    if !(MIN_TERMS..=MAX_TERMS).contains(&kmax) {
        return Err(LubricationError::InvalidTerms(kmax));
    }
    let c = binomials(2 * kmax + 2);
    let xa = recurrence_xa(kmax, &c);
    let (ya, qa) = recurrence_y(kmax, &c, 1.0, 0.0);
    let (_, yc) = recurrence_y(kmax, &c, 0.0, 1.0);
    Ok(SeriesCoefficients {
        xa,
        ya,
        yb: qa.iter().map(|v| 2.0 * v).collect(),
        yc,
    })
}

/// Closed forms of `(sum t^m, sum (2/m) t^m, sum 4/(m(m+2)) t^m)`, `t = 2/s`, over the odd
/// `m >= 1` or the even `m >= 2`. Derived here from `4/(m(m+2)) = 2/m - 2/(m+2)`:
/// odd: `t/(1-t^2)`, `L = ln((1+t)/(1-t))`, `L (1 - 1/t^2) + 2/t`;
/// even: `t^2/(1-t^2)`, `L = -ln(1-t^2)`, `L (1 - 1/t^2) + 1`.
/// Written with `xi = s - 2` (exact in floating point) so that `1 - t = xi/s` keeps its digits
/// at contact, and `1 - 1/t^2 = -xi (s+2)/4`.
fn closed_sums(s: f64, odd: bool) -> (f64, f64, f64) {
    let xi = s - 2.0;
    let w = -xi * (s + 2.0) / 4.0;
    if odd {
        let l = ((s + 2.0) / xi).ln();
        (2.0 * s / (xi * (s + 2.0)), l, l * w + s)
    } else {
        let l = (s * s / (xi * (s + 2.0))).ln();
        (4.0 / (xi * (s + 2.0)), l, l * w + 1.0)
    }
}

/// The remainders `r_m = c_m - g1 - 2 g2/m + 4 g3/(m(m+2))` of one parity, `m >= 1` (odd) or
/// `m >= 2` (even).
fn remainders(c: &[f64], odd: bool, g: (f64, f64, f64)) -> impl Iterator<Item = (usize, f64)> + '_ {
    let start = if odd { 1 } else { 2 };
    (start..c.len()).step_by(2).map(move |m| {
        let mf = m as f64;
        (
            m,
            c[m] - g.0 - 2.0 * g.1 / mf + 4.0 * g.2 / (mf * (mf + 2.0)),
        )
    })
}

/// `sum_m c_m t^m` over one parity, rearranged as JO do so that it converges up to contact:
/// `c_0 + sum r_m t^m + g1 S1(t) + g2 S2(t) - g3 S3(t)` with the closed forms above. The closed
/// parts carry the `1/xi`, `ln xi` and `xi ln xi` singularities exactly; the remainders decay
/// like `m^-3` with a factor that oscillates in sign (checked at 60 digits for X^A up to
/// m = 100: a property of the series, not round-off), so truncation leaves about 7e-5 at
/// contact with 100 terms and much less away from it (`t^m` damps the tail).
fn twin_sum(c: &[f64], s: f64, odd: bool, g: (f64, f64, f64)) -> f64 {
    let t = 2.0 / s;
    if s > DIRECT_SUM_FROM {
        // Far from contact the plain series converges fast, and the closed forms would cancel.
        let start = if odd { 1 } else { 0 };
        return (start..c.len())
            .step_by(2)
            .map(|m| c[m] * t.powi(m as i32))
            .sum();
    }
    let (s1, s2, s3) = closed_sums(s, odd);
    let mut sum = if odd { 0.0 } else { c[0] };
    for (m, r) in remainders(c, odd, g) {
        sum += r * t.powi(m as i32);
    }
    sum + g.0 * s1 + g.1 * s2 - g.2 * s3
}

/// Above this centre distance the JO series are summed as they stand (t <= 1/2: 150 terms
/// reach 1e-45).
const DIRECT_SUM_FROM: f64 = 4.0;

/// The constants of the near-contact forms implied by a set of series coefficients: the
/// `t -> 1` limit of the twin form minus its singular terms. With `t = 1/(1 + xi/2)`:
/// even: `S1 = 1/xi - 1/4`, `S2 = ln(1/xi)`, `S3 = 1 - xi ln(1/xi)`; odd: `S1 = 1/xi + 1/4`,
/// `S2 = ln(1/xi) + 2 ln 2`, `S3 = 2 - xi ln(1/xi)`, all `+ O(xi)`. So the constant is
/// `c_0 - g1/4 - g3 + sum r_m` (even) or `g1/4 + 2 g2 ln 2 - 2 g3 + sum r_m` (odd), as in
/// Townsend eqs (14a), (15), (22), (23), (31), (32). Returned in the order of
/// [`NAMES`](super::NAMES) (X^C entries: the exact contact values).
pub fn contact_constants(c: &SeriesCoefficients) -> [f64; 10] {
    let k = |c: &[f64], odd: bool, g: (f64, f64, f64)| {
        let tail: f64 = remainders(c, odd, g).map(|(_, r)| r).sum();
        if odd {
            g.0 / 4.0 + 2.0 * g.1 * std::f64::consts::LN_2 - 2.0 * g.2 + tail
        } else {
            c[0] - g.0 / 4.0 - g.2 + tail
        }
    };
    [
        k(&c.xa, false, G_XA),
        k(&c.ya, false, G_YA),
        k(&c.yb, true, G_YB),
        7.0 * ZETA3 / 8.0,
        k(&c.yc, false, G_YC11),
        -k(&c.xa, true, G_XA),
        -k(&c.ya, true, G_YA),
        -k(&c.yb, false, G_YB),
        -ZETA3 / 8.0,
        k(&c.yc, true, G_YC12),
    ]
}

// ---------------------------------------------------------------------------------------------
// Exact bispherical-coordinate solutions (axisymmetric motions)
// ---------------------------------------------------------------------------------------------

/// Below this gap the bispherical sums (which need about `40/sqrt(xi)` terms) give way to the
/// near-contact forms, whose `O(xi)` error is then below 1e-7 absolute.
const BISPHERICAL_MIN_GAP: f64 = 1e-6;

/// `sum_n term(n)` until the terms are negligible (they decay like `exp(-2 n alpha)` or faster).
fn bispherical_sum(alpha: f64, term: impl Fn(f64) -> f64) -> f64 {
    let nmax = (40.0 / alpha).ceil() as usize + 10;
    let mut sum = 0.0;
    for n in 1..=nmax {
        let t = term(n as f64);
        sum += t;
        if t.abs() < 1e-18 * sum.abs() && n as f64 * alpha > 20.0 {
            break;
        }
    }
    sum
}

/// `sinh x - x` without cancellation (Taylor series below 1).
fn sinh_minus_x(x: f64) -> f64 {
    if x.abs() >= 1.0 {
        return x.sinh() - x;
    }
    let (x2, mut term, mut sum) = (x * x, x * x * x / 6.0, 0.0);
    for j in 1..12 {
        sum += term;
        term *= x2 / ((2 * j + 2) as f64 * (2 * j + 3) as f64);
    }
    sum
}

/// `cosh x - 1 - x^2/2` without cancellation (Taylor series below 1).
fn cosh_minus_quadratic(x: f64) -> f64 {
    if x.abs() >= 1.0 {
        return x.cosh() - 1.0 - 0.5 * x * x;
    }
    let (x2, mut term, mut sum) = (x * x, x.powi(4) / 24.0, 0.0);
    for j in 2..13 {
        sum += term;
        term *= x2 / ((2 * j + 1) as f64 * (2 * j + 2) as f64);
    }
    sum
}

/// `(X^A_11, X^A_12, X^C_11, X^C_12)` exact, from the bispherical solutions with
/// `cosh alpha = s/2`:
/// * co-translation along the line of centres, `X^A_11 + X^A_12` (Stimson & Jeffery, Proc. R.
///   Soc. A 111, 110 (1926)): `(4/3) sinh a sum n(n+1)/((2n-1)(2n+3)) [1 - (4 sinh^2((n+1/2)a)
///   - (2n+1)^2 sinh^2 a)/(2 sinh((2n+1)a) + (2n+1) sinh 2a)]`;
/// * approach, `X^A_11 - X^A_12`: a sphere moving towards a free (shear-free) plane, which is
///   the mid-plane of the symmetric squeeze (Brenner, Chem. Eng. Sci. 16, 242 (1961)):
///   `(4/3) sinh a sum n(n+1)/((2n-1)(2n+3)) [(4 cosh^2((n+1/2)a) + (2n+1)^2 sinh^2 a)/
///   (2 sinh((2n+1)a) - (2n+1) sinh 2a) - 1]`;
/// * rotation about the line of centres (Jeffery, Proc. London Math. Soc. 14, 327 (1915)):
///   counter-rotation sees a no-slip mid-plane, co-rotation a shear-free one, so
///   `X^C_11 -+ X^C_12 = sinh^3 a sum (+-1)^(n+1) csch^3(n a)`.
///
/// All four reproduce docs/reference-data.md §1.2 at s = 2.1 ... 4 to its 6 digits, and the
/// near-contact forms as `xi -> 0`. Near contact (`k alpha << 1`, `k = 2n+1`) the brackets are
/// differences of nearly equal terms (e.g. `2 sinh k a - k sinh 2a = O(k a^3 (k^2 - 4))`), so
/// they are written with `sinh x - x` and `cosh x - 1 - x^2/2`; for `k alpha >= 1` they are
/// divided through by `exp(k alpha)` to stay finite. `alpha` itself comes from `xi`:
/// `sinh alpha = sqrt(xi (s + 2))/2`.
fn bispherical_axisymmetric(s: f64) -> (f64, f64, f64, f64) {
    let xi = s - 2.0;
    let sh = 0.5 * (xi * (s + 2.0)).sqrt();
    let alpha = sh.asinh();
    let sh2a = 2.0 * sh * (1.0 + sh * sh).sqrt();
    let weight = |n: f64| n * (n + 1.0) / ((2.0 * n - 1.0) * (2.0 * n + 3.0));
    // The two brackets [1 - N_t/D_t] and [N_a/D_a - 1].
    let brackets = |n: f64| -> (f64, f64) {
        let k = 2.0 * n + 1.0;
        let x = k * alpha;
        if x < 1.0 {
            let (gk, g2) = (sinh_minus_x(x), sinh_minus_x(2.0 * alpha));
            let (hk, h2) = (cosh_minus_quadratic(x), cosh_minus_quadratic(2.0 * alpha));
            // 4 sinh^2(x/2) - k^2 sinh^2 a = 2 h(x) - (k^2/2) h(2a);
            // 2 sinh x + k sinh 2a = 4 x + 2 g(x) + k g(2a);
            // 4 cosh^2(x/2) + k^2 sinh^2 a = 4 + 2 x^2 + 2 h(x) + (k^2/2) h(2a)  (with k^2 a^2 = x^2);
            // 2 sinh x - k sinh 2a = 2 g(x) - k g(2a).
            let nt = 2.0 * hk - 0.5 * k * k * h2;
            let dt = 4.0 * x + 2.0 * gk + k * g2;
            let na = 4.0 + 2.0 * x * x + 2.0 * hk + 0.5 * k * k * h2;
            let da = 2.0 * gk - k * g2;
            (1.0 - nt / dt, na / da - 1.0)
        } else {
            let e = (-x).exp();
            let ksh2 = (k * sh).powi(2) * e;
            let nt = (1.0 - 2.0 * e + e * e) - ksh2;
            let dt = (1.0 - e * e) + k * sh2a * e;
            let na = (1.0 + 2.0 * e + e * e) + ksh2;
            let da = (1.0 - e * e) - k * sh2a * e;
            (1.0 - nt / dt, na / da - 1.0)
        }
    };
    let together = bispherical_sum(alpha, |n| weight(n) * brackets(n).0);
    let apart = bispherical_sum(alpha, |n| weight(n) * brackets(n).1);
    let sum_xa = 4.0 / 3.0 * sh * together;
    let diff_xa = 4.0 / 3.0 * sh * apart;
    let rot = |sign: f64| {
        bispherical_sum(alpha, |n| {
            let ratio = sh / (n * alpha).sinh();
            let sgn = if (n as usize) % 2 == 1 { 1.0 } else { sign };
            sgn * ratio * ratio * ratio
        })
    };
    let counter = rot(1.0); // X^C_11 - X^C_12
    let co = rot(-1.0); // X^C_11 + X^C_12
    (
        0.5 * (sum_xa + diff_xa),
        0.5 * (sum_xa - diff_xa),
        0.5 * (counter + co),
        0.5 * (co - counter),
    )
}

/// The exact resistance functions of two equal hard spheres at `s > 2` from the classical
/// near-field theory: X^A and X^C from the bispherical solutions (exact; below `xi = 1e-6` the
/// near-contact forms, whose `O(xi)` error is then below 2e-7), Y^A, Y^B, Y^C from the JO
/// series with `terms` terms (see [`jeffrey_onishi_with`]). About 0.07 s with 100 terms.
pub fn jeffrey_onishi(s: f64, terms: usize) -> Result<ResistanceFunctions, LubricationError> {
    check_separation(s)?;
    let c = series_coefficients(terms)?;
    jeffrey_onishi_with(&c, s)
}

/// One Y function from its series in twin form, with the tail of the series restored: the
/// truncated remainders miss `sum_{m > K} r_m t^m`, which at contact is exactly the difference
/// between the converged constant ([`CONTACT_CONSTANTS`]) and the one the `K` terms imply
/// ([`contact_constants`]), and which decays like `t^K` away from it. So
/// `F = F_K(t) + (A - A_K) t^K`. Measured on X^A against the exact bispherical functions, this
/// takes the error of 100 terms from 7e-5 to below 1e-6 at every `s` (the remaining tail
/// oscillates in sign, so no smooth model does much better); with 60 terms it is below 3e-6.
fn y_function(
    c: &[f64],
    s: f64,
    odd: bool,
    g: (f64, f64, f64),
    sign: f64,
    index: usize,
    truncated: &[f64; 10],
) -> f64 {
    let f = sign * twin_sum(c, s, odd, g);
    if s > DIRECT_SUM_FROM {
        return f;
    }
    let k = (c.len() - 1) as i32;
    f + (CONTACT_CONSTANTS[index] - truncated[index]) * (2.0 / s).powi(k)
}

/// [`jeffrey_onishi`] with precomputed series coefficients (for many separations at once).
pub fn jeffrey_onishi_with(
    c: &SeriesCoefficients,
    s: f64,
) -> Result<ResistanceFunctions, LubricationError> {
    check_separation(s)?;
    let (xa11, xa12, xc11, xc12) = if s - 2.0 < BISPHERICAL_MIN_GAP {
        let n = near_contact_unchecked(s);
        (n.xa11, n.xa12, n.xc11, n.xc12)
    } else {
        bispherical_axisymmetric(s)
    };
    let a = contact_constants(c);
    Ok(ResistanceFunctions {
        xa11,
        ya11: y_function(&c.ya, s, false, G_YA, 1.0, 1, &a),
        yb11: y_function(&c.yb, s, true, G_YB, 1.0, 2, &a),
        xc11,
        yc11: y_function(&c.yc, s, false, G_YC11, 1.0, 4, &a),
        xa12,
        ya12: y_function(&c.ya, s, true, G_YA, -1.0, 6, &a),
        yb12: y_function(&c.yb, s, false, G_YB, -1.0, 7, &a),
        xc12,
        yc12: y_function(&c.yc, s, true, G_YC12, 1.0, 9, &a),
    })
}

/// `(X^A_11, X^A_12)` from the JO series, evaluated exactly as the Y functions are (twin form,
/// tail restored). [`jeffrey_onishi_with`] takes X^A from the exact bispherical solution
/// instead; this is the check that the series machinery it uses for Y reaches that accuracy.
pub fn series_xa_functions(c: &SeriesCoefficients, s: f64) -> Result<(f64, f64), LubricationError> {
    check_separation(s)?;
    let a = contact_constants(c);
    Ok((
        y_function(&c.xa, s, false, G_XA, 1.0, 0, &a),
        y_function(&c.xa, s, true, G_XA, -1.0, 5, &a),
    ))
}
