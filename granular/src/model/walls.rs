//! Walls: the two pistons (each with its own drive), the fixed side walls, the thin
//! partitions of the Maxwell-demon cell, and the whole-box-moving mode (PHYSICS.md §1.7,
//! §2.2–2.5).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::config::{CellConfig, CellMotion, PartitionAxis, PartitionConfig};

/// Identifies a wall. Fixed walls come first; partitions follow from index 6.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct WallId(pub u8);

impl WallId {
    /// The bottom piston (normal +z).
    pub const BOTTOM: WallId = WallId(0);
    /// The top piston (normal −z).
    pub const TOP: WallId = WallId(1);
    /// The side wall at x = −ℓ_x/2.
    pub const X_MINUS: WallId = WallId(2);
    /// The side wall at x = +ℓ_x/2.
    pub const X_PLUS: WallId = WallId(3);
    /// The side wall at y = −ℓ_y/2.
    pub const Y_MINUS: WallId = WallId(4);
    /// The side wall at y = +ℓ_y/2.
    pub const Y_PLUS: WallId = WallId(5);
    /// Number of fixed walls (pistons and side walls).
    pub const FIXED_COUNT: usize = 6;

    /// The wall's index (0..6 fixed walls, then partitions).
    pub fn index(self) -> usize {
        self.0 as usize
    }

    /// The ICD name of the wall: bottom, top, x_minus, x_plus, y_minus, y_plus,
    /// `partition_<k>`.
    pub fn name(self) -> String {
        match self.0 {
            0 => "bottom".into(),
            1 => "top".into(),
            2 => "x_minus".into(),
            3 => "x_plus".into(),
            4 => "y_minus".into(),
            5 => "y_plus".into(),
            k => format!("partition_{}", k as usize - Self::FIXED_COUNT),
        }
    }

    /// Parses an ICD wall name.
    pub fn from_name(name: &str) -> Option<WallId> {
        Some(match name {
            "bottom" => Self::BOTTOM,
            "top" => Self::TOP,
            "x_minus" => Self::X_MINUS,
            "x_plus" => Self::X_PLUS,
            "y_minus" => Self::Y_MINUS,
            "y_plus" => Self::Y_PLUS,
            other => {
                let k: u8 = other.strip_prefix("partition_")?.parse().ok()?;
                WallId(k.checked_add(Self::FIXED_COUNT as u8)?)
            }
        })
    }
}

/// Position, velocity and acceleration of a moving wall along z.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Kinematics1d {
    /// Position (m).
    pub z_m: f64,
    /// Velocity (m/s).
    pub v_mps: f64,
    /// Acceleration (m/s²).
    pub a_mps2: f64,
}

/// Drive parameters of one piston: A, f, φ.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DriveSetting {
    /// Amplitude (m).
    pub amplitude_m: f64,
    /// Frequency (Hz).
    pub frequency_hz: f64,
    /// Phase (rad).
    pub phase_rad: f64,
}

/// One ramp segment of a drive: from `from` at `t0_s` to `to` at `t0_s + ramp_s`, then
/// steady at `to` (until the next segment starts).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct Segment {
    from: DriveSetting,
    to: DriveSetting,
    t0_s: f64,
    ramp_s: f64,
    /// Carrier phase θ at t0 (rad), without φ.
    theta0_rad: f64,
}

impl Segment {
    fn end_s(&self) -> f64 {
        self.t0_s + self.ramp_s
    }

    fn progress(&self, t_s: f64) -> f64 {
        if self.ramp_s <= 0.0 {
            1.0
        } else {
            ((t_s - self.t0_s) / self.ramp_s).clamp(0.0, 1.0)
        }
    }

    /// Carrier phase θ(t) (without φ) and its first two derivatives.
    fn carrier(&self, t_s: f64) -> (f64, f64, f64) {
        let two_pi = 2.0 * std::f64::consts::PI;
        let dt = t_s - self.t0_s;
        let (f0, f1) = (self.from.frequency_hz, self.to.frequency_hz);
        if dt <= 0.0 {
            let f = if self.ramp_s > 0.0 { f0 } else { f1 };
            return (self.theta0_rad + two_pi * f * dt, two_pi * f, 0.0);
        }
        if self.ramp_s <= 0.0 {
            return (self.theta0_rad + two_pi * f1 * dt, two_pi * f1, 0.0);
        }
        if dt >= self.ramp_s {
            // ∫_0^T f = T (f0 + (f1 − f0)/2): the integral of smootherstep over [0, 1] is 1/2.
            let theta_end = self.theta0_rad + two_pi * self.ramp_s * (f0 + 0.5 * (f1 - f0));
            return (theta_end + two_pi * f1 * (dt - self.ramp_s), two_pi * f1, 0.0);
        }
        let u = dt / self.ramp_s;
        let (s, ds, _, is) = smootherstep(u);
        let theta = self.theta0_rad + two_pi * (f0 * dt + (f1 - f0) * self.ramp_s * is);
        let dtheta = two_pi * (f0 + (f1 - f0) * s);
        let ddtheta = two_pi * (f1 - f0) * ds / self.ramp_s;
        (theta, dtheta, ddtheta)
    }

    fn setting_at(&self, t_s: f64) -> DriveSetting {
        let (s, ..) = smootherstep(self.progress(t_s));
        let lerp = |a: f64, b: f64| a + (b - a) * s;
        DriveSetting {
            amplitude_m: lerp(self.from.amplitude_m, self.to.amplitude_m),
            frequency_hz: lerp(self.from.frequency_hz, self.to.frequency_hz),
            phase_rad: lerp(self.from.phase_rad, self.to.phase_rad),
        }
    }
}

