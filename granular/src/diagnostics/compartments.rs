//! Maxwell's-demon compartments: occupancy, escape counts and direction
//! coefficients (PHYSICS.md §4.6, §5.5, A13).
//!
//! Compartments are the (x, y) quadrants of the cell, whatever z is (A13),
//! numbered so that 1–2, 1–3, 2–4 and 3–4 are side neighbours and 1–4, 2–3
//! diagonal (§2.5, flux matrix of §5.5):
//!
//! ```text
//!        y ≥ 0 │  3  │  4  │
//!        y < 0 │  1  │  2  │
//!                x < 0  x ≥ 0
//! ```
//!
//! A grain exactly on x = 0 (y = 0) counts on the positive side. Fluxes
//! compare quadrant membership of the same grains (same order) at the same
//! piston phase in consecutive periods (A13).

use super::{require_same_len, DiagnosticsError};
use nalgebra::Vector3;
use std::collections::BTreeMap;

/// One of the four Maxwell compartments (PHYSICS.md §2.5, A13).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Compartment {
    /// x < 0, y < 0.
    C1,
    /// x ≥ 0, y < 0.
    C2,
    /// x < 0, y ≥ 0.
    C3,
    /// x ≥ 0, y ≥ 0.
    C4,
}

impl Compartment {
    /// All four, in number order.
    pub const ALL: [Compartment; 4] = [Compartment::C1, Compartment::C2, Compartment::C3, Compartment::C4];

    /// The compartment holding transverse position (x, y). `None` if either is
    /// not finite.
    pub fn of_xy(x_m: f64, y_m: f64) -> Option<Self> {
        if !(x_m.is_finite() && y_m.is_finite()) {
            return None;
        }
        Some(Self::ALL[usize::from(x_m >= 0.0) + 2 * usize::from(y_m >= 0.0)])
    }

    /// The compartment of a grain position (z ignored, A13).
    pub fn of(position_m: &Vector3<f64>) -> Option<Self> {
        Self::of_xy(position_m.x, position_m.y)
    }

    /// Thesis number 1–4.
    pub fn number(self) -> u8 {
        self.index() as u8 + 1
    }

    /// Array index 0–3 (number − 1).
    pub fn index(self) -> usize {
        match self {
            Compartment::C1 => 0,
            Compartment::C2 => 1,
            Compartment::C3 => 2,
            Compartment::C4 => 3,
        }
    }

    /// The compartment with array index 0–3.
    pub fn from_index(index: usize) -> Option<Self> {
        Self::ALL.get(index).copied()
    }

    /// Whether `other` shares a partition wall with `self` (1–2, 1–3, 2–4, 3–4).
    pub fn is_side_neighbour(self, other: Self) -> bool {
        // Side neighbours differ in exactly one of the two quadrant bits.
        (self.index() ^ other.index()).count_ones() == 1
    }

    /// Whether `other` is the diagonally opposite compartment (1–4, 2–3).
    pub fn is_diagonal(self, other: Self) -> bool {
        self.index() ^ other.index() == 3
    }
}

/// Grains per compartment n_1…n_4 (array index = number − 1)
/// (PHYSICS.md §4.6). Non-finite positions are not counted.
pub fn compartment_counts(positions_m: &[Vector3<f64>]) -> [usize; 4] {
    let mut n = [0; 4];
    for c in positions_m.iter().filter_map(Compartment::of) {
        n[c.index()] += 1;
    }
    n
}

/// Compartment changes of the same grains between two samples one period
/// apart (PHYSICS.md §4.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CompartmentTransitions {
    /// `moves[i][j]`: grains in compartment i at the first sample and in j at
    /// the second (array indices); the diagonal holds those that stayed.
    pub moves: [[usize; 4]; 4],
}

