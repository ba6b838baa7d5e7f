//! Neighbour search: a linked-cell grid builds Verlet lists with a skin; the lists are
//! rebuilt when any grain has moved more than half the skin since the last build
//! (PHYSICS.md A23: any method that gives the same forces).
//!
//! Each grain keeps a *half* list (partners j > i) in ascending order of j: each pair is
//! computed once, and the engine sums every grain's contact forces in a fixed order
//! (engine/pipeline.rs), so the result is bit-identical whatever the number of threads.

use nalgebra::Vector3;
use rayon::prelude::*;

/// Largest number of grid cells (memory bound for tiny grains in a large box).
const MAX_CELLS: usize = 1 << 22;

/// Uniform grid over the cell's bounding box.
#[derive(Clone, Debug)]
struct Grid {
    lo: Vector3<f64>,
    inv_cell: f64,
    dims: [usize; 3],
    /// CSR: grains of cell c are `order[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    order: Vec<u32>,
    /// Scratch of `fill`, kept so that a rebuild allocates nothing: each grain's cell.
    cell_of: Vec<u32>,
}

/// At most how many cells [`Grid::new`] makes for a box of `spans_m` and grains up to
/// `max_radius_m` (the skin only widens cells), without allocating.
pub(crate) fn grid_cells_estimate(spans_m: [f64; 3], max_radius_m: f64) -> u64 {
    let volume = spans_m.iter().product::<f64>();
    let cell_m = (2.0 * max_radius_m).max((volume / MAX_CELLS as f64).cbrt());
    spans_m
        .iter()
        .map(|&e| ((e / cell_m).floor() as u64).clamp(1, 1 << 16))
        .product::<u64>()
        .min(MAX_CELLS as u64)
}

impl Grid {
    fn new(lo: Vector3<f64>, hi: Vector3<f64>, cell_m: f64) -> Self {
        let ext = hi - lo;
        // Keep the grid to at most MAX_CELLS cells whatever the grain size.
        let cell_m = cell_m.max((ext.x * ext.y * ext.z / MAX_CELLS as f64).cbrt());
        let dim = |e: f64| ((e / cell_m).floor() as usize).clamp(1, 1 << 16);
        let dims = [dim(ext.x), dim(ext.y), dim(ext.z)];
        // Stretch cells so that the grid covers the box exactly; cells stay ≥ cell_m.
        let size = (ext.x / dims[0] as f64).min(ext.y / dims[1] as f64).min(ext.z / dims[2] as f64);
        Grid {
            lo,
            inv_cell: 1.0 / size.max(cell_m),
            dims,
            start: vec![0; dims[0] * dims[1] * dims[2] + 1],
            order: Vec::new(),
            cell_of: Vec::new(),
        }
    }

    #[inline(always)]
    fn coords(&self, r: &Vector3<f64>) -> [usize; 3] {
        let c = |v: f64, lo: f64, n: usize| {
            let k = ((v - lo) * self.inv_cell).floor();
            if k.is_nan() || k < 0.0 {
                0
            } else {
                (k as usize).min(n - 1)
            }
        };
        [c(r.x, self.lo.x, self.dims[0]), c(r.y, self.lo.y, self.dims[1]), c(r.z, self.lo.z, self.dims[2])]
    }

