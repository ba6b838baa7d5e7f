//! Kolmogorov–Smirnov tests of the thesis (PHYSICS.md §4.2, A9).
//!
//! * T_z: the z positions in a range (the constraint-free zone
//!   |z| ≤ (L − 2A)/2 for piston cells, |z| ≤ L/2 for the rigid box) against
//!   the uniform distribution.
//! * T_xy: the x positions against the y positions (two-sample test).
//!
//! The thesis's statistic is binned: the samples are put in k equal classes
//! (default k = [`CALIBRATED_CLASSES`] = 313), the empirical CDF F is read at the k class edges and
//! compared with the reference, D = max |F − U| over the edges, and
//! **T = D·√(k/2)**; H0 is rejected when T > K_α. Note that T does not grow
//! with the number of samples — it compares shapes only, which is why A9 asks
//! for k to be calibrated once. For reference the result also carries the
//! classic, unbinned statistic (D·√n one-sample, D·√(nm/(n+m)) two-sample),
//! compared against the same K_α.
//!
//! To pool snapshots (A9: every half period, second half of the run), pass the
//! concatenated samples.

use super::geometry::{CellExtent, ZRange};
use super::DiagnosticsError;
use nalgebra::Vector3;
use std::f64::consts::PI;

/// Asymptotic Kolmogorov critical value for α = 0.01, K_0.01 = 1.628 (to 4
/// figures, 1.6276) (PHYSICS.md §4.2, A9).
pub const K_0_01: f64 = 1.627_624_2;

/// Asymptotic Kolmogorov critical value for α = 0.05, K_0.05 = 1.358 (to 4
/// figures, 1.3581) (PHYSICS.md §4.2, A9).
pub const K_0_05: f64 = 1.358_098_9;

/// Kolmogorov distribution function P(K ≤ x) of the limiting KS statistic
/// (PHYSICS.md §4.2). Uses the theta-function form
/// √(2π)/x Σ exp(−(2j−1)²π²/(8x²)) for x < 1 and the alternating series
/// 1 − 2 Σ (−1)^{j−1} exp(−2j²x²) above. Returns 0 for x ≤ 0 or NaN.
pub fn kolmogorov_cdf(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return 0.0;
    }
    if x < 1.0 {
        small_x_cdf(x)
    } else {
        1.0 - large_x_survival(x)
    }
}

/// Kolmogorov survival function P(K > x) = 1 − [`kolmogorov_cdf`], the
/// asymptotic p-value of a KS statistic x (PHYSICS.md §4.2). Returns 1 for
/// x ≤ 0 or NaN.
pub fn kolmogorov_survival(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return 1.0;
    }
    if x < 1.0 {
        1.0 - small_x_cdf(x)
    } else {
        large_x_survival(x)
    }
}

fn small_x_cdf(x: f64) -> f64 {
    let c = -PI * PI / (8.0 * x * x);
    let mut sum = 0.0;
    for j in 1..=64_u32 {
        let odd = f64::from(2 * j - 1);
        let term = (c * odd * odd).exp();
        sum += term;
        if term <= 1e-18 * sum {
            break;
        }
    }
    (2.0 * PI).sqrt() / x * sum
}

fn large_x_survival(x: f64) -> f64 {
    let mut sum = 0.0;
    let mut sign = 1.0;
    for j in 1..=64_u32 {
        let jf = f64::from(j);
        let term = (-2.0 * jf * jf * x * x).exp();
        sum += sign * term;
        if term <= 1e-18 * sum.abs() {
            break;
        }
        sign = -sign;
    }
    (2.0 * sum).clamp(0.0, 1.0)
}