impl CompartmentTransitions {
    /// Compare `before` and `after`, which must list the same grains in the
    /// same order. Grains with a non-finite position in either sample are
    /// skipped.
    pub fn between(before_m: &[Vector3<f64>], after_m: &[Vector3<f64>]) -> Result<Self, DiagnosticsError> {
        require_same_len("after_m", after_m.len(), before_m.len())?;
        let mut moves = [[0; 4]; 4];
        for (a, b) in before_m.iter().zip(after_m) {
            if let (Some(i), Some(j)) = (Compartment::of(a), Compartment::of(b)) {
                moves[i.index()][j.index()] += 1;
            }
        }
        Ok(Self { moves })
    }

    /// n_i at the first sample (grains counted in the transitions).
    pub fn counts_before(&self) -> [usize; 4] {
        let mut n = [0; 4];
        for (i, row) in self.moves.iter().enumerate() {
            n[i] = row.iter().sum();
        }
        n
    }

    /// X_n of compartment `c`: how many of its grains were elsewhere at the second sample.
    pub fn escapes(&self, c: Compartment) -> usize {
        let i = c.index();
        self.moves[i].iter().sum::<usize>() - self.moves[i][i]
    }

    /// (n, X_n) for each compartment, in number order.
    pub fn escape_samples(&self) -> [(usize, usize); 4] {
        let n = self.counts_before();
        Compartment::ALL.map(|c| (n[c.index()], self.escapes(c)))
    }
}

/// Pools transitions over many sample pairs (runs, periods) into the flux
/// function ⟨X_n⟩(n), the escape probability p_n = ⟨X_n⟩/n and the direction
/// coefficients c_ij (PHYSICS.md §4.6, §5.5).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FluxAccumulator {
    moves: [[u64; 4]; 4],
    /// n → (number of samples with that n, Σ X_n).
    by_n: BTreeMap<usize, (u64, u64)>,
}

impl FluxAccumulator {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add one sample pair.
    pub fn add(&mut self, t: &CompartmentTransitions) {
        for (acc, row) in self.moves.iter_mut().zip(t.moves.iter()) {
            for (a, &m) in acc.iter_mut().zip(row.iter()) {
                *a += m as u64;
            }
        }
        for (n, x) in t.escape_samples() {
            let e = self.by_n.entry(n).or_insert((0, 0));
            e.0 += 1;
            e.1 += x as u64;
        }
    }

    /// Pooled transition counts `[from][to]`.
    pub fn moves(&self) -> &[[u64; 4]; 4] {
        &self.moves
    }

    /// ⟨X_n⟩ against n: `(n, mean X_n, samples)` in increasing n (§4.6, eqs 6–7).
    pub fn mean_escapes_by_n(&self) -> Vec<(usize, f64, u64)> {
        self.by_n.iter().map(|(&n, &(k, sum))| (n, sum as f64 / k as f64, k)).collect()
    }

    /// Escape probability p_n = ⟨X_n⟩/n for every sampled n > 0: `(n, p_n)`.
    pub fn escape_probability_by_n(&self) -> Vec<(usize, f64)> {
        self.mean_escapes_by_n()
            .into_iter()
            .filter(|(n, _, _)| *n > 0)
            .map(|(n, x, _)| (n, x / n as f64))
            .collect()
    }

    /// Direction coefficients (eq 10): row i is `Some([c_i1, …, c_i4])` with
    /// c_ij = fraction of grains leaving i that went to j and c_ii = −1 (rows
    /// sum to 0); `None` for a compartment nobody left.
    pub fn direction_coefficients(&self) -> [Option<[f64; 4]>; 4] {
        let mut c = [None; 4];
        for (i, row) in self.moves.iter().enumerate() {
            let out: u64 = row.iter().sum::<u64>() - row[i];
            if out > 0 {
                let mut r = [0.0; 4];
                for (j, v) in r.iter_mut().enumerate() {
                    *v = if i == j { -1.0 } else { row[j] as f64 / out as f64 };
                }
                c[i] = Some(r);
            }
        }
        c
    }

