//! Collision prediction: the exact pair time of two spheres in relative straight-line
//! motion, a safe root finder for grain–wall gaps that move arbitrarily (pistons, ramps,
//! the moving box, gravity), and the free-fall frame that makes gravity exact.
//!
//! # The free-fall frame
//! A uniform acceleration g(t) moves every grain alike, so it never changes grain–grain
//! relative motion. Grains are stored in the frame that falls with g: lab position
//! x(t) = X + V (t − t_i) + D(t), lab velocity v(t) = V + U(t), with U = ∫g dt and
//! D = ∫U dt. Pair collisions are then exact quadratics; only wall gaps see D(t).
//! g(t) is sampled every [`crate::model::GRAVITY_SAMPLE_S`] and linear in
//! between, as in the soft-sphere engine, so U is piecewise quadratic and D piecewise cubic.
//!
//! # Wall gaps
//! A gap f(t) ≥ 0 (distance to the wall minus the radius) with |f''| ≤ M over the search
//! satisfies f(t + s) ≥ f(t) + f'(t) s − ½ M s². The first root of that lower bound is a
//! step that cannot jump over a contact; iterating it converges to the first contact from
//! the safe side (like Newton's method when the approach is transversal). For a plane,
//! f'' is the relative acceleration along the normal; for the partitions (convex plates)
//! the geometric curvature only adds to f'', so the same bound holds.

use nalgebra::Vector3;

use crate::model::AccelerationField;
use crate::model::GRAVITY_SAMPLE_S;

/// Iterations of the wall root finder before it gives up and asks for a re-prediction
/// (a `Recheck` event at the time reached, before which no contact is possible).
pub const MAX_ITERATIONS: usize = 64;

/// Result of a wall-contact search over [t0, t_end).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Hit {
    /// Contact (gap ≤ tolerance and closing) at this time.
    At(f64),
    /// No contact before `t_end`.
    None,
    /// No contact before this time; the search stopped there.
    Stalled(f64),
}

/// First time in [t0, t_end) at which `gap` (returning f and f') reaches `tol_m` while
/// closing, given |f''| ≤ `m_bound` on the interval.
pub fn first_contact(
    t0: f64,
    t_end: f64,
    m_bound: f64,
    tol_m: f64,
    mut gap: impl FnMut(f64) -> (f64, f64),
) -> Hit {
    let mut t = t0;
    for _ in 0..MAX_ITERATIONS {
        let (f, fp) = gap(t);
        if !(f.is_finite() && fp.is_finite()) {
            return Hit::Stalled(t);
        }
        if f <= tol_m && fp < 0.0 {
            return Hit::At(t);
        }
        let fpos = f.max(0.0);
        let s = if m_bound > 0.0 {
            (fp + (fp * fp + 2.0 * m_bound * fpos).sqrt()) / m_bound
        } else if fp < 0.0 {
            fpos / -fp
        } else {
            return Hit::None;
        };
        // A floor so the search always advances: over it the gap can fall by at most
        // ½ M s² + |f'| s ≈ 1e-20 m, far below the tolerance.
        let s = s.max(1e-15 + t.abs() * 4e-16);
        t += s;
        if t >= t_end {
            return Hit::None;
        }
    }
    Hit::Stalled(t)
}

/// Time Δt ≥ 0 until two spheres at relative position `dr` with relative velocity `dv`
/// (straight lines) touch at distance `sigma`, if they approach and will touch.
#[inline]
pub fn pair_time(dr: Vector3<f64>, dv: Vector3<f64>, sigma: f64) -> Option<f64> {
    let b = dr.dot(&dv);
    if b >= 0.0 {
        return None;
    }
    let c = dr.norm_squared() - sigma * sigma;
    if c <= 0.0 {
        return Some(0.0);
    }
    let a = dv.norm_squared();
    let disc = b * b - a * c;
    if disc <= 0.0 {
        return None;
    }
    // c/(−b + √disc) = (−b − √disc)/a without the cancellation.
    Some(c / (-b + disc.sqrt()))
}

/// `x.floor() as i64` without the libm call (`floor` is a function call on baseline x86-64,
/// and this runs in every step of every wall search): the same value for every input,
/// saturating like `as`, NaN → 0.
#[inline(always)]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Knot {
    g: Vector3<f64>,
    u: Vector3<f64>,
    d: Vector3<f64>,
}

/// g(t) sampled at k·T with its integrals U and D, built lazily forward in time.
pub struct GravityTrack {
    field: Option<Box<dyn AccelerationField>>,
    /// Knot index of `knots[0]`.
    k0: i64,
    knots: Vec<Knot>,
    /// max |g_axis| over every knot generated so far (a bound over any search horizon
    /// covered by the knots).
    bound: Vector3<f64>,
}

impl std::fmt::Debug for GravityTrack {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GravityTrack").field("k0", &self.k0).field("knots", &self.knots.len()).finish()
    }
}

impl GravityTrack {
    /// No gravity: U = D = 0.
    pub fn none() -> Self {
        GravityTrack { field: None, k0: 0, knots: Vec::new(), bound: Vector3::zeros() }
    }

    /// Gravity from `field`, with U = D = 0 at the sample time at or before `t_s`.
    pub fn new(field: Box<dyn AccelerationField>, t_s: f64) -> Self {
        let k0 = (t_s / GRAVITY_SAMPLE_S).floor() as i64;
        let g = field.acceleration_mps2(k0 as f64 * GRAVITY_SAMPLE_S);
        let bound = g.abs();
        GravityTrack {
            field: Some(field),
            k0,
            knots: vec![Knot { g, u: Vector3::zeros(), d: Vector3::zeros() }],
            bound,
        }
    }