/// A piston's sinusoidal drive z(t) = z_rest + A(t) sin(Θ(t)), Θ = θ(t) + φ(t) with
/// θ' = 2π f(t). Amplitude, frequency and phase change along a quintic "smootherstep"
/// ramp s(u) = 6u⁵ − 15u⁴ + 10u³, so position, velocity and acceleration stay continuous
/// (s′ = s″ = 0 at both ends). A new target that arrives while a ramp runs is queued: its
/// ramp starts when the running one ends, so the motion stays C² whatever the command
/// timing. Without a ramp it is the plain z_rest + A sin(2πft + φ).
///
/// A stop ([`PistonDrive::stop`]) does not queue: it drops the ramps that have not started
/// and fades the motion there is to rest, z = z_rest + (1 − s(v))·(z_running(t) − z_rest)
/// over its own ramp, which keeps z, z' and z'' continuous whatever is running.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PistonDrive {
    z_rest_m: f64,
    /// Segments in time order; never empty. The first is the one active now.
    segments: Vec<Segment>,
    /// A stop's fade to rest, while it runs (the last segment, at rest, starts at its end).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fade: Option<Fade>,
}

/// A stop's fade: from `t0_s` over `ramp_s` the motion is scaled by 1 − s((t − t0)/T).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct Fade {
    t0_s: f64,
    ramp_s: f64,
}

impl Fade {
    fn end_s(&self) -> f64 {
        self.t0_s + self.ramp_s
    }

    fn covers(&self, t_s: f64) -> bool {
        t_s >= self.t0_s && t_s < self.end_s()
    }

    /// How far the fade is at `t_s`, v in [0, 1].
    fn progress(&self, t_s: f64) -> f64 {
        ((t_s - self.t0_s) / self.ramp_s).clamp(0.0, 1.0)
    }

    /// The fade factor g = 1 − s(v) and its first two time derivatives.
    fn factor(&self, t_s: f64) -> (f64, f64, f64) {
        let (s, ds, dds, _) = smootherstep(self.progress(t_s));
        (1.0 - s, -ds / self.ramp_s, -dds / (self.ramp_s * self.ramp_s))
    }
}

fn smootherstep(u: f64) -> (f64, f64, f64, f64) {
    // s, s', s'', ∫_0^u s
    let u2 = u * u;
    let u3 = u2 * u;
    let s = u3 * (10.0 + u * (-15.0 + 6.0 * u));
    let ds = 30.0 * u2 * (1.0 - u) * (1.0 - u);
    let dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u);
    let is = u2 * u2 * (2.5 + u * (-3.0 + u));
    (s, ds, dds, is)
}

impl PistonDrive {
    /// A steady drive about `z_rest_m` with the given setting from t = 0.
    pub fn new(z_rest_m: f64, setting: DriveSetting) -> Self {
        PistonDrive {
            z_rest_m,
            segments: vec![Segment { from: setting, to: setting, t0_s: 0.0, ramp_s: 0.0, theta0_rad: 0.0 }],
            fade: None,
        }
    }

    fn segment(&self, t_s: f64) -> &Segment {
        let k = self.segments.iter().rposition(|s| s.t0_s <= t_s).unwrap_or(0);
        &self.segments[k]
    }

    fn last(&self) -> &Segment {
        // `segments` is never empty (constructor and retarget keep one).
        &self.segments[self.segments.len() - 1]
    }

    /// Rest position (m).
    pub fn rest_m(&self) -> f64 {
        self.z_rest_m
    }

    /// The setting the drive is heading for, after every queued ramp.
    pub fn target(&self) -> DriveSetting {
        self.last().to
    }

    /// Progress in [0, 1] of the ramp active at `t_s` (1 when idle).
    pub fn ramp_progress(&self, t_s: f64) -> f64 {
        match self.fade {
            Some(f) if f.covers(t_s) => f.progress(t_s),
            _ => self.segment(t_s).progress(t_s),
        }
    }

    /// Time at which the last queued ramp ends (s).
    pub fn settled_at_s(&self) -> f64 {
        self.last().end_s()
    }

    /// Instantaneous (A, f, φ) at `t_s`.
    pub fn setting_at(&self, t_s: f64) -> DriveSetting {
        let mut s = self.segment(t_s).setting_at(t_s);
        if let Some(f) = self.fade.filter(|f| f.covers(t_s)) {
            s.amplitude_m *= f.factor(t_s).0;
        }
        s
    }

    /// Position, velocity and acceleration at `t_s`, exact (analytic derivatives).
    pub fn kinematics(&self, t_s: f64) -> Kinematics1d {
        let k = self.segment_kinematics(t_s);
        let Some(f) = self.fade.filter(|f| f.covers(t_s)) else {
            return k;
        };
        // z = z_rest + g w with w = z_running − z_rest: (g w)'' = g w'' + 2 g' w' + g'' w.
        let (g, g1, g2) = f.factor(t_s);
        let w = k.z_m - self.z_rest_m;
        Kinematics1d {
            z_m: self.z_rest_m + g * w,
            v_mps: g * k.v_mps + g1 * w,
            a_mps2: g * k.a_mps2 + 2.0 * g1 * k.v_mps + g2 * w,
        }
    }