    /// Pooled over all compartments: (fraction of escapes to *each* side
    /// neighbour, fraction to the diagonal) — PRE13's 0.46 and 0.08 (§5.5).
    /// `None` if no grain escaped.
    pub fn side_and_diagonal_fractions(&self) -> Option<(f64, f64)> {
        let (mut side, mut diag) = (0_u64, 0_u64);
        for a in Compartment::ALL {
            for b in Compartment::ALL {
                let m = self.moves[a.index()][b.index()];
                if a.is_side_neighbour(b) {
                    side += m;
                } else if a.is_diagonal(b) {
                    diag += m;
                }
            }
        }
        let total = side + diag;
        (total > 0).then(|| (0.5 * side as f64 / total as f64, diag as f64 / total as f64))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64) -> Vector3<f64> {
        Vector3::new(x, y, 0.01)
    }

    #[test]
    fn numbering_matches_flux_matrix() {
        // PHYSICS.md §2.5: 1–2, 1–3, 2–4, 3–4 side neighbours; 1–4, 2–3 diagonal.
        use Compartment::*;
        for (a, b) in [(C1, C2), (C1, C3), (C2, C4), (C3, C4)] {
            assert!(a.is_side_neighbour(b) && b.is_side_neighbour(a) && !a.is_diagonal(b));
        }
        for (a, b) in [(C1, C4), (C2, C3)] {
            assert!(a.is_diagonal(b) && !a.is_side_neighbour(b));
        }
        assert_eq!(Compartment::of(&at(-1.0, -1.0)), Some(C1));
        assert_eq!(Compartment::of(&at(1.0, -1.0)), Some(C2));
        assert_eq!(Compartment::of(&at(-1.0, 1.0)), Some(C3));
        assert_eq!(Compartment::of(&at(0.0, 0.0)), Some(C4));
        assert_eq!(Compartment::of(&at(f64::NAN, 0.0)), None);
        assert_eq!(C3.number(), 3);
        assert_eq!(Compartment::from_index(1), Some(C2));
    }

    #[test]
    fn counts_and_fluxes_on_known_configuration() {
        // 10 grains in 1, 4 in 2, 3 in 3, 1 in 4. Between samples: three grains
        // go 1 → 2, one goes 1 → 4 (diagonal), one goes 3 → 4.
        let mut before = Vec::new();
        before.extend(std::iter::repeat_n(at(-0.005, -0.005), 10));
        before.extend(std::iter::repeat_n(at(0.005, -0.005), 4));
        before.extend(std::iter::repeat_n(at(-0.005, 0.005), 3));
        before.push(at(0.005, 0.005));
        assert_eq!(compartment_counts(&before), [10, 4, 3, 1]);
        let mut after = before.clone();
        for p in &mut after[0..3] {
            *p = at(0.005, -0.005);
        }
        after[3] = at(0.005, 0.005);
        after[14] = at(0.005, 0.005);
        assert_eq!(compartment_counts(&after), [6, 7, 2, 3]);

        let t = CompartmentTransitions::between(&before, &after).unwrap();
        assert_eq!(t.counts_before(), [10, 4, 3, 1]);
        assert_eq!(t.escape_samples(), [(10, 4), (4, 0), (3, 1), (1, 0)]);

        let mut acc = FluxAccumulator::new();
        acc.add(&t);
        let c = acc.direction_coefficients();
        let row1 = c[0].unwrap();
        assert_eq!(row1, [-1.0, 0.75, 0.0, 0.25]);
        assert!((row1.iter().sum::<f64>()).abs() < 1e-15);
        assert_eq!(c[1], None);
        assert_eq!(c[2].unwrap(), [0.0, 0.0, -1.0, 1.0]);
        // 4 side moves, 1 diagonal move: 0.4 per side neighbour, 0.2 diagonal.
        let (side, diag) = acc.side_and_diagonal_fractions().unwrap();
        assert!((side - 0.4).abs() < 1e-15 && (diag - 0.2).abs() < 1e-15);
        let mean = acc.mean_escapes_by_n();
        assert_eq!(mean[0], (1, 0.0, 1));
        assert_eq!(mean[3], (10, 4.0, 1));
        assert_eq!(acc.escape_probability_by_n()[3], (10, 0.4));
        assert!(CompartmentTransitions::between(&before, &after[1..]).is_err());
        assert_eq!(FluxAccumulator::new().side_and_diagonal_fractions(), None);
    }
}