    /// Whether a field is set.
    pub fn active(&self) -> bool {
        self.field.is_some()
    }

    /// Bound on |g| per axis over the knots generated so far.
    pub fn bound(&self) -> Vector3<f64> {
        self.bound
    }

    /// Generates knots up to time `t_s` (and one beyond).
    pub fn extend_to(&mut self, t_s: f64) {
        let Some(field) = &self.field else { return };
        let k_need = (t_s / GRAVITY_SAMPLE_S).floor() as i64 + 1;
        let tt = GRAVITY_SAMPLE_S;
        while self.k0 + (self.knots.len() as i64) <= k_need {
            let last = self.knots[self.knots.len() - 1];
            let k = self.k0 + self.knots.len() as i64;
            let g1 = field.acceleration_mps2(k as f64 * tt);
            let u = last.u + (last.g + g1) * (0.5 * tt);
            let d = last.d + last.u * tt + (last.g / 3.0 + g1 / 6.0) * (tt * tt);
            self.bound = self.bound.sup(&g1.abs());
            self.knots.push(Knot { g: g1, u, d });
        }
    }

    /// Forgets knots before `t_s` (nothing before it is evaluated again).
    pub fn prune_before(&mut self, t_s: f64) {
        if self.knots.len() < 2 {
            return;
        }
        let k = (t_s / GRAVITY_SAMPLE_S).floor() as i64 - 1;
        let drop = (k - self.k0).clamp(0, self.knots.len() as i64 - 1);
        if drop > 4096 {
            self.knots.drain(..drop as usize);
            self.k0 += drop;
        }
    }

    /// (D, U, g) at `t_s`; zero without a field. The knots must reach `t_s`
    /// ([`Self::extend_to`]); beyond them the last interval is extrapolated.
    #[inline]
    pub fn at(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        if self.field.is_none() || self.knots.len() < 2 {
            return (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        }
        let tt = GRAVITY_SAMPLE_S;
        let idx = ((floor_i64(t_s / tt) - self.k0).max(0) as usize).min(self.knots.len() - 2);
        let (a, b) = (self.knots[idx], self.knots[idx + 1]);
        let tau = t_s - (self.k0 + idx as i64) as f64 * tt;
        let dg = (b.g - a.g) / tt;
        let g = a.g + dg * tau;
        let u = a.u + a.g * tau + dg * (0.5 * tau * tau);
        let d = a.d + a.u * tau + a.g * (0.5 * tau * tau) + dg * (tau * tau * tau / 6.0);
        (d, u, g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_i64_is_floor_as_i64_for_every_kind_of_input() {
        let mut xs = vec![0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 1e-300, -1e-300, 4.0e15 + 0.5];
        xs.extend([
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            9.3e18,
            -9.3e18,
            i64::MIN as f64,
            -(2f64.powi(63)) - 4096.0,
        ]);
        let mut x = -1234.567_f64;
        while x < 1234.0 {
            xs.push(x);
            x += 0.731;
        }
        for x in xs {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }

    #[test]
    fn pair_time_matches_the_analytic_head_on_value() {
        // 10 mm apart, closing at 2 m/s, σ = 1 mm: contact after 9 mm / 2 m/s = 4.5 ms.
        let t = pair_time(Vector3::new(0.01, 0.0, 0.0), Vector3::new(-2.0, 0.0, 0.0), 0.001);
        assert!((t.unwrap_or(f64::NAN) - 4.5e-3).abs() < 1e-15);
        // Receding or missing: none. Offset 1.5 mm > σ: a miss.
        assert_eq!(pair_time(Vector3::new(0.01, 0.0, 0.0), Vector3::new(2.0, 0.0, 0.0), 0.001), None);
        assert_eq!(pair_time(Vector3::new(0.01, 0.0015, 0.0), Vector3::new(-2.0, 0.0, 0.0), 0.001), None);
    }

    #[test]
    fn root_finder_finds_the_first_contact_of_a_sinusoidal_piston() {
        // A grain at rest at z = 2 mm above a piston z_w = A sin(ωt) with A = 5 mm, 10 Hz:
        // first contact at A sin(ωt) = 2 mm − R (R = 0.5 mm): t = asin(0.3)/ω.
        let (amp, w, r) = (0.005, 2.0 * std::f64::consts::PI * 10.0, 0.0005);
        let gap = |t: f64| (0.002 - amp * (w * t).sin() - r, -amp * w * (w * t).cos());
        let Hit::At(t) = first_contact(0.0, 1.0, amp * w * w, 1e-14, gap) else { panic!("missed") };
        let want = (0.0015f64 / amp).asin() / w;
        assert!((t - want).abs() < 1e-11, "t = {t}, want {want}");
        // A grain out of reach (20 mm above, piston never gets there): no contact.
        let far = |t: f64| (0.02 - amp * (w * t).sin() - r, -amp * w * (w * t).cos());
        assert!(!matches!(first_contact(0.0, 0.3, amp * w * w, 1e-14, far), Hit::At(_)));
    }

    #[test]
    fn gravity_integrals_are_exact_for_a_constant_field() {
        let g = Vector3::new(0.0, 0.0, -0.01);
        let mut tr = GravityTrack::new(Box::new(move |_t: f64| g), 0.0);
        tr.extend_to(0.2);
        let (d, u, gg) = tr.at(0.123_45);
        assert!((gg - g).norm() < 1e-18);
        assert!((u - g * 0.123_45).norm() < 1e-15);
        assert!((d - g * (0.5 * 0.123_45 * 0.123_45)).norm() < 1e-15);
    }
}