/// Critical value K_α of the asymptotic Kolmogorov distribution: the x with
/// P(K > x) = α (PHYSICS.md §4.2, A9). `None` unless 0 < α < 1.
/// K_0.01 = 1.6276, K_0.05 = 1.3581.
pub fn kolmogorov_quantile(alpha: f64) -> Option<f64> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return None;
    }
    // Survival ≈ 2 exp(−2x²) for large x: start the bracket above that.
    let mut hi = ((-(alpha / 2.0).ln()) / 2.0).max(0.0).sqrt() + 1.0;
    while kolmogorov_survival(hi) > alpha {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if kolmogorov_survival(mid) > alpha {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    Some(0.5 * (lo + hi))
}

/// The number of classes k of the thesis's binned KS statistic, calibrated once as PHYSICS.md
/// A9 asks and frozen: the k for which T_z of the reference set S (ℓ = 30, A = 5, L = 40 mm,
/// R = 0.5 mm, f = 10 Hz, ε = 0.9) reaches K_0.01 at N = 3525, EPL12's gas → cluster
/// threshold. T_z was measured at k = 100 for N = 2500 … 4500 (event engine, 10 s runs,
/// statistics from 5 s, `recordings/sweeps/ks-classes-calibration.toml`); a straight line
/// through the seven points gives T_z(3525) = 0.920 at k = 100, and since T = D·√(k/2) with D
/// the shape's distance, k = 100·(1.628/0.920)² = 313. The thesis does not give k;
/// docs/decisions/0009-ks-classes.md has the data and what the calibration changed.
pub const CALIBRATED_CLASSES: usize = 313;

/// The k of result files written before k was calibrated (A9's first guess, 100): the serde
/// default of their `ks_classes` fields, so that such files are recognised and not reused.
pub fn uncalibrated_classes() -> usize {
    100
}

/// Settings of a KS test (PHYSICS.md §4.2, A9). `Default`: k = [`CALIBRATED_CLASSES`]
/// classes, α = 0.01.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KsConfig {
    /// Number of equal classes k of the histogram (≥ 1).
    pub classes: usize,
    /// Significance level α, 0 < α < 1.
    pub alpha: f64,
}

impl Default for KsConfig {
    fn default() -> Self {
        Self { classes: CALIBRATED_CLASSES, alpha: 0.01 }
    }
}

impl KsConfig {
    /// The critical value K_α for this config's α ([`kolmogorov_quantile`]).
    pub fn critical_value(&self) -> Result<f64, DiagnosticsError> {
        kolmogorov_quantile(self.alpha).ok_or(DiagnosticsError::InvalidParameter {
            name: "alpha",
            value: self.alpha,
            reason: "must satisfy 0 < alpha < 1",
        })
    }

    fn checked_classes(&self) -> Result<usize, DiagnosticsError> {
        if self.classes == 0 {
            Err(DiagnosticsError::InvalidParameter {
                name: "classes",
                value: 0.0,
                reason: "need at least one class",
            })
        } else {
            Ok(self.classes)
        }
    }
}

/// Outcome of a KS test (PHYSICS.md §4.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KsResult {
    /// The thesis statistic T = D_binned·√(k/2).
    pub statistic: f64,
    /// K_α it is compared with.
    pub threshold: f64,
    /// `statistic > threshold`: H0 (uniform z, or same x and y distributions) rejected.
    pub rejects: bool,
    /// α used.
    pub alpha: f64,
    /// Number of classes k.
    pub classes: usize,
    /// Samples inside the analysed range (for T_xy: grains used, each giving one x and one y).
    pub n_used: usize,
    /// D read at the k class edges.
    pub d_binned: f64,
    /// D from the unbinned empirical CDF(s).
    pub d_exact: f64,
    /// Classic statistic: D_exact·√n (one-sample) or D_exact·√(n/2) (two-sample, n = m).
    pub classic_statistic: f64,
}

impl KsResult {
    /// Whether the classic (unbinned, √n-scaled) statistic exceeds K_α.
    pub fn classic_rejects(&self) -> bool {
        self.classic_statistic > self.threshold
    }
}

/// Class index of a value normalised to [0, 1] (1.0 goes in the last class).
fn class_of(u: f64, k: usize) -> usize {
    let b = (u * k as f64).floor();
    if b <= 0.0 {
        0
    } else {
        (b as usize).min(k - 1)
    }
}

/// Largest |F − U| at the class edges, for samples already mapped to [0, 1].
fn binned_uniform_d(normalised: &[f64], k: usize) -> f64 {
    let mut counts = vec![0_usize; k];
    for &u in normalised {
        counts[class_of(u, k)] += 1;
    }
    let n = normalised.len() as f64;
    let mut cumulative = 0_usize;
    let mut d: f64 = 0.0;
    for (j, c) in counts.iter().enumerate() {
        cumulative += c;
        let f = cumulative as f64 / n;
        let u = (j + 1) as f64 / k as f64;
        d = d.max((f - u).abs());
    }
    d
}

/// Unbinned one-sample D against U(0, 1); sorts `normalised` in place.
fn exact_uniform_d(normalised: &mut [f64]) -> f64 {
    normalised.sort_by(f64::total_cmp);
    let n = normalised.len() as f64;
    let mut d: f64 = 0.0;
    for (i, &u) in normalised.iter().enumerate() {
        let above = (i + 1) as f64 / n - u;
        let below = u - i as f64 / n;
        d = d.max(above).max(below);
    }
    d
}