    #[inline(always)]
    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    fn fill(&mut self, pos: &[Vector3<f64>]) {
        let ncell = self.start.len() - 1;
        let mut cell_of = std::mem::take(&mut self.cell_of);
        cell_of.clear();
        cell_of.extend(pos.iter().map(|r| self.index(self.coords(r)) as u32));
        // Counting sort by cell: grains of a cell stay in ascending index order.
        let start = &mut self.start;
        start.fill(0);
        for &c in &cell_of {
            start[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        self.order.clear();
        self.order.resize(pos.len(), 0);
        // Fill from the back with the end offsets, so that `start` ends up at the starts.
        for (i, &c) in cell_of.iter().enumerate().rev() {
            let slot = &mut start[c as usize + 1];
            *slot -= 1;
            self.order[*slot as usize] = i as u32;
        }
        // start[c + 1] now holds the start of cell c; shift back by one.
        start.copy_within(1..=ncell, 0);
        start[ncell] = pos.len() as u32;
        self.cell_of = cell_of;
    }

    /// Appends to `out` every grain j > i closer to grain i than R_i + R_j + skin, in the
    /// order of the 27 surrounding cells (not sorted).
    #[inline(always)]
    fn scan(&self, i: usize, pos: &[Vector3<f64>], radius: &[f64], skin: f64, out: &mut Vec<u32>) {
        let ri = pos[i];
        let rad_i = radius[i] + skin;
        let c = self.coords(&ri);
        let lo = |k: usize| k.saturating_sub(1);
        let (x0, x1) = (lo(c[0]), (c[0] + 1).min(self.dims[0] - 1));
        for cz in lo(c[2])..=(c[2] + 1).min(self.dims[2] - 1) {
            for cy in lo(c[1])..=(c[1] + 1).min(self.dims[1] - 1) {
                // The cells x0..=x1 of one row are consecutive: one range of `order`.
                let row = self.index([0, cy, cz]);
                let (s, e) = (self.start[row + x0] as usize, self.start[row + x1 + 1] as usize);
                for &j in &self.order[s..e] {
                    let ju = j as usize;
                    let cut = rad_i + radius[ju];
                    if ju > i && (pos[ju] - ri).norm_squared() < cut * cut {
                        out.push(j);
                    }
                }
            }
        }
    }
}

/// Verlet neighbour lists (CSR) with their reference positions.
#[derive(Clone, Debug)]
pub struct NeighborList {
    grid: Grid,
    skin_m: f64,
    /// CSR offsets: neighbours of i are `list[offsets[i]..offsets[i + 1]]`.
    offsets: Vec<u32>,
    list: Vec<u32>,
    /// The same pairs as (i, j), in the order of the lists: the force pass walks these.
    pairs: Vec<[u32; 2]>,
    reference: Vec<Vector3<f64>>,
    builds: u64,
    /// Per parallel chunk of a rebuild: its grains' lists and their cumulative lengths,
    /// kept between rebuilds so that a rebuild allocates nothing once warm.
    scratch: Vec<(Vec<u32>, Vec<u32>)>,
}

/// Smallest number of grains in one parallel chunk of a rebuild.
const REBUILD_MIN_CHUNK: usize = 1024;

impl NeighborList {
    /// A list for grains with radii up to `max_radius_m` in the box `lo..hi`, skin `skin_m`.
    pub fn new(lo: Vector3<f64>, hi: Vector3<f64>, max_radius_m: f64, skin_m: f64) -> Self {
        NeighborList {
            grid: Grid::new(lo, hi, 2.0 * max_radius_m + skin_m),
            skin_m,
            offsets: vec![0],
            list: Vec::new(),
            pairs: Vec::new(),
            reference: Vec::new(),
            builds: 0,
            scratch: Vec::new(),
        }
    }

    /// Verlet skin (m).
    pub fn skin_m(&self) -> f64 {
        self.skin_m
    }

    /// How many times the lists were built.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// Whether a grain has moved more than half the skin since the last build.
    pub fn needs_rebuild(&self, max_displacement2_m2: f64) -> bool {
        self.builds == 0 || max_displacement2_m2 > 0.25 * self.skin_m * self.skin_m
    }

    /// Largest squared displacement since the last build.
    pub fn max_displacement2(&self, pos: &[Vector3<f64>]) -> f64 {
        if self.reference.len() != pos.len() {
            return f64::INFINITY;
        }
        pos.par_iter()
            .zip(self.reference.par_iter())
            .with_min_len(1024)
            .map(|(r, r0)| (r - r0).norm_squared())
            .reduce(|| 0.0, f64::max)
    }

    /// Rebuilds the lists: pairs (i < j) closer than R_i + R_j + skin. The lists do not depend on
    /// how the grains are split between threads.
    pub fn rebuild(&mut self, pos: &[Vector3<f64>], radius: &[f64]) {
        self.grid.fill(pos);
        let n = pos.len();
        let chunk = (n / (2 * rayon::current_num_threads()).max(1)).max(REBUILD_MIN_CHUNK);
        self.scratch.resize_with(n.div_ceil(chunk), Default::default);
        let grid = &self.grid;
        let skin = self.skin_m;
        self.scratch.par_iter_mut().enumerate().for_each(|(c, (list, ends))| {
            list.clear();
            ends.clear();
            for i in c * chunk..((c + 1) * chunk).min(n) {
                let start = list.len();
                grid.scan(i, pos, radius, skin, list);
                list[start..].sort_unstable();
                ends.push(list.len() as u32);
            }
        });
        self.offsets.clear();
        self.offsets.reserve(n + 1);
        self.offsets.push(0);
        self.list.clear();
        for (list, ends) in &self.scratch {
            let base = self.list.len() as u32;
            self.offsets.extend(ends.iter().map(|&e| base + e));
            self.list.extend_from_slice(list);
        }
        self.pairs.clear();
        for (i, w) in self.offsets.windows(2).enumerate() {
            self.pairs.extend(self.list[w[0] as usize..w[1] as usize].iter().map(|&j| [i as u32, j]));
        }
        self.reference.clear();
        self.reference.extend_from_slice(pos);
        self.builds += 1;
    }

    /// Neighbours j > i of grain `i` (ascending).
    #[inline(always)]
    pub fn neighbors(&self, i: usize) -> &[u32] {
        &self.list[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Every listed pair (i, j), i < j, ordered by i then j.
    #[inline(always)]
    pub fn pairs(&self) -> &[[u32; 2]] {
        &self.pairs
    }

    /// Total number of stored pairs (each once).
    pub fn pair_count(&self) -> usize {
        self.list.len()
    }

    /// Bytes held by the lists and the grid.
    pub fn memory_bytes(&self) -> usize {
        self.list.capacity() * 4
            + self.offsets.capacity() * 4
            + self.pairs.capacity() * 8
            + self.reference.capacity() * 24
            + self.grid.start.capacity() * 4
            + self.grid.order.capacity() * 4
            + self.grid.cell_of.capacity() * 4
            + self.scratch.iter().map(|(l, e)| (l.capacity() + e.capacity()) * 4).sum::<usize>()
    }
}