    /// The segments' motion at `t_s`, without a stop's fade.
    fn segment_kinematics(&self, t_s: f64) -> Kinematics1d {
        let seg = self.segment(t_s);
        let (theta, dtheta, ddtheta) = seg.carrier(t_s);
        let u = seg.progress(t_s);
        let (s, ds, dds, _) = smootherstep(u);
        let inv_t = if seg.ramp_s > 0.0 && u > 0.0 && u < 1.0 { 1.0 / seg.ramp_s } else { 0.0 };
        let d_amp = seg.to.amplitude_m - seg.from.amplitude_m;
        let d_phi = seg.to.phase_rad - seg.from.phase_rad;
        let amp = seg.from.amplitude_m + d_amp * s;
        let amp1 = d_amp * ds * inv_t;
        let amp2 = d_amp * dds * inv_t * inv_t;
        let phi = seg.from.phase_rad + d_phi * s;
        let phi1 = d_phi * ds * inv_t;
        let phi2 = d_phi * dds * inv_t * inv_t;
        let big = theta + phi;
        let big1 = dtheta + phi1;
        let big2 = ddtheta + phi2;
        let (sn, cs) = big.sin_cos();
        Kinematics1d {
            z_m: self.z_rest_m + amp * sn,
            v_mps: amp1 * sn + amp * big1 * cs,
            a_mps2: amp2 * sn + 2.0 * amp1 * big1 * cs + amp * (big2 * cs - big1 * big1 * sn),
        }
    }

    /// Ramps to `target` over `ramp_s`, starting at `t_s` — or, if a ramp is still running
    /// or queued then, as soon as the last one ends. Returns the time the new ramp starts.
    /// A zero-length ramp is a step change of the setting (continuous in position only if
    /// amplitude and phase do not change: callers should ramp).
    pub fn retarget(&mut self, t_s: f64, target: DriveSetting, ramp_s: f64) -> f64 {
        self.retarget_after(t_s, t_s, target, ramp_s)
    }

    /// [`PistonDrive::retarget`] at `t_s` whose ramp starts no earlier than `not_before_s`
    /// (≥ `t_s`): the drive of a piston that must start together with the other one, which has
    /// a longer queue. Until then the drive does what it did.
    pub fn retarget_after(&mut self, t_s: f64, not_before_s: f64, target: DriveSetting, ramp_s: f64) -> f64 {
        self.forget_before(t_s);
        let last = *self.last();
        let start = t_s.max(not_before_s).max(last.end_s());
        let (theta, ..) = last.carrier(start);
        let ramp_s = ramp_s.max(0.0);
        let from = if ramp_s == 0.0 { target } else { last.setting_at(start) };
        let seg = Segment { from, to: target, t0_s: start, ramp_s, theta0_rad: theta };
        if start <= t_s && self.segments.len() == 1 && last.t0_s == start {
            self.segments[0] = seg;
        } else {
            self.segments.push(seg);
        }
        start
    }

    /// Forgets the segments superseded before `t_s`, and a fade that has ended.
    fn forget_before(&mut self, t_s: f64) {
        let active = self.segments.iter().rposition(|s| s.t0_s <= t_s).unwrap_or(0);
        self.segments.drain(..active);
        if self.fade.is_some_and(|f| f.end_s() <= t_s) {
            self.fade = None;
        }
    }

    /// Whether a ramp or a stop's fade is running or queued at `t_s`.
    pub fn is_ramping(&self, t_s: f64) -> bool {
        self.pending_ramps(t_s) > 0
    }

    /// Stops the drive from `t_s`: every ramp that has not started is dropped, and the drive
    /// comes to rest (`target`, whose amplitude is 0) over `ramp_s` (> 0). If nothing is
    /// running or queued, this is [`PistonDrive::retarget`]; otherwise the motion there is
    /// (a running ramp included) is faded out, so z, z' and z'' stay continuous. Returns the
    /// time the stop starts: `t_s`.
    pub fn stop(&mut self, t_s: f64, target: DriveSetting, ramp_s: f64) -> f64 {
        debug_assert!(target.amplitude_m == 0.0, "a stop ends at rest, not at A = {}", target.amplitude_m);
        debug_assert!(ramp_s > 0.0, "a stop needs a ramp, not {ramp_s} s");
        if !self.is_ramping(t_s) {
            return self.retarget(t_s, target, ramp_s);
        }
        self.forget_before(t_s);
        if let Some(f) = self.fade {
            // Already fading: the fade goes on; the setting at rest becomes the new one.
            let rest = self.segments.len() - 1;
            self.segments[rest].from = target;
            self.segments[rest].to = target;
            return f.t0_s.max(t_s);
        }
        // Ramps queued behind the running one never start.
        self.segments.retain(|s| s.t0_s <= t_s);
        let fade = Fade { t0_s: t_s, ramp_s };
        let (theta, ..) = self.last().carrier(fade.end_s());
        self.segments.push(Segment {
            from: target,
            to: target,
            t0_s: fade.end_s(),
            ramp_s: 0.0,
            theta0_rad: theta,
        });
        self.fade = Some(fade);
        t_s
    }

    /// An upper bound of |z''(t)| (m/s²) over all time, ramps included: with
    /// z = A(t) sin Θ(t), |z''| ≤ |A''| + 2|A'||Θ'| + A(|Θ''| + Θ'²), and over a ramp of length
    /// T the smootherstep gives |s'| ≤ 15/8, |s''| ≤ 10/√3 (≈ 5.774), so |A'| ≤ 15ΔA/(8T),
    /// |A''| ≤ 5.774ΔA/T², Θ' ≤ 2π f_max + 15|Δφ|/(8T), |Θ''| ≤ 2π·15|Δf|/(8T) + 5.774|Δφ|/T².
    /// The event-driven engine uses it to step collision predictions safely.
    ///
    /// During a stop's fade z'' = g w'' + 2 g' w' + g'' w with |g| ≤ 1, |g'| ≤ 15/(8T),
    /// |g''| ≤ 10/(√3 T²), |w| ≤ A_max and |w'| ≤ |A'| + A Θ'.
    pub fn acceleration_bound_mps2(&self) -> f64 {
        let running = self.segments.iter().map(|s| ramp_bounds(s.from, s.to, s.ramp_s).1).fold(0.0, f64::max);
        let Some(f) = self.fade else {
            return running;
        };
        let speed = self.segments.iter().map(|s| ramp_bounds(s.from, s.to, s.ramp_s).0).fold(0.0, f64::max);
        let (s1, s2) = (15.0 / 8.0, 10.0 / 3f64.sqrt());
        running + 2.0 * s1 / f.ramp_s * speed + s2 / (f.ramp_s * f.ramp_s) * self.max_excursion_m()
    }

