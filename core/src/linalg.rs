//! Small dense symmetric positive definite solves for the 1 kHz loop: the
//! Cholesky factorization A = L Lᵀ in place on a fixed-size array and the two
//! triangular solves, with no allocation and no generic matrix machinery (the arm's
//! 6×6 mass matrix every sub-step).
//!
//! Column-by-column (Cholesky–Banachiewicz): L_jj = √(A_jj − Σ_{k<j} L_jk²),
//! L_ij = (A_ij − Σ_{k<j} L_ik L_jk)/L_jj for i > j; then L y = b forward and
//! Lᵀ x = y backward. The factorization is refused (false) as soon as a pivot
//! A_jj − Σ L_jk² is not > 0 (or NaN), as nalgebra's `Cholesky::new` refuses it.

#![allow(clippy::needless_range_loop)] // triangular loops over one matrix read best indexed

/// Factors the symmetric positive definite `a` in place: its lower triangle
/// (diagonal included) becomes L with A = L Lᵀ; the strict upper triangle is not
/// read. False if `a` is not positive definite in floating point.
pub(crate) fn cholesky<const N: usize>(a: &mut [[f64; N]; N]) -> bool {
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        // Written so that NaN is refused too.
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in j + 1..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / d;
        }
    }
    true
}

/// Solves L Lᵀ x = b in place (`b` becomes x) for a factor from [`cholesky`].
pub(crate) fn cholesky_solve<const N: usize>(l: &[[f64; N]; N], b: &mut [f64; N]) {
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * b[k];
        }
        b[i] = s / l[i][i];
    }
    for i in (0..N).rev() {
        let mut s = b[i];
        for k in i + 1..N {
            s -= l[k][i] * b[k];
        }
        b[i] = s / l[i][i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix6, Vector6};

    #[test]
    fn cholesky_and_solve_match_nalgebra() {
        let mut rng = crate::rng::Rng::new(3);
        for _ in 0..200 {
            let b = Matrix6::from_fn(|_, _| rng.uniform() * 2.0 - 1.0);
            let m = b * b.transpose() + Matrix6::identity() * 0.1;
            let rhs = Vector6::from_fn(|_, _| rng.uniform() * 2.0 - 1.0);
            let x_ref = m.cholesky().expect("positive definite").solve(&rhs);
            let mut a: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]));
            assert!(cholesky(&mut a));
            let mut x: [f64; 6] = rhs.into();
            cholesky_solve(&a, &mut x);
            assert!((Vector6::from(x) - x_ref).norm() <= 1e-12 * x_ref.norm());
        }
    }

    #[test]
    fn not_positive_definite_is_refused() {
        let mut a = [[0.0; 3]; 3];
        a[0][0] = 1.0;
        a[1][1] = -1.0;
        a[2][2] = 1.0;
        assert!(!cholesky(&mut a));
        let mut nan = [[f64::NAN; 2]; 2];
        assert!(!cholesky(&mut nan));
    }
}
