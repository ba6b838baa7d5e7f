//! Linked cells for the event engine: a fixed grid over the cell's whole reach (vessel or
//! the box's sweep), cubes at least one largest contact diameter wide, so a grain can only
//! collide with grains of its own or the 26 neighbouring cells. Each grain belongs to the
//! cell holding its centre; it moves to a neighbour at a cell-crossing event.

use nalgebra::Vector3;

/// The grid and its membership lists (intrusive doubly linked lists: one head per cell,
/// next/prev per grain, so the 27-cell visit touches little memory).
#[derive(Clone, Debug)]
pub struct Grid {
    lo: Vector3<f64>,
    size: Vector3<f64>,
    n: [usize; 3],
    head: Vec<u32>,
    next: Vec<u32>,
    prev: Vec<u32>,
    cell: Vec<u32>,
}

/// End of a cell's list.
const NONE: u32 = u32::MAX;

/// How many cells [`Grid::new`] makes for a box of `spans_m` and cells at least `min_size_m`
/// wide, without allocating.
pub fn grid_cells_estimate(spans_m: [f64; 3], min_size_m: f64) -> u64 {
    spans_m.iter().map(|&e| ((e.max(min_size_m) / min_size_m).floor() as u64).clamp(1, 1 << 10)).product()
}

impl Grid {
    /// A grid over [lo, hi] with cells at least `min_size_m` wide, holding no grain yet.
    pub fn new(lo: Vector3<f64>, hi: Vector3<f64>, min_size_m: f64, grains: usize) -> Self {
        let mut n = [1usize; 3];
        let mut size = Vector3::zeros();
        for a in 0..3 {
            let span = (hi[a] - lo[a]).max(min_size_m);
            n[a] = ((span / min_size_m).floor() as usize).clamp(1, 1 << 10);
            size[a] = span / n[a] as f64;
        }
        Grid {
            lo,
            size,
            n,
            head: vec![NONE; n[0] * n[1] * n[2]],
            next: vec![NONE; grains],
            prev: vec![NONE; grains],
            cell: vec![0; grains],
        }
    }

    /// The smallest cell side (m).
    pub fn cell_size_m(&self) -> f64 {
        self.size.min()
    }

    /// Cells per axis.
    pub fn dims(&self) -> [usize; 3] {
        self.n
    }

    /// Integer coordinates of the cell containing `p` (clamped to the grid).
    pub fn coords_of(&self, p: &Vector3<f64>) -> [usize; 3] {
        let mut c = [0usize; 3];
        for a in 0..3 {
            let k = ((p[a] - self.lo[a]) / self.size[a]).floor();
            c[a] = (k.max(0.0) as usize).min(self.n[a] - 1);
        }
        c
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.n[1] + c[1]) * self.n[0] + c[0]
    }

    /// Coordinates of cell `k`.
    pub fn coords(&self, k: usize) -> [usize; 3] {
        let x = k % self.n[0];
        let y = (k / self.n[0]) % self.n[1];
        let z = k / (self.n[0] * self.n[1]);
        [x, y, z]
    }

    /// Puts grain `i` into the cell of coordinates `c`.
    pub fn insert(&mut self, i: usize, c: [usize; 3]) {
        let k = self.index(c);
        self.cell[i] = k as u32;
        let h = self.head[k];
        self.next[i] = h;
        self.prev[i] = NONE;
        if h != NONE {
            self.prev[h as usize] = i as u32;
        }
        self.head[k] = i as u32;
    }

    /// Removes grain `i` from its cell.
    pub fn remove(&mut self, i: usize) {
        let k = self.cell[i] as usize;
        let (p, nx) = (self.prev[i], self.next[i]);
        if p == NONE {
            self.head[k] = nx;
        } else {
            self.next[p as usize] = nx;
        }
        if nx != NONE {
            self.prev[nx as usize] = p;
        }
    }

    #[inline]
    fn walk(&self, k: usize, f: &mut impl FnMut(u32)) {
        let mut j = self.head[k];
        while j != NONE {
            f(j);
            j = self.next[j as usize];
        }
    }

    /// Coordinates of grain `i`'s cell.
    pub fn cell_of(&self, i: usize) -> [usize; 3] {
        self.coords(self.cell[i] as usize)
    }

    /// Moves grain `i` one cell along `axis` by `dir` (±1); false at the grid's edge.
    pub fn shift(&mut self, i: usize, axis: usize, dir: i8) -> bool {
        let mut c = self.cell_of(i);
        if dir < 0 {
            if c[axis] == 0 {
                return false;
            }
            c[axis] -= 1;
        } else {
            if c[axis] + 1 >= self.n[axis] {
                return false;
            }
            c[axis] += 1;
        }
        self.remove(i);
        self.insert(i, c);
        true
    }

    /// Bounds [lo, hi] of cell coordinate `k` along `axis`, and whether each is the grid's
    /// outer face.
    pub fn bounds(&self, axis: usize, k: usize) -> (f64, f64, bool, bool) {
        let lo = self.lo[axis] + self.size[axis] * k as f64;
        let hi = self.lo[axis] + self.size[axis] * (k + 1) as f64;
        (lo, hi, k == 0, k + 1 == self.n[axis])
    }

    /// Calls `f` for every grain in the 27 cells around (and including) `c`.
    pub fn for_each_near(&self, c: [usize; 3], mut f: impl FnMut(u32)) {
        let range = |a: usize| c[a].saturating_sub(1)..=(c[a] + 1).min(self.n[a] - 1);
        let (x0, x1) = (c[0].saturating_sub(1), (c[0] + 1).min(self.n[0] - 1));
        // Same order as x fastest, then y, then z: the three cells of a row are contiguous.
        for z in range(2) {
            for y in range(1) {
                let row = (z * self.n[1] + y) * self.n[0];
                for k in row + x0..=row + x1 {
                    self.walk(k, &mut f);
                }
            }
        }
    }

    /// Bytes held by the grid.
    pub fn memory_bytes(&self) -> usize {
        (self.head.len() + self.next.len() + self.prev.len() + self.cell.len()) * 4
    }
}