    /// Ramps queued or running at `t_s` (segments that have not ended yet, and a stop's fade).
    pub fn pending_ramps(&self, t_s: f64) -> usize {
        match self.fade.filter(|f| f.end_s() > t_s) {
            // The motion under the fade is the fade's; count what is queued behind it.
            Some(f) => 1 + self.segments.iter().filter(|s| s.ramp_s > 0.0 && s.t0_s >= f.end_s()).count(),
            // A ramp cut short by the next segment (a stop's rest) ends where that one starts.
            None => (0..self.segments.len())
                .filter(|&k| {
                    let s = &self.segments[k];
                    let end = self.segments.get(k + 1).map_or(s.end_s(), |next| s.end_s().min(next.t0_s));
                    s.ramp_s > 0.0 && end > t_s
                })
                .count(),
        }
    }

    /// Largest |z − z_rest| the drive reaches, now or after its queued ramps.
    pub fn max_excursion_m(&self) -> f64 {
        self.segments.iter().map(|s| s.from.amplitude_m.max(s.to.amplitude_m)).fold(0.0, f64::max)
    }
}

/// Upper bounds of |z'| (m/s) and |z''| (m/s²) while a drive ramps from `from` to `to` over
/// `ramp_s` and after (see [`PistonDrive::acceleration_bound_mps2`]): |z'| ≤ |A'| + A Θ' and
/// |z''| ≤ |A''| + 2|A'||Θ'| + A(|Θ''| + Θ'²). A zero-length ramp that changes the setting
/// steps the piston: its bounds are infinite.
fn ramp_bounds(from: DriveSetting, to: DriveSetting, ramp_s: f64) -> (f64, f64) {
    let two_pi = 2.0 * std::f64::consts::PI;
    let (s1, s2) = (15.0 / 8.0, 10.0 / 3f64.sqrt());
    let a_max = from.amplitude_m.abs().max(to.amplitude_m.abs());
    let f_max = from.frequency_hz.abs().max(to.frequency_hz.abs());
    let da = (to.amplitude_m - from.amplitude_m).abs();
    let df = (to.frequency_hz - from.frequency_hz).abs();
    let dp = (to.phase_rad - from.phase_rad).abs();
    let (mut a1, mut a2, mut th1, mut th2) = (0.0, 0.0, two_pi * f_max, 0.0);
    if ramp_s > 0.0 {
        a1 = s1 * da / ramp_s;
        a2 = s2 * da / (ramp_s * ramp_s);
        th1 += s1 * dp / ramp_s;
        th2 = two_pi * s1 * df / ramp_s + s2 * dp / (ramp_s * ramp_s);
    } else if from != to {
        return (f64::INFINITY, f64::INFINITY);
    }
    (a1 + a_max * th1, a2 + 2.0 * a1 * th1 + a_max * (th2 + th1 * th1))
}

/// Where every wall is at one instant, and how fast it moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallFrame {
    /// Bottom piston plane z (m).
    pub z_bottom_m: f64,
    /// Top piston plane z (m).
    pub z_top_m: f64,
    /// Bottom piston velocity (m/s).
    pub v_bottom_mps: f64,
    /// Top piston velocity (m/s).
    pub v_top_mps: f64,
    /// z displacement of the box (side walls, partitions) in whole-box mode, else 0.
    pub box_dz_m: f64,
    /// z velocity of the side walls and partitions (whole-box mode), else 0.
    pub box_vz_mps: f64,
}

/// One partition rectangle resolved for contact tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PartitionGeom {
    /// Axis the plate is normal to.
    pub axis: PartitionAxis,
    /// Half extent of the plate along its in-plane horizontal axis (m).
    pub half_span_m: f64,
    /// z range of the plate in the cell frame (m).
    pub z_lo_m: f64,
    /// z range of the plate in the cell frame (m).
    pub z_hi_m: f64,
}

/// The cell's walls and their drives.
#[derive(Clone, Debug, PartialEq)]
pub struct Walls {
    /// Half width along x (m).
    pub half_x_m: f64,
    /// Half width along y (m).
    pub half_y_m: f64,
    /// Bottom piston drive (also the box drive in whole-box mode).
    pub bottom: PistonDrive,
    /// Top piston drive.
    pub top: PistonDrive,
    /// Motion mode.
    pub motion: CellMotion,
    /// Partitions.
    pub partitions: Vec<PartitionGeom>,
}

