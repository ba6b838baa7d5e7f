//! The contact law: linear spring + viscous dashpot along the normal, regularised Coulomb
//! friction along the tangent (PHYSICS.md §1.2–1.5), with the parameters of every contact
//! type (species pair, species–wall) derived once from the material.

use nalgebra::Vector3;

use super::config::{Integrator, SimConfig, Stiffness};

/// Parameters of one contact type (a species pair, or a species and a wall).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParams {
    /// Effective mass m_ij = m_i m_j/(m_i + m_j); m_i for a wall (infinite mass).
    pub effective_mass_kg: f64,
    /// Normal stiffness k_n (N/m).
    pub k_n: f64,
    /// Normal damping ν (kg/s).
    pub nu: f64,
    /// Tangential regularisation slope k_t (kg/s).
    pub k_t: f64,
    /// Coulomb coefficient μ.
    pub mu: f64,
    /// Closed-form contact duration Δt_c = √(m/k_n)·√(π² + ln²ε) (eq 2.9).
    pub contact_time_s: f64,
    /// Closed-form damping from ε alone, before any calibration (eq 2.10 inverted).
    pub nu_closed_form: f64,
}

impl ContactParams {
    /// Parameters for effective mass `m`, stiffness `k_n`, restitution `eps`, friction `mu`,
    /// optional explicit k_t (A3 default otherwise).
    pub fn new(m: f64, k_n: f64, eps: f64, mu: f64, k_t: Option<f64>) -> Self {
        let le = eps.ln();
        let root = (std::f64::consts::PI.powi(2) + le * le).sqrt();
        let nu = -2.0 * le * (m * k_n).sqrt() / root;
        let contact_time_s = (m / k_n).sqrt() * root;
        let k_t = k_t.unwrap_or(20.0 / 7.0 * m / contact_time_s);
        ContactParams { effective_mass_kg: m, k_n, nu, k_t, mu, contact_time_s, nu_closed_form: nu }
    }

    /// Undamped peak overlap for an impact at `speed`: v √(m/k_n).
    pub fn undamped_peak_overlap_m(&self, speed_mps: f64) -> f64 {
        speed_mps * (self.effective_mass_kg / self.k_n).sqrt()
    }
}

/// All contact types of a run, indexed by species.
#[derive(Clone, Debug)]
pub struct ContactTable {
    species: usize,
    pairs: Vec<ContactParams>,
    walls: Vec<ContactParams>,
}

impl ContactTable {
    /// Derives every contact type from the configuration (A1, A2, A3, A17).
    pub fn from_config(cfg: &SimConfig) -> Self {
        let s = cfg.species.len();
        let m = &cfg.material;
        let wall_mu = m.wall_friction.unwrap_or(m.friction);
        let masses: Vec<f64> = cfg.species.iter().map(|sp| sp.mass_kg()).collect();
        let radii: Vec<f64> = cfg.species.iter().map(|sp| sp.radius_m).collect();
        let v_ref = reference_speed_mps(cfg);
        let k_n_of = |m_ij: f64, r_min: f64| match m.stiffness {
            Stiffness::Explicit { k_n_n_per_m } => k_n_n_per_m,
            Stiffness::OverlapAtSpeed { max_overlap_fraction, .. } => {
                m_ij * (v_ref / (max_overlap_fraction * r_min)).powi(2)
            }
        };
        let mut pairs = Vec::with_capacity(s * s);
        for a in 0..s {
            for b in 0..s {
                let m_ab = masses[a] * masses[b] / (masses[a] + masses[b]);
                let k_n = k_n_of(m_ab, radii[a].min(radii[b]));
                pairs.push(ContactParams::new(
                    m_ab,
                    k_n,
                    m.restitution,
                    m.friction,
                    m.tangential_stiffness_kg_per_s,
                ));
            }
        }
        // A2: the wall uses the same k_n as the species' own pair, with effective mass m_i.
        let walls = (0..s)
            .map(|a| {
                let k_n = pairs[a * s + a].k_n;
                ContactParams::new(masses[a], k_n, m.restitution, wall_mu, m.tangential_stiffness_kg_per_s)
            })
            .collect();
        ContactTable { species: s, pairs, walls }
    }

    /// Parameters of a grain–grain contact between species `a` and `b`.
    #[inline(always)]
    pub fn pair(&self, a: u8, b: u8) -> &ContactParams {
        &self.pairs[a as usize * self.species + b as usize]
    }

    /// Parameters of a grain–wall contact for species `a`.
    #[inline(always)]
    pub fn wall(&self, a: u8) -> &ContactParams {
        &self.walls[a as usize]
    }

    /// Shortest closed-form contact duration over every contact type.
    pub fn min_contact_time_s(&self) -> f64 {
        self.pairs.iter().chain(self.walls.iter()).map(|p| p.contact_time_s).fold(f64::INFINITY, f64::min)
    }

    /// Iterates over every contact type mutably (for calibration).
    pub fn all_mut(&mut self) -> impl Iterator<Item = &mut ContactParams> {
        self.pairs.iter_mut().chain(self.walls.iter_mut())
    }

    /// Iterates over every contact type.
    pub fn all(&self) -> impl Iterator<Item = &ContactParams> {
        self.pairs.iter().chain(self.walls.iter())
    }

    /// Calibrates ν of every contact type so that a head-on collision integrated with
    /// `integrator` at `dt_s` measures exactly ε (PHYSICS.md §1.6 fix (a), A26).
    pub fn calibrate(&mut self, integrator: Integrator, dt_s: f64, restitution: f64) {
        for p in self.all_mut() {
            p.nu = calibrate_nu(p, integrator, dt_s, restitution);
        }
    }
}