/// One-sample KS test of `samples` against the uniform distribution on
/// `range` (PHYSICS.md §4.2, A9). Samples outside `range` or non-finite are
/// left out; `n_used` says how many remained. Errors if none remain or the
/// config is invalid.
pub fn ks_uniform_1d(
    samples: &[f64],
    range: ZRange,
    config: &KsConfig,
) -> Result<KsResult, DiagnosticsError> {
    let k = config.checked_classes()?;
    let threshold = config.critical_value()?;
    let mut normalised: Vec<f64> = samples
        .iter()
        .filter(|z| z.is_finite() && range.contains(**z))
        .map(|&z| range.normalise(z).clamp(0.0, 1.0))
        .collect();
    if normalised.is_empty() {
        return Err(DiagnosticsError::Empty { what: "samples inside the KS range" });
    }
    let n = normalised.len();
    let d_binned = binned_uniform_d(&normalised, k);
    let d_exact = exact_uniform_d(&mut normalised);
    let statistic = d_binned * (k as f64 / 2.0).sqrt();
    Ok(KsResult {
        statistic,
        threshold,
        rejects: statistic > threshold,
        alpha: config.alpha,
        classes: k,
        n_used: n,
        d_binned,
        d_exact,
        classic_statistic: d_exact * (n as f64).sqrt(),
    })
}

/// T_z: one-sample KS test of the grains' z positions against uniform on
/// `z_range` (PHYSICS.md §4.2, A9). Use
/// [`PistonCell::constraint_free_zone`](super::PistonCell::constraint_free_zone)
/// or [`RigidBox::ks_zone`](super::RigidBox::ks_zone) for the thesis's ranges.
pub fn ks_uniform_z(
    positions_m: &[Vector3<f64>],
    z_range: ZRange,
    config: &KsConfig,
) -> Result<KsResult, DiagnosticsError> {
    let z: Vec<f64> = positions_m.iter().map(|p| p.z).collect();
    ks_uniform_1d(&z, z_range, config)
}

/// T_xy: two-sample KS test between the x and the y positions
/// (PHYSICS.md §4.2; the thesis uses α = 0.01). Each coordinate is first
/// normalised to [0, 1] across the cell (x by `half_width_x_m`, y by
/// `half_width_y_m`), so a non-square cross-section compares shapes. Binned
/// statistic T = D·√(k/2) over k classes as for T_z. Grains whose x or y lies
/// outside the extent (or is non-finite) are left out.
///
/// Limitation of the thesis's test: a cluster that is symmetric under x ↔ y
/// (centred, or in a corner on the diagonal) gives identical x and y
/// distributions and is not flagged.
pub fn ks_two_sample_xy(
    positions_m: &[Vector3<f64>],
    extent: &CellExtent,
    config: &KsConfig,
) -> Result<KsResult, DiagnosticsError> {
    let k = config.checked_classes()?;
    let threshold = config.critical_value()?;
    let hx = extent.half_width_x_m();
    let hy = extent.half_width_y_m();
    let mut xs = Vec::with_capacity(positions_m.len());
    let mut ys = Vec::with_capacity(positions_m.len());
    for p in positions_m {
        let u = (p.x + hx) / (2.0 * hx);
        let v = (p.y + hy) / (2.0 * hy);
        if u.is_finite() && v.is_finite() && (0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v) {
            xs.push(u);
            ys.push(v);
        }
    }
    if xs.is_empty() {
        return Err(DiagnosticsError::Empty { what: "grains inside the cell cross-section" });
    }
    let n = xs.len();
    let mut cx = vec![0_usize; k];
    let mut cy = vec![0_usize; k];
    for (&u, &v) in xs.iter().zip(&ys) {
        cx[class_of(u, k)] += 1;
        cy[class_of(v, k)] += 1;
    }
    let mut fx = 0_usize;
    let mut fy = 0_usize;
    let mut d_binned: f64 = 0.0;
    for (a, b) in cx.iter().zip(&cy) {
        fx += a;
        fy += b;
        d_binned = d_binned.max((fx as f64 - fy as f64).abs() / n as f64);
    }
    xs.sort_by(f64::total_cmp);
    ys.sort_by(f64::total_cmp);
    let d_exact = two_sample_d_sorted(&xs, &ys);
    let statistic = d_binned * (k as f64 / 2.0).sqrt();
    Ok(KsResult {
        statistic,
        threshold,
        rejects: statistic > threshold,
        alpha: config.alpha,
        classes: k,
        n_used: n,
        d_binned,
        d_exact,
        classic_statistic: d_exact * (n as f64 / 2.0).sqrt(),
    })
}

