//! Small dense kernels on row-major slices. The matrices here are stage blocks (a few rows and
//! columns), so plain loops beat calling into a general library, and nothing allocates.

/// `c = a · b` with `a` `m×k`, `b` `k×n`, `c` `m×n`.
#[inline(always)]
pub(crate) fn matmul(a: &[f64], b: &[f64], c: &mut [f64], m: usize, k: usize, n: usize) {
    for i in 0..m {
        let ci = &mut c[i * n..(i + 1) * n];
        ci.fill(0.0);
        for (l, &ail) in a[i * k..(i + 1) * k].iter().enumerate() {
            let bl = &b[l * n..(l + 1) * n];
            for (cij, blj) in ci.iter_mut().zip(bl) {
                *cij += ail * blj;
            }
        }
    }
}

/// `c += aᵀ · b` with `a` `k×m`, `b` `k×n`, `c` `m×n` (zero entries of `a` skipped).
#[inline(always)]
pub(crate) fn matmul_tn_add(a: &[f64], b: &[f64], c: &mut [f64], k: usize, m: usize, n: usize) {
    for l in 0..k {
        let al = &a[l * m..(l + 1) * m];
        let bl = &b[l * n..(l + 1) * n];
        for (i, &ali) in al.iter().enumerate() {
            // A zero entry (the structural zeros of the dynamics Jacobians) adds `±0` to
            // every `c_ij`, which leaves a non-zero sum as it is and `+0` at `+0`: skipped.
            if ali == 0.0 {
                continue;
            }
            let ci = &mut c[i * n..(i + 1) * n];
            for (cij, blj) in ci.iter_mut().zip(bl) {
                *cij += ali * blj;
            }
        }
    }
}

/// `y = a · x` (`a` `m×n`).
#[inline(always)]
pub(crate) fn matvec(a: &[f64], x: &[f64], y: &mut [f64], m: usize, n: usize) {
    for i in 0..m {
        y[i] = dot(&a[i * n..(i + 1) * n], &x[..n]);
    }
}

/// `y += aᵀ · x` (`a` `m×n`, `x` of length `m`, `y` of length `n`).
#[inline(always)]
pub(crate) fn matvec_t_add(a: &[f64], x: &[f64], y: &mut [f64], m: usize, n: usize) {
    for i in 0..m {
        let xi = x[i];
        if xi != 0.0 {
            for (yj, aij) in y[..n].iter_mut().zip(&a[i * n..(i + 1) * n]) {
                *yj += aij * xi;
            }
        }
    }
}

/// `Σ a_i · b_i`.
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// In-place Cholesky `a = L Lᵀ` of the `n×n` symmetric matrix `a` (lower triangle written,
/// upper triangle zeroed). Returns `false` if `a` is not numerically positive definite.
#[inline(always)]
pub(crate) fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for l in 0..j {
            d -= a[j * n + l] * a[j * n + l];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for l in 0..j {
                s -= a[i * n + l] * a[j * n + l];
            }
            a[i * n + j] = s / d;
        }
        for i in 0..j {
            a[i * n + j] = 0.0;
        }
    }
    true
}

/// Solves `L Lᵀ x = b` in place (`b` becomes `x`), `l` from [`cholesky`].
#[inline(always)]
pub(crate) fn cholesky_solve(l: &[f64], b: &mut [f64], n: usize) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// Largest absolute entry (0 for an empty slice).
pub(crate) fn norm_inf(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        // a = [[4, 2], [2, 3]], x = [1, -1] → b = [2, -1]
        let mut a = [4.0, 2.0, 2.0, 3.0];
        assert!(cholesky(&mut a, 2));
        let mut b = [2.0, -1.0];
        cholesky_solve(&a, &mut b, 2);
        assert!((b[0] - 1.0).abs() < 1e-14 && (b[1] + 1.0).abs() < 1e-14);
        let mut not_pd = [1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky(&mut not_pd, 2));
    }

    #[test]
    fn products_match_hand_computation() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]; // 2×3
        let b = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0]; // 3×2
        let mut c = [0.0; 4];
        matmul(&a, &b, &mut c, 2, 3, 2);
        assert_eq!(c, [4.0, 5.0, 10.0, 11.0]);
        let mut d = [0.0; 9];
        matmul_tn_add(&a, &a, &mut d, 2, 3, 3); // aᵀa
        assert_eq!(d, [17.0, 22.0, 27.0, 22.0, 29.0, 36.0, 27.0, 36.0, 45.0]);
        let mut y = [0.0; 3];
        matvec_t_add(&a, &[1.0, -1.0], &mut y, 2, 3);
        assert_eq!(y, [-3.0, -3.0, -3.0]);
    }
}