/// Reference speed of the overlap rule: explicit, or 2Aω with A = max(A_bottom, A_top).
pub fn reference_speed_mps(cfg: &SimConfig) -> f64 {
    match cfg.material.stiffness {
        Stiffness::OverlapAtSpeed { reference_speed_mps: Some(v), .. } => v,
        _ => 2.0 * cfg.cell.max_amplitude_m() * cfg.cell.omega_rad_s(),
    }
}

/// Result of one 1-D two-body collision integrated with the engine's schemes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionMeasurement {
    /// Measured restitution −u_out/u_in.
    pub restitution: f64,
    /// Measured contact duration (s), from the first to the last step in contact.
    pub contact_time_s: f64,
    /// Measured peak overlap (m).
    pub peak_overlap_m: f64,
}

/// Integrates the reduced 1-D normal collision m δ̈ + ν δ̇ + k_n δ = 0 (eq 2.8) with the
/// same update rules as the engine (a linear scheme, so the reduced problem is exact for a
/// head-on collision). The approach starts half a step before contact.
pub fn simulate_normal_collision(
    p: &ContactParams,
    nu: f64,
    integrator: Integrator,
    dt: f64,
    speed_mps: f64,
) -> CollisionMeasurement {
    let m = p.effective_mass_kg;
    let force = |x: f64, u: f64| if x < 0.0 { -p.k_n * x - nu * u } else { 0.0 };
    let mut x = 0.5 * speed_mps * dt;
    let mut u = -speed_mps;
    let mut peak: f64 = 0.0;
    let mut steps_in_contact = 0u64;
    let max_steps = (10.0 * p.contact_time_s / dt) as u64 + 1000;
    match integrator {
        Integrator::VelocityVerlet => {
            let mut a = force(x, u) / m;
            for _ in 0..max_steps {
                let u_half = u + 0.5 * dt * a;
                x += dt * u_half;
                a = force(x, u_half) / m;
                u = u_half + 0.5 * dt * a;
                if x < 0.0 {
                    steps_in_contact += 1;
                    peak = peak.max(-x);
                } else if steps_in_contact > 0 {
                    break;
                }
            }
        }
        Integrator::Thesis => {
            for _ in 0..max_steps {
                let f = force(x, u);
                let u_new = u + dt * f / m;
                x += 0.5 * dt * (u + u_new);
                u = u_new;
                if x < 0.0 {
                    steps_in_contact += 1;
                    peak = peak.max(-x);
                } else if steps_in_contact > 0 {
                    break;
                }
            }
        }
    }
    CollisionMeasurement {
        restitution: u / speed_mps,
        contact_time_s: steps_in_contact as f64 * dt,
        peak_overlap_m: peak,
    }
}

/// Bisects ν so that [`simulate_normal_collision`] measures `restitution`. Returns ν ≥ 0.
/// The measured ε decreases monotonically with ν, so bisection is safe.
pub fn calibrate_nu(p: &ContactParams, integrator: Integrator, dt: f64, restitution: f64) -> f64 {
    let measure = |nu: f64| simulate_normal_collision(p, nu, integrator, dt, 1.0).restitution;
    let mut lo = 0.0;
    if measure(lo) <= restitution {
        return 0.0;
    }
    let mut hi = (4.0 * p.nu_closed_form).max(1e-3 * (p.effective_mass_kg * p.k_n).sqrt());
    let mut guard = 0;
    while measure(hi) > restitution && guard < 60 {
        hi *= 2.0;
        guard += 1;
    }
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if measure(mid) > restitution {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The force and torque on grain i from a contact, if the two surfaces overlap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForce {
    /// Force on grain i (N).
    pub force_n: Vector3<f64>,
    /// Torque on grain i about its centre (N·m).
    pub torque_nm: Vector3<f64>,
    /// Unit normal from the other body to grain i.
    pub normal: Vector3<f64>,
    /// Overlap δ < 0 (m).
    pub overlap_m: f64,
    /// Normal relative velocity δ̇ = (v_i − v_other)·n (m/s); negative while approaching.
    pub normal_velocity_mps: f64,
}

/// Contact force between a grain (centre offset `d = r_i − r_other_point`, radius `r_i`) and
/// a body whose surface point has velocity `v_other`, plus the other body's rotational
/// surface velocity `w_other_cross` = R_j ω_j (zero for walls).
///
/// * normal force F_n = −k_n δ − ν δ̇ along n (not clipped, A7);
/// * sliding velocity v_s = v_rel − n(v_rel·n) − (R_i ω_i + R_j ω_j) × n (eq 2.2, A5);
/// * tangential force −min(k_t|v_s|, μ max(F_n, 0)) v_s/|v_s| (eq 2.12, A7);
/// * torque on i: (−R_i n) × F (eq 2.14).
#[inline(always)]
pub fn contact_force(
    d: Vector3<f64>,
    dist: f64,
    overlap: f64,
    r_i: f64,
    v_rel: Vector3<f64>,
    rw_sum: Vector3<f64>,
    p: &ContactParams,
) -> ContactForce {
    let n = d / dist;
    let vn = v_rel.dot(&n);
    let f_n = -p.k_n * overlap - p.nu * vn;
    let v_s = v_rel - n * vn - rw_sum.cross(&n);
    let vs_norm2 = v_s.norm_squared();
    let mut force = n * f_n;
    if vs_norm2 > 0.0 && p.mu > 0.0 {
        let vs_norm = vs_norm2.sqrt();
        let ft = (p.k_t * vs_norm).min(p.mu * f_n.max(0.0));
        force -= v_s * (ft / vs_norm);
    }
    let torque = (n * (-r_i)).cross(&force);
    ContactForce { force_n: force, torque_nm: torque, normal: n, overlap_m: overlap, normal_velocity_mps: vn }
}