impl Walls {
    /// Builds the walls of a validated cell configuration.
    pub fn from_config(c: &CellConfig) -> Self {
        let setting = |p: &super::config::PistonConfig| DriveSetting {
            amplitude_m: p.amplitude_m,
            frequency_hz: c.frequency_hz,
            phase_rad: p.phase_rad,
        };
        let partitions = c
            .partitions
            .iter()
            .map(|p: &PartitionConfig| PartitionGeom {
                axis: p.normal_axis,
                half_span_m: match p.normal_axis {
                    PartitionAxis::X => c.width_y_m / 2.0,
                    PartitionAxis::Y => c.width_x_m / 2.0,
                },
                z_lo_m: p.z_center_m - p.height_m / 2.0,
                z_hi_m: p.z_center_m + p.height_m / 2.0,
            })
            .collect();
        Walls {
            half_x_m: c.width_x_m / 2.0,
            half_y_m: c.width_y_m / 2.0,
            bottom: PistonDrive::new(-c.piston_gap_m / 2.0, setting(&c.bottom)),
            top: PistonDrive::new(c.piston_gap_m / 2.0, setting(&c.top)),
            motion: c.motion,
            partitions,
        }
    }

    /// Number of walls (6 fixed + partitions).
    pub fn count(&self) -> usize {
        WallId::FIXED_COUNT + self.partitions.len()
    }

    /// Wall positions at `t_pos` with velocities at `t_vel` (the Verlet scheme evaluates the
    /// dashpot at the half step).
    pub fn frame(&self, t_pos: f64, t_vel: f64) -> WallFrame {
        let b = self.bottom.kinematics(t_pos);
        let bv = self.bottom.kinematics(t_vel).v_mps;
        match self.motion {
            CellMotion::WholeBox => {
                let dz = b.z_m - self.bottom.rest_m();
                WallFrame {
                    z_bottom_m: b.z_m,
                    z_top_m: self.top.rest_m() + dz,
                    v_bottom_mps: bv,
                    v_top_mps: bv,
                    box_dz_m: dz,
                    box_vz_mps: bv,
                }
            }
            CellMotion::OpposedPistons => {
                let t = self.top.kinematics(t_pos);
                WallFrame {
                    z_bottom_m: b.z_m,
                    z_top_m: t.z_m,
                    v_bottom_mps: bv,
                    v_top_mps: self.top.kinematics(t_vel).v_mps,
                    box_dz_m: 0.0,
                    box_vz_mps: 0.0,
                }
            }
        }
    }
}

/// A grain–wall contact found by [`for_each_wall_contact`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallTouch {
    /// Which wall.
    pub wall: WallId,
    /// Offset from the wall's closest point to the grain centre.
    pub d: Vector3<f64>,
    /// |d| (m).
    pub dist_m: f64,
    /// Overlap δ = |d| − R < 0 (m).
    pub overlap_m: f64,
    /// Wall surface velocity at the contact (m/s).
    pub wall_velocity_mps: Vector3<f64>,
}

/// Calls `f` for every wall that grain (centre `r`, radius `radius`) overlaps, in wall
/// order. Planes: pistons and side walls; rectangles: partitions (face, edge and corner
/// contacts through the closest point on the rectangle).
#[inline(always)]
pub fn for_each_wall_contact(
    walls: &Walls,
    frame: &WallFrame,
    r: &Vector3<f64>,
    radius: f64,
    mut f: impl FnMut(WallTouch),
) {
    let box_v = Vector3::new(0.0, 0.0, frame.box_vz_mps);
    let db = r.z - frame.z_bottom_m;
    if db < radius {
        f(WallTouch {
            wall: WallId::BOTTOM,
            d: Vector3::new(0.0, 0.0, db),
            dist_m: db,
            overlap_m: db - radius,
            wall_velocity_mps: Vector3::new(0.0, 0.0, frame.v_bottom_mps),
        });
    }
    let dt = frame.z_top_m - r.z;
    if dt < radius {
        f(WallTouch {
            wall: WallId::TOP,
            d: Vector3::new(0.0, 0.0, -dt),
            dist_m: dt,
            overlap_m: dt - radius,
            wall_velocity_mps: Vector3::new(0.0, 0.0, frame.v_top_mps),
        });
    }
    let dxm = r.x + walls.half_x_m;
    if dxm < radius {
        f(WallTouch {
            wall: WallId::X_MINUS,
            d: Vector3::new(dxm, 0.0, 0.0),
            dist_m: dxm,
            overlap_m: dxm - radius,
            wall_velocity_mps: box_v,
        });
    }
    let dxp = walls.half_x_m - r.x;
    if dxp < radius {
        f(WallTouch {
            wall: WallId::X_PLUS,
            d: Vector3::new(-dxp, 0.0, 0.0),
            dist_m: dxp,
            overlap_m: dxp - radius,
            wall_velocity_mps: box_v,
        });
    }
    let dym = r.y + walls.half_y_m;
    if dym < radius {
        f(WallTouch {
            wall: WallId::Y_MINUS,
            d: Vector3::new(0.0, dym, 0.0),
            dist_m: dym,
            overlap_m: dym - radius,
            wall_velocity_mps: box_v,
        });
    }
    let dyp = walls.half_y_m - r.y;
    if dyp < radius {
        f(WallTouch {
            wall: WallId::Y_PLUS,
            d: Vector3::new(0.0, -dyp, 0.0),
            dist_m: dyp,
            overlap_m: dyp - radius,
            wall_velocity_mps: box_v,
        });
    }
    for (k, p) in walls.partitions.iter().enumerate() {
        let z = r.z - frame.box_dz_m;
        let (normal_coord, span_coord) = match p.axis {
            PartitionAxis::X => (r.x, r.y),
            PartitionAxis::Y => (r.y, r.x),
        };
        if normal_coord.abs() >= radius {
            continue;
        }
        let cz = z.clamp(p.z_lo_m, p.z_hi_m);
        let cs = span_coord.clamp(-p.half_span_m, p.half_span_m);
        let (dn, ds, dz) = (normal_coord, span_coord - cs, z - cz);
        let dist2 = dn * dn + ds * ds + dz * dz;
        if dist2 >= radius * radius {
            continue;
        }
        let mut dist = dist2.sqrt();
        let d = if dist > 1e-15 {
            match p.axis {
                PartitionAxis::X => Vector3::new(dn, ds, dz),
                PartitionAxis::Y => Vector3::new(ds, dn, dz),
            }
        } else {
            // Centre exactly on the plate: push along the plate normal.
            dist = 1e-15;
            match p.axis {
                PartitionAxis::X => Vector3::new(dist, 0.0, 0.0),
                PartitionAxis::Y => Vector3::new(0.0, dist, 0.0),
            }
        };
        f(WallTouch {
            wall: WallId((WallId::FIXED_COUNT + k) as u8),
            d,
            dist_m: dist,
            overlap_m: dist - radius,
            wall_velocity_mps: box_v,
        });
    }
}

