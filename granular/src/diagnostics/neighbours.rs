//! A uniform-grid cell list for fixed-radius neighbour queries (PHYSICS.md
//! A23: any neighbour search is acceptable). Used by cluster marking and the
//! local packing fraction; O(N) to build, O(1) per query at fixed density.

use nalgebra::Vector3;

/// Most cells the grid may allocate per point (plus a constant); the cell size
/// grows beyond the requested one if the points are spread out further.
const MAX_CELLS_PER_POINT: usize = 8;

/// Points sorted into a uniform grid of cubic cells (PHYSICS.md A23).
/// Non-finite points are left out of the grid and are never reported as
/// neighbours.
#[derive(Debug, Clone)]
pub struct NeighbourGrid {
    origin: Vector3<f64>,
    cell_size_m: f64,
    dims: [usize; 3],
    /// `cell_start[c]..cell_start[c + 1]` indexes `entries` for cell c.
    cell_start: Vec<usize>,
    entries: Vec<usize>,
}

impl NeighbourGrid {
    /// Build a grid with cells of at least `cell_size_m` (choose the largest
    /// query radius). `None` if `cell_size_m` is not finite and positive.
    pub fn new(points_m: &[Vector3<f64>], cell_size_m: f64) -> Option<Self> {
        if !(cell_size_m.is_finite() && cell_size_m > 0.0) {
            return None;
        }
        let finite = |p: &Vector3<f64>| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in points_m.iter().filter(|p| finite(p)) {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        if !lo.x.is_finite() {
            // No finite point: an empty grid.
            return Some(Self {
                origin: Vector3::zeros(),
                cell_size_m,
                dims: [1, 1, 1],
                cell_start: vec![0, 0],
                entries: Vec::new(),
            });
        }
        let span = hi - lo;
        let budget = MAX_CELLS_PER_POINT * points_m.len() + 64;
        let mut size = cell_size_m;
        let mut dims = [1_usize; 3];
        for _ in 0..200 {
            for (d, s) in dims.iter_mut().zip(span.iter()) {
                *d = ((s / size).floor() as usize).saturating_add(1);
            }
            let total = dims.iter().try_fold(1_usize, |acc, &d| acc.checked_mul(d)).unwrap_or(usize::MAX);
            if total <= budget {
                break;
            }
            size *= 1.5;
        }
        let n_cells = dims[0] * dims[1] * dims[2];
        let mut grid = Self {
            origin: lo,
            cell_size_m: size,
            dims,
            cell_start: vec![0; n_cells + 1],
            entries: Vec::new(),
        };
        let cells: Vec<Option<usize>> =
            points_m.iter().map(|p| if finite(p) { Some(grid.cell_of(p)) } else { None }).collect();
        for c in cells.iter().flatten() {
            grid.cell_start[c + 1] += 1;
        }
        for c in 0..n_cells {
            grid.cell_start[c + 1] += grid.cell_start[c];
        }
        let mut fill = grid.cell_start.clone();
        grid.entries = vec![0; grid.cell_start[n_cells]];
        for (i, c) in cells.iter().enumerate() {
            if let Some(c) = *c {
                grid.entries[fill[c]] = i;
                fill[c] += 1;
            }
        }
        Some(grid)
    }

    /// The actual cell size used (m), ≥ the requested one.
    pub fn cell_size_m(&self) -> f64 {
        self.cell_size_m
    }

    fn axis_cell(&self, value: f64, axis: usize) -> usize {
        let c = ((value - self.origin[axis]) / self.cell_size_m).floor();
        if c <= 0.0 {
            0
        } else {
            (c as usize).min(self.dims[axis] - 1)
        }
    }

    fn cell_of(&self, p: &Vector3<f64>) -> usize {
        let ix = self.axis_cell(p.x, 0);
        let iy = self.axis_cell(p.y, 1);
        let iz = self.axis_cell(p.z, 2);
        (iz * self.dims[1] + iy) * self.dims[0] + ix
    }

    /// Call `visit(j, distance²)` for every point j of `points_m` (the slice the
    /// grid was built from) with `|points_m[j] − centre| < radius_m`, in
    /// unspecified order. The centre itself is reported if it is one of the points.
    pub fn for_each_within<F: FnMut(usize, f64)>(
        &self,
        points_m: &[Vector3<f64>],
        centre_m: &Vector3<f64>,
        radius_m: f64,
        mut visit: F,
    ) {
        if radius_m.is_nan() || radius_m <= 0.0 || self.entries.is_empty() {
            return;
        }
        let r2 = radius_m * radius_m;
        let lo = [
            self.axis_cell(centre_m.x - radius_m, 0),
            self.axis_cell(centre_m.y - radius_m, 1),
            self.axis_cell(centre_m.z - radius_m, 2),
        ];
        let hi = [
            self.axis_cell(centre_m.x + radius_m, 0),
            self.axis_cell(centre_m.y + radius_m, 1),
            self.axis_cell(centre_m.z + radius_m, 2),
        ];
        for iz in lo[2]..=hi[2] {
            for iy in lo[1]..=hi[1] {
                let row = (iz * self.dims[1] + iy) * self.dims[0];
                let (a, b) = (self.cell_start[row + lo[0]], self.cell_start[row + hi[0] + 1]);
                for &j in &self.entries[a..b] {
                    if let Some(p) = points_m.get(j) {
                        let d2 = (p - centre_m).norm_squared();
                        if d2 < r2 {
                            visit(j, d2);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut pts: Vec<Vector3<f64>> = (0..500)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-0.3..0.3),
                )
            })
            .collect();
        pts.push(Vector3::new(f64::NAN, 0.0, 0.0));
        pts.push(Vector3::new(1e6, 0.0, 0.0)); // a stray point must not blow up memory
        let grid = NeighbourGrid::new(&pts, 0.1).unwrap();
        for i in (0..500).step_by(17) {
            let mut got = Vec::new();
            grid.for_each_within(&pts, &pts[i], 0.15, |j, _| got.push(j));
            got.sort_unstable();
            let want: Vec<usize> = (0..pts.len()).filter(|&j| (pts[j] - pts[i]).norm() < 0.15).collect();
            assert_eq!(got, want);
        }
        assert!(NeighbourGrid::new(&pts, 0.0).is_none());
        let empty = NeighbourGrid::new(&[], 1.0).unwrap();
        empty.for_each_within(&[], &Vector3::zeros(), 1.0, |_, _| panic!("no points"));
    }
}
