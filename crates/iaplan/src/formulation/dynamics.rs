//! Dynamics of the NLP: the vehicle's discrete map (paper Eq. 4–6, corrected, see
//! [`crate::vehicle`]) on the first seven state entries, and `a_prev⁺ = a` on the eighth.
//! With [`super::FormulationSettings::continuous_accel`] the acceleration ramps over the step
//! from the eighth entry to the input ([`vehicle::step_ramp`]), so the map also depends on it.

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
    let ramp = p.settings.continuous_accel;
    match jac {
        None => {
            let next = if ramp {
                vehicle::step_ramp(&p.params, d, &xv, &uv, x[A_PREV])
            } else {
                vehicle::step(&p.params, d, &xv, &uv)
            };
            f[..VNX].copy_from_slice(&next);
        }
        Some(j) => {
            let (next, jv, j_start) = if ramp {
                vehicle::step_jacobian_ramp(&p.params, d, &xv, &uv, x[A_PREV])
            } else {
                let (s, jv) = vehicle::step_jacobian(&p.params, d, &xv, &uv);
                (s, jv, [0.0; VNX])
            };
            f[..VNX].copy_from_slice(&next);
            j.fill(0.0);
            let nz = NX + NU;
            for (i, row) in jv.iter().enumerate() {
                // vehicle columns: 7 states then 2 inputs; ours: 8 states then 2 inputs
                j[i * nz..i * nz + VNX].copy_from_slice(&row[..VNX]);
                j[i * nz + NX..i * nz + NX + NU].copy_from_slice(&row[VNX..]);
                j[i * nz + A_PREV] = j_start[i];
            }
            j[A_PREV * nz + NX + ACCEL] = 1.0;
        }
    }
    f[A_PREV] = u[ACCEL];
}