#[cfg(test)]
mod tests {
    //! Drive kinematics (PHYSICS.md §1.7, §3: pistons driven as z_rest + A sin(2πft + φ); A, f
    //! and φ are the instrument's tunable parameters, changed by telecommand). The ramp is a
    //! quintic smootherstep, so z, v and a must be continuous across its start and end, and
    //! the analytic v and a must be the derivatives of z.
    use super::*;
    use std::f64::consts::PI;

    const Z_REST: f64 = -0.020;

    fn setting(amplitude_m: f64, frequency_hz: f64, phase_rad: f64) -> DriveSetting {
        DriveSetting { amplitude_m, frequency_hz, phase_rad }
    }

    /// 5 → 2 mm, 10 → 15 Hz, φ 0 → π/2 over 0.3 s, started at t0 = 0.1237 s (1.237 periods:
    /// mid-period, Θ(t0) = 2π·1.237 is far from a zero of sin and cos).
    const T0: f64 = 0.1237;
    const RAMP: f64 = 0.3;
    fn ramped() -> PistonDrive {
        let mut d = PistonDrive::new(Z_REST, setting(0.005, 10.0, 0.0));
        d.retarget(T0, setting(0.002, 15.0, PI / 2.0), RAMP);
        d
    }

    // Bounds on |v|, |a|, |jerk| over the ramp, from z = A sin Θ with |A| ≤ 5 mm,
    // |A'| ≤ ΔA·max s'/T = 3 mm·1.875/0.3 s, Θ' ≤ 2π·15 + (π/2)·1.875/0.3, |s''| ≤ 5.78:
    // |v| ≤ |A'| + A|Θ'| ≈ 0.54 m/s, |a| ≈ 60 m/s², |jerk| ≈ 7·10³ m/s³ (rounded up).
    const V_BOUND: f64 = 0.6;
    const A_BOUND: f64 = 80.0;
    const J_BOUND: f64 = 1.0e4;

    /// Largest jumps of z, v, a between t_c − ε (as `before` drives it) and t_c + ε (as
    /// `after` does) a C²-continuous motion can show: 2ε·sup|v|, 2ε·sup|a|, 2ε·sup|jerk|
    /// (mean value theorem), plus rounding.
    fn continuity_violations(before: &PistonDrive, after: &PistonDrive, t_c: f64) -> Vec<String> {
        let mut bad = Vec::new();
        for eps in [1e-5, 1e-6, 1e-7, 1e-8] {
            let (b, a) = (before.kinematics(t_c - eps), after.kinematics(t_c + eps));
            let checks = [
                ("z", (a.z_m - b.z_m).abs(), 2.0 * eps * V_BOUND + 1e-15),
                ("v", (a.v_mps - b.v_mps).abs(), 2.0 * eps * A_BOUND + 1e-12),
                ("a", (a.a_mps2 - b.a_mps2).abs(), 2.0 * eps * J_BOUND + 1e-10),
            ];
            for (what, jump, bound) in checks {
                if jump > bound {
                    bad.push(format!("t = {t_c} ± {eps:e}: |Δ{what}| = {jump:e} > {bound:e}"));
                }
            }
        }
        bad
    }

    #[test]
    fn ramp_is_continuous_in_z_v_a_at_its_start_and_end() {
        // Start: the steady 5 mm / 10 Hz drive just before t0 against the ramped one just
        // after; end: the ramped drive on both sides of t0 + T.
        let steady = PistonDrive::new(Z_REST, setting(0.005, 10.0, 0.0));
        let d = ramped();
        let mut bad = continuity_violations(&steady, &d, T0);
        bad.extend(continuity_violations(&d, &d, T0 + RAMP));
        assert!(bad.is_empty(), "{bad:#?}");
        // Control: the same check catches a step change. Ramp 0 from 5 to 2 mm jumps z by
        // 3 mm·|sin Θ(t0)| = 3 mm·|sin(2π·1.237)| ≈ 3.0 mm, and a ramp of 1 µs, far shorter
        // than the 10 µs offsets, makes z, v and a jump too.
        let mut step = steady.clone();
        step.retarget(T0, setting(0.002, 10.0, 0.0), 0.0);
        assert!(!continuity_violations(&steady, &step, T0).is_empty(), "a 3 mm step went unnoticed");
        let mut fast = steady.clone();
        fast.retarget(T0, setting(0.002, 10.0, 0.0), 1e-6);
        assert!(!continuity_violations(&steady, &fast, T0).is_empty(), "a 1 µs ramp went unnoticed");
    }