/// Result of [`ks_two_sample`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoSampleKs {
    /// Largest distance D between the two empirical CDFs.
    pub d: f64,
    /// Critical D at the level: K_α √((n + m)/(n m)) (asymptotic).
    pub critical_d: f64,
    /// Whether the hypothesis "same distribution" is rejected at the level.
    pub rejects: bool,
    /// Asymptotic p-value Q_KS(D √(n m/(n + m))).
    pub p_value: f64,
    /// Sample sizes used (finite values only).
    pub n: (usize, usize),
}

/// Classic two-sample Kolmogorov–Smirnov test of samples `a` and `b` at level `alpha`
/// (exact D over the sorted samples, asymptotic Kolmogorov critical value). Non-finite
/// values are left out. Used to compare the soft-sphere and event-driven engines'
/// z-profiles and impact-speed distributions.
pub fn ks_two_sample(a: &[f64], b: &[f64], alpha: f64) -> Result<TwoSampleKs, DiagnosticsError> {
    let k_alpha = kolmogorov_quantile(alpha).ok_or(DiagnosticsError::InvalidParameter {
        name: "alpha",
        value: alpha,
        reason: "must be in (0, 1)",
    })?;
    let clean = |x: &[f64]| {
        let mut v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let (a, b) = (clean(a), clean(b));
    if a.is_empty() || b.is_empty() {
        return Err(DiagnosticsError::Empty { what: "one of the two samples" });
    }
    let d = two_sample_d_sorted(&a, &b);
    let (n, m) = (a.len() as f64, b.len() as f64);
    let scale = (n * m / (n + m)).sqrt();
    let critical_d = k_alpha / scale;
    Ok(TwoSampleKs {
        d,
        critical_d,
        rejects: d > critical_d,
        p_value: kolmogorov_survival(d * scale),
        n: (a.len(), b.len()),
    })
}

/// sup |F_a − F_b| of two sorted, non-empty samples (ties handled).
fn two_sample_d_sorted(a: &[f64], b: &[f64]) -> f64 {
    let (n, m) = (a.len(), b.len());
    let (mut i, mut j) = (0, 0);
    let mut d: f64 = 0.0;
    while i < n && j < m {
        let v = a[i].min(b[j]);
        while i < n && a[i] <= v {
            i += 1;
        }
        while j < m && b[j] <= v {
            j += 1;
        }
        d = d.max((i as f64 / n as f64 - j as f64 / m as f64).abs());
    }
    d
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::diagnostics::geometry::{PistonCell, RigidBox};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn kolmogorov_quantiles_match_tables() {
        // PHYSICS.md §4.2, A9 and validation target 2: K_0.01 ≈ 1.628, K_0.05 ≈ 1.358
        // (1e-3 relative). Tabulated asymptotic values: 1.6276, 1.3581, 1.2238 (α = 0.1).
        let k01 = kolmogorov_quantile(0.01).unwrap();
        let k05 = kolmogorov_quantile(0.05).unwrap();
        let k10 = kolmogorov_quantile(0.10).unwrap();
        assert!((k01 / 1.628 - 1.0).abs() < 1e-3, "{k01}");
        assert!((k05 / 1.358 - 1.0).abs() < 1e-3, "{k05}");
        assert!((k01 - 1.6276).abs() < 1e-4 && (k05 - 1.3581).abs() < 1e-4);
        assert!((k10 - 1.2238).abs() < 1e-4, "{k10}");
        assert!((k01 - K_0_01).abs() < 1e-6 && (k05 - K_0_05).abs() < 1e-6);
        assert!(kolmogorov_quantile(0.0).is_none() && kolmogorov_quantile(1.0).is_none());
        assert!(kolmogorov_quantile(f64::NAN).is_none());
    }

    #[test]
    fn kolmogorov_branches_agree() {
        // The two series must agree where they meet (x = 1) and the median of K is 0.8276.
        let a = small_x_cdf(1.0);
        let b = 1.0 - large_x_survival(1.0);
        assert!((a - b).abs() < 1e-12);
        assert!((kolmogorov_cdf(0.8276) - 0.5).abs() < 1e-4);
        assert_eq!(kolmogorov_cdf(-1.0), 0.0);
        assert_eq!(kolmogorov_survival(0.0), 1.0);
    }

    fn uniform_gas(n: usize, seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.0145..0.0145),
                    rng.random_range(-0.0145..0.0145),
                    rng.random_range(-0.0245..0.0245),
                )
            })
            .collect()
    }

    #[test]
    fn uniform_sample_is_a_gas_and_slab_is_a_cluster() {
        // PHYSICS.md §4.2: set S, constraint-free zone |z| ≤ 15 mm, k calibrated, α = 0.01.
        let zone = PistonCell::set_s().constraint_free_zone();
        let cfg = KsConfig::default();
        let gas = uniform_gas(4000, 7);
        let r = ks_uniform_z(&gas, zone, &cfg).unwrap();
        assert!(!r.rejects, "uniform gas rejected: T = {}", r.statistic);
        assert!(!r.classic_rejects(), "classic D√n = {}", r.classic_statistic);
        // About 4000 × 30/49 grains fall in the zone.
        assert!(r.n_used > 2200 && r.n_used < 2700, "{}", r.n_used);

        // Slab |z| < 3 mm: F(−3 mm) = 0 vs U = 0.4, so T ≈ 0.4·√(k/2) (2.83 at k = 100).
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let slab: Vec<Vector3<f64>> =
            (0..4000).map(|_| Vector3::new(0.0, 0.0, rng.random_range(-0.003..0.003))).collect();
        let r = ks_uniform_z(&slab, zone, &cfg).unwrap();
        assert!(r.rejects);
        let expected = 0.4 * (cfg.classes as f64 / 2.0).sqrt();
        assert!((r.statistic - expected).abs() < 0.05 * expected / 2.83, "{} vs {expected}", r.statistic);
        assert_eq!(r.n_used, 4000);
    }

    #[test]
    fn ks_errors_on_empty_or_bad_config() {
        let zone = ZRange::symmetric(0.01).unwrap();
        assert!(ks_uniform_1d(&[], zone, &KsConfig::default()).is_err());
        assert!(ks_uniform_1d(&[1.0], zone, &KsConfig::default()).is_err());
        let bad = KsConfig { classes: 0, alpha: 0.01 };
        assert!(ks_uniform_1d(&[0.0], zone, &bad).is_err());
        let bad = KsConfig { classes: 10, alpha: 1.5 };
        assert!(ks_uniform_1d(&[0.0], zone, &bad).is_err());
    }

    #[test]
    fn txy_rejects_wall_pressed_cluster_accepts_symmetric_one() {
        // PHYSICS.md §4.2: T_xy rejects a partial cluster pressed against one lateral
        // wall (regime II) and accepts a cluster spanning the xy-plane (regime III).
        let bx = RigidBox::default();
        let extent = bx.extent();
        let cfg = KsConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let h = 0.0048;
        let mut pressed = Vec::new();
        let mut symmetric = Vec::new();
        for i in 0..4000 {
            let gas = i % 5 == 0;
            let g = Vector3::new(rng.random_range(-h..h), rng.random_range(-h..h), rng.random_range(-h..h));
            if gas {
                pressed.push(g);
                symmetric.push(g);
            } else {
                pressed.push(Vector3::new(
                    rng.random_range(0.0025..h),
                    rng.random_range(-h..h),
                    rng.random_range(-0.0015..0.0015),
                ));
                symmetric.push(Vector3::new(
                    rng.random_range(-h..h),
                    rng.random_range(-h..h),
                    rng.random_range(-0.0015..0.0015),
                ));
            }
        }
        let p = ks_two_sample_xy(&pressed, &extent, &cfg).unwrap();
        assert!(p.rejects, "T_xy = {}", p.statistic);
        let s = ks_two_sample_xy(&symmetric, &extent, &cfg).unwrap();
        assert!(!s.rejects, "T_xy = {}", s.statistic);
        assert!(!s.classic_rejects(), "classic = {}", s.classic_statistic);
        assert_eq!(s.n_used, 4000);
    }

    #[test]
    fn two_sample_d_exact_known() {
        // a = {0.1, 0.2}, b = {0.3, 0.4}: F_a reaches 1 before F_b starts, D = 1.
        assert_eq!(two_sample_d_sorted(&[0.1, 0.2], &[0.3, 0.4]), 1.0);
        assert_eq!(two_sample_d_sorted(&[0.1, 0.3], &[0.1, 0.3]), 0.0);
        assert!((two_sample_d_sorted(&[0.1, 0.3], &[0.2, 0.4]) - 0.5).abs() < 1e-15);
    }
}
