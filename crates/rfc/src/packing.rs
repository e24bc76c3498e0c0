//! Vectorisation of symmetric matrices in the layout clarabel's
//! `PSDTriangleConeT(n)` expects.
//!
//! A symmetric `n x n` matrix `Z` occupies `n(n+1)/2` consecutive rows of the
//! slack vector `s = b - A x`: the upper triangle, column by column,
//! `(0,0), (0,1), (1,1), (0,2), (1,2), (2,2), ...`, with every off-diagonal
//! entry multiplied by `sqrt(2)`.  With that scaling the map is an isometry,
//! `<svec(X), svec(Y)> = trace(X Y)`, which is what makes the cone self-dual
//! in clarabel's barrier.  Getting the `sqrt(2)` wrong still lets clarabel
//! report `Solved`, just for a different (wrong) problem; the tests in
//! `tests/packing.rs` pin the convention with problems of known optimum.

use nalgebra::DMatrix;

/// Number of rows of the svec of an `n x n` symmetric matrix.
pub const fn svec_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Position of entry `(i, j)` (`i <= j`) of the upper triangle in the svec.
#[inline]
pub const fn svec_index(i: usize, j: usize) -> usize {
    debug_assert!(i <= j);
    j * (j + 1) / 2 + i
}

/// Vectorise the symmetric part of `m` (only the upper triangle is read).
pub fn svec(m: &DMatrix<f64>) -> Vec<f64> {
    let n = m.nrows();
    assert_eq!(n, m.ncols(), "svec needs a square matrix");
    let s2 = std::f64::consts::SQRT_2;
    let mut out = Vec::with_capacity(svec_len(n));
    for j in 0..n {
        for i in 0..=j {
            let v = m[(i, j)];
            out.push(if i == j { v } else { s2 * v });
        }
    }
    out
}

/// Inverse of [`svec`].
pub fn smat(v: &[f64]) -> DMatrix<f64> {
    // n(n+1)/2 = len  ->  n = (sqrt(8 len + 1) - 1) / 2
    let n = (((8 * v.len() + 1) as f64).sqrt() as usize).saturating_sub(1) / 2;
    assert_eq!(svec_len(n), v.len(), "length is not triangular");
    let s2 = std::f64::consts::SQRT_2;
    let mut m = DMatrix::zeros(n, n);
    for j in 0..n {
        for i in 0..=j {
            let x = v[svec_index(i, j)];
            if i == j {
                m[(i, i)] = x;
            } else {
                m[(i, j)] = x / s2;
                m[(j, i)] = x / s2;
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_order_matches_column_major_upper_triangle() {
        let order: Vec<(usize, usize)> =
            (0..3).flat_map(|j| (0..=j).map(move |i| (i, j))).collect();
        assert_eq!(order, vec![(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)]);
        for (k, &(i, j)) in order.iter().enumerate() {
            assert_eq!(svec_index(i, j), k);
        }
    }

    #[test]
    fn svec_is_an_isometry_and_smat_inverts_it() {
        let a = DMatrix::from_fn(5, 5, |i, j| ((i * 7 + j * 3) % 5) as f64 - 1.5);
        let x = &a + a.transpose();
        let b = DMatrix::from_fn(5, 5, |i, j| (i as f64 - j as f64).powi(2) + 0.3);
        let y = &b + b.transpose();
        let ip: f64 = svec(&x).iter().zip(svec(&y)).map(|(p, q)| p * q).sum();
        assert!((ip - (&x * &y).trace()).abs() < 1e-12);
        assert!((smat(&svec(&x)) - &x).norm() < 1e-14);
    }
}