    #[test]
    fn ramp_setting_follows_smootherstep_and_ends_on_target() {
        let d = ramped();
        assert_eq!(d.setting_at(T0), setting(0.005, 10.0, 0.0));
        assert_eq!(d.setting_at(T0 - 1.0), setting(0.005, 10.0, 0.0));
        // At and after the end the setting is the target to rounding (the lerp a + (b − a)·1
        // may differ from b by an ulp or two): 1e-14 relative.
        assert_eq!(d.target(), setting(0.002, 15.0, PI / 2.0));
        for t in [T0 + RAMP, T0 + 10.0] {
            let (got, want) = (d.setting_at(t), d.target());
            assert!((got.amplitude_m - want.amplitude_m).abs() <= 1e-14 * want.amplitude_m, "{got:?}");
            assert!((got.frequency_hz - want.frequency_hz).abs() <= 1e-14 * want.frequency_hz, "{got:?}");
            assert!((got.phase_rad - want.phase_rad).abs() <= 1e-14 * want.phase_rad, "{got:?}");
        }
        assert_eq!((d.ramp_progress(T0), d.ramp_progress(T0 + RAMP + 1e-9)), (0.0, 1.0));
        assert!((d.ramp_progress(T0 + RAMP) - 1.0).abs() < 1e-15);
        assert!((d.ramp_progress(T0 + 0.1) - 1.0 / 3.0).abs() < 1e-15);
        // s(1/2) = 1/2: the midpoint setting is the mean, to rounding (1e-15 relative).
        let mid = d.setting_at(T0 + RAMP / 2.0);
        assert!((mid.amplitude_m - 0.0035).abs() < 1e-17, "{mid:?}");
        assert!((mid.frequency_hz - 12.5).abs() < 1e-13, "{mid:?}");
        assert!((mid.phase_rad - PI / 4.0).abs() < 1e-15, "{mid:?}");
        assert_eq!(d.max_excursion_m(), 0.005);
        // After the ramp: z = z_rest + A1 sin(θ_end + 2π f1 (t − t0 − T) + φ1), with the carrier
        // phase θ_end = 2π f0 t0 + 2π T (f0 + f1)/2 (∫ s du = 1/2 over the ramp). 1e-12 m.
        let theta_end = 2.0 * PI * 10.0 * T0 + 2.0 * PI * RAMP * 12.5;
        for k in 0..50 {
            let t = T0 + RAMP + 0.0131 * k as f64;
            let want = Z_REST + 0.002 * (theta_end + 2.0 * PI * 15.0 * (t - T0 - RAMP) + PI / 2.0).sin();
            let got = d.kinematics(t).z_m;
            assert!((got - want).abs() < 1e-12, "t = {t}: z = {got}, want {want}");
        }
    }

    #[test]
    fn analytic_v_and_a_are_the_derivatives_of_z_along_the_ramp() {
        // Central differences with h = 1 µs: truncation h²/6·|z'''| ≤ 2e-9 m/s and
        // h²/6·|z''''| ≤ 1e-6 m/s², round-off ~1e-11 m/s; tolerance 1e-5 of the largest |v|
        // (|a|) on the grid, so a missing term (e.g. 2A'Θ' cos Θ ≈ 4 m/s², or A φ' ≈ 0.03
        // m/s) fails.
        let d = ramped();
        let h = 1e-6;
        let n = 4000;
        let (t_lo, t_hi) = (T0 - 0.02, T0 + RAMP + 0.02);
        let ts: Vec<f64> = (0..=n).map(|k| t_lo + (t_hi - t_lo) * k as f64 / n as f64).collect();
        let v_max = ts.iter().map(|&t| d.kinematics(t).v_mps.abs()).fold(0.0, f64::max);
        let a_max = ts.iter().map(|&t| d.kinematics(t).a_mps2.abs()).fold(0.0, f64::max);
        assert!(v_max > 0.1 && a_max > 10.0, "v_max = {v_max}, a_max = {a_max}");
        let (mut worst_v, mut worst_a) = (0.0f64, 0.0f64);
        for &t in &ts {
            let (m, c, p) = (d.kinematics(t - h), d.kinematics(t), d.kinematics(t + h));
            let v_fd = (p.z_m - m.z_m) / (2.0 * h);
            let a_fd = (p.v_mps - m.v_mps) / (2.0 * h);
            worst_v = worst_v.max((v_fd - c.v_mps).abs() / v_max);
            worst_a = worst_a.max((a_fd - c.a_mps2).abs() / a_max);
        }
        assert!(worst_v < 1e-5, "worst relative error of v: {worst_v:e}");
        assert!(worst_a < 1e-5, "worst relative error of a: {worst_a:e}");
    }

