//! The rough inelastic hard-sphere collision rule (Walton's model with tangential
//! restitution β₀ = 0 and a Coulomb limit), the instantaneous counterpart of the soft-sphere
//! law (PHYSICS.md §1.3–1.4; docs/decisions/0005-event-driven-engine.md):
//!
//! * normal: the relative normal velocity g_n reverses to −ε g_n (normal impulse
//!   J_n = m_eff (1 + ε)|g_n|), as the dashpot gives ε for any impact speed;
//! * tangential: the regularised Coulomb law F_t = −min(k_t|v_s|, μF_n) has no tangential
//!   spring, so a contact that sticks ends with zero sliding velocity (β₀ = 0, impulse
//!   (2/7) m_eff |g_t| for solid spheres), and one that slides throughout gets μ J_n. The
//!   rule takes the smaller of the two.

use nalgebra::Vector3;

/// Impulse on the first body of a contact with unit normal `n` (from the second body to
/// the first), contact-point relative velocity `g` (first minus second), effective mass
/// `m_eff` (m_i m_j/(m_i + m_j), or m_i against a wall), restitution `eps` and friction `mu`.
/// Zero if the bodies do not approach.
#[inline]
pub fn impulse(n: Vector3<f64>, g: Vector3<f64>, m_eff: f64, eps: f64, mu: f64) -> Vector3<f64> {
    let gn = g.dot(&n);
    if gn >= 0.0 {
        return Vector3::zeros();
    }
    let jn = -m_eff * (1.0 + eps) * gn;
    let gt = g - n * gn;
    let gt_norm = gt.norm();
    let mut j = n * jn;
    if gt_norm > 0.0 && mu > 0.0 {
        let jt = (2.0 / 7.0 * m_eff * gt_norm).min(mu * jn);
        j -= gt * (jt / gt_norm);
    }
    j
}

/// Contact-point relative velocity of grain i (centre velocity `vi`, spin `wi`, radius
/// `ri`) against a body at `vj`, `wj`, `rj` (a wall: `wj` = 0, `rj` = 0), normal `n` from
/// the second body to i: v_i − v_j − (R_i ω_i + R_j ω_j) × n (PHYSICS.md §1.2, A5).
#[inline]
pub fn contact_velocity(
    n: Vector3<f64>,
    vi: Vector3<f64>,
    wi: Vector3<f64>,
    ri: f64,
    vj: Vector3<f64>,
    wj: Vector3<f64>,
    rj: f64,
) -> Vector3<f64> {
    vi - vj - (wi * ri + wj * rj).cross(&n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn apply(n: Vector3<f64>, j: Vector3<f64>, m: f64, r: f64, v: &mut Vector3<f64>, w: &mut Vector3<f64>) {
        let inertia = 0.4 * m * r * r;
        *v += j / m;
        *w += (n * -r).cross(&j) / inertia;
    }

    #[test]
    fn sticking_impact_ends_with_zero_sliding_velocity_and_normal_restitution() {
        // Grain on a wall, normal +z, hitting at −1 m/s with 0.1 m/s sideways slip, μ large:
        // the contact sticks, so the slip ends at 0 and v_n = +ε.
        let (m, r, eps) = (4.189e-6, 0.0005, 0.9);
        let n = Vector3::z();
        let (mut v, mut w) = (Vector3::new(0.1, 0.0, -1.0), Vector3::zeros());
        let g = contact_velocity(n, v, w, r, Vector3::zeros(), Vector3::zeros(), 0.0);
        let j = impulse(n, g, m, eps, 10.0);
        apply(n, j, m, r, &mut v, &mut w);
        let g2 = contact_velocity(n, v, w, r, Vector3::zeros(), Vector3::zeros(), 0.0);
        assert!((g2.z - 0.9).abs() < 1e-12, "{g2:?}");
        assert!(g2.x.abs() < 1e-12 && g2.y.abs() < 1e-12, "{g2:?}");
        // Sliding (μ = 0.01): the tangential impulse is μ J_n.
        let (mut v, mut w) = (Vector3::new(0.1, 0.0, -1.0), Vector3::zeros());
        let g = contact_velocity(n, v, w, r, Vector3::zeros(), Vector3::zeros(), 0.0);
        let j = impulse(n, g, m, eps, 0.01);
        assert!((j.x + 0.01 * j.z).abs() < 1e-18, "{j:?}");
        apply(n, j, m, r, &mut v, &mut w);
        assert!(v.x > 0.0 && v.x < 0.1);
    }
}
