//! Dynamics of the NLP: the vehicle's discrete map (paper Eq. 4–6, corrected, see
//! [`crate::vehicle`]) on the first seven state entries, and `a_prev⁺ = a` on the eighth.

use super::{IaProblem, A_PREV, NU, NX};
use crate::vehicle::{self, ACCEL, NX as VNX};

/// `x_{k+1} = f_k(x, u)` and, when asked, `[∂f/∂x ∂f/∂u]` (`NX × (NX+NU)`, row-major).
pub(super) fn step(
    p: &IaProblem,
    k: usize,
    x: &[f64],
    u: &[f64],
    f: &mut [f64],
    jac: Option<&mut [f64]>,
) {
    let mut xv = [0.0; VNX];
    xv.copy_from_slice(&x[..VNX]);
    let uv = [u[0], u[1]];
    let d = &p.discretisation_at(k, x[vehicle::VX]);
    match jac {
        None => {
            let next = vehicle::step(&p.params, d, &xv, &uv);
            f[..VNX].copy_from_slice(&next);
        }
        Some(j) => {
            let (next, jv) = vehicle::step_jacobian(&p.params, d, &xv, &uv);
            f[..VNX].copy_from_slice(&next);
            j.fill(0.0);
            let nz = NX + NU;
            for (i, row) in jv.iter().enumerate() {
                // vehicle columns: 7 states then 2 inputs; ours: 8 states then 2 inputs
                j[i * nz..i * nz + VNX].copy_from_slice(&row[..VNX]);
                j[i * nz + NX..i * nz + NX + NU].copy_from_slice(&row[VNX..]);
            }
            j[A_PREV * nz + NX + ACCEL] = 1.0;
        }
    }
    f[A_PREV] = u[ACCEL];
}