    #[test]
    fn a_stop_during_a_ramp_fades_to_rest_continuously_with_true_derivatives() {
        // The ramp runs from T0 over 0.3 s with another queued behind it; a stop at T0 + 0.1
        // over 0.05 s drops the queued one and fades the running motion out: continuous in z,
        // v, a at both ends, v and a the derivatives of z (central differences), at rest
        // after, and inside the acceleration bound the event-driven engine relies on. The
        // fade's jerk reaches 60·A/T³ ≈ 2.4·10³ m/s³ at its ends, hence the looser jerk bound.
        let mut d = ramped();
        d.retarget(T0, setting(0.004, 15.0, PI / 2.0), 0.2);
        let before = d.clone();
        let (t_stop, ramp) = (T0 + 0.1, 0.05);
        assert_eq!(d.stop(t_stop, setting(0.0, 15.0, PI / 2.0), ramp), t_stop);
        assert_eq!(d.settled_at_s(), t_stop + ramp);
        assert_eq!(d.pending_ramps(t_stop), 1);
        assert_eq!(d.target(), setting(0.0, 15.0, PI / 2.0));
        let mut bad = Vec::new();
        for (t_c, a, b) in [(t_stop, &before, &d), (t_stop + ramp, &d, &d)] {
            for eps in [1e-7, 1e-8] {
                let (x, y) = (a.kinematics(t_c - eps), b.kinematics(t_c + eps));
                if (x.z_m - y.z_m).abs() > 2.0 * eps * V_BOUND + 1e-15
                    || (x.v_mps - y.v_mps).abs() > 2.0 * eps * A_BOUND + 1e-12
                    || (x.a_mps2 - y.a_mps2).abs() > 2.0 * eps * 1e5 + 1e-10
                {
                    bad.push(format!("t = {t_c} ± {eps:e}: {x:?} vs {y:?}"));
                }
            }
        }
        assert!(bad.is_empty(), "{bad:#?}");
        let h = 1e-6;
        let bound = d.acceleration_bound_mps2();
        for k in 1..500 {
            let t = t_stop + ramp * f64::from(k) / 500.0;
            let (m, c, p) = (d.kinematics(t - h), d.kinematics(t), d.kinematics(t + h));
            assert!(((p.z_m - m.z_m) / (2.0 * h) - c.v_mps).abs() < 1e-6, "v at {t}");
            assert!(((p.v_mps - m.v_mps) / (2.0 * h) - c.a_mps2).abs() < 1e-3, "a at {t}");
            assert!(c.a_mps2.abs() <= bound, "|a| = {} above the bound {bound} at {t}", c.a_mps2);
            assert!(d.setting_at(t).amplitude_m <= 0.005, "{:?}", d.setting_at(t));
        }
        for t in [t_stop + ramp, t_stop + ramp + 0.3, T0 + 1.0] {
            assert_eq!(d.kinematics(t), Kinematics1d { z_m: Z_REST, v_mps: 0.0, a_mps2: 0.0 }, "t = {t}");
        }
        // Before the stop nothing changed.
        for k in 0..100 {
            let t = T0 + 0.1 * f64::from(k) / 100.0;
            assert_eq!(d.kinematics(t), before.kinematics(t));
        }
        // A command after the stop starts from rest when the stop ends.
        let start = d.retarget(t_stop + 0.01, setting(0.002, 15.0, 0.0), 0.1);
        assert_eq!(start, t_stop + ramp);
        assert!(d.kinematics(start + 0.05).z_m != Z_REST);
    }

    #[test]
    fn steady_drive_is_the_plain_sinusoid() {
        // z = z_rest + A sin(2πft + φ) exactly (same floating-point expression); v = Aω cos,
        // a = −Aω² sin to 1e-12 relative.
        let (amp, f, phi) = (0.005, 10.0, 0.3);
        let d = PistonDrive::new(Z_REST, setting(amp, f, phi));
        let w = 2.0 * PI * f;
        for k in 0..2000 {
            let t = 0.000_713 * k as f64;
            let arg = 2.0 * PI * f * t + phi;
            let kin = d.kinematics(t);
            assert_eq!(kin.z_m, Z_REST + amp * arg.sin(), "t = {t}");
            assert!((kin.v_mps - amp * w * arg.cos()).abs() <= 1e-12 * amp * w, "t = {t}");
            assert!((kin.a_mps2 + amp * w * w * arg.sin()).abs() <= 1e-12 * amp * w * w, "t = {t}");
            assert_eq!(d.setting_at(t), setting(amp, f, phi));
        }
        assert_eq!(d.ramp_progress(0.5), 1.0);
    }

    #[test]
    fn step_retarget_to_the_same_amplitude_keeps_position_continuous() {
        // Ramp 0, 10 → 15 Hz, same A and φ: z(t0) is the same before and after (1e-15 m), z
        // stays within 2ε·sup|v| across t0, and afterwards the carrier runs at 15 Hz from the
        // phase it had: z = z_rest + A sin(2π·10·t0 + 2π·15 (t − t0)). v jumps by design
        // (A(ω1 − ω0) cos Θ): callers should ramp.
        let before = PistonDrive::new(Z_REST, setting(0.005, 10.0, 0.0));
        let mut d = before.clone();
        d.retarget(T0, setting(0.005, 15.0, 0.0), 0.0);
        assert_eq!(d.ramp_progress(T0), 1.0);
        assert_eq!(d.target(), setting(0.005, 15.0, 0.0));
        assert!((d.kinematics(T0).z_m - before.kinematics(T0).z_m).abs() < 1e-15);
        for eps in [1e-5, 1e-7, 1e-9] {
            let jump = (d.kinematics(T0 + eps).z_m - d.kinematics(T0 - eps).z_m).abs();
            assert!(jump <= 2.0 * eps * V_BOUND + 1e-15, "ε = {eps:e}: |Δz| = {jump:e}");
        }
        for k in 1..40 {
            let t = T0 + 0.0071 * k as f64;
            let want = Z_REST + 0.005 * (2.0 * PI * 10.0 * T0 + 2.0 * PI * 15.0 * (t - T0)).sin();
            assert!((d.kinematics(t).z_m - want).abs() < 1e-12, "t = {t}");
        }
    }

    #[test]
    fn retarget_during_a_ramp_is_continuous_in_z_v_a() {
        // A second command 0.1 s into the 0.3 s ramp (3 mm, 12 Hz, φ = 1 over 0.5 s). The
        // motion is C² only if the new ramp starts with the old ramp's A', f', φ'.
        let d = ramped();
        let t1 = T0 + 0.1;
        let mut e = d.clone();
        e.retarget(t1, setting(0.003, 12.0, 1.0), 0.5);
        let bad = continuity_violations(&d, &e, t1);
        assert!(bad.is_empty(), "{bad:#?}");
    }
}
