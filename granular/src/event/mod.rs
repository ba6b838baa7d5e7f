//! The event-driven engine: inelastic rough hard spheres (thesis Ch.2 §2.6.1; DynamO is the
//! reference code), behind the same [`Engine`] interface as the soft-sphere engine.
//!
//! | module | what |
//! |---|---|
//! | [`calendar`] | binary-heap event calendar, lazy invalidation by per-grain counters |
//! | [`cells`] | linked cells: neighbour candidates and cell-crossing events |
//! | [`predict`] | exact pair times, the safe wall root finder, the free-fall frame |
//! | [`collide`] | Walton's rough-sphere rule (ε, μ, β₀ = 0) |
//!
//! Grains fly freely between collisions (parabolas under g(t)); each grain's state is kept
//! at the time of its own last event and brought forward only when needed. Collisions with
//! the moving pistons, the fixed walls, the Maxwell partitions (faces and edges) and the
//! moving Falcon box are predicted with a root finder that cannot step over a contact, and
//! the drive's smootherstep ramps are covered by a bound on the piston acceleration. The TC
//! model (Luding & McNamara) takes ε → 1 for a grain that collided within the soft-sphere
//! contact duration t_c, which stops inelastic collapse; a grain whose event rate still
//! explodes stops the run with [`EngineError::InelasticCollapse`]. Wall impacts are reported
//! like the soft-sphere engine's: an [`ImpactEvent`] each, and an impulse spread over a
//! half-sine pulse of the soft-sphere grain–wall contact duration for the force sensors and
//! accelerometers. See docs/decisions/0005-event-driven-engine.md.

pub mod calendar;
pub mod cells;
pub mod collide;
pub mod predict;

/// How many cells the event-driven engine's grid has in a box of `spans_m` for grains up to
/// `max_radius_m` (cubes one contact distance wide, at most 2¹⁰ a side), for
/// [`crate::memory_estimate_bytes`].
pub fn grid_cells_estimate(spans_m: [f64; 3], max_radius_m: f64) -> u64 {
    cells::grid_cells_estimate(spans_m, 2.0 * max_radius_m * (1.0 + 1e-6))
}

use std::cell::OnceCell;

use nalgebra::{Quaternion, Vector3};

use crate::model::contact::ContactTable;
use crate::model::particles::seeded_start;
use crate::model::{
    AccelerationField, CellMotion, Engine, EngineError, EngineKind, GrainInit, Grains, ImpactEvent,
    PartitionAxis, SimConfig, WallContact, WallFrame, WallId, Walls,
};

use calendar::{Calendar, Event, EventKind};
use cells::Grid;
use predict::{first_contact, pair_time, GravityTrack, Hit};

/// Longest look-ahead of a wall prediction (s): a grain with nothing else scheduled is
/// predicted again after this long (a `Recheck` event).
pub const RECHECK_S: f64 = 0.05;

/// A wall contact is detected when the gap falls below this fraction of the radius.
pub const CONTACT_TOLERANCE: f64 = 1e-10;

/// Window (s of simulated time) over which the collapse guard counts each grain's events.
pub const COLLAPSE_WINDOW_S: f64 = 1e-3;

/// Events one grain may have within [`COLLAPSE_WINDOW_S`] (2·10⁶ per second: 50 per
/// soft-sphere contact time at set S) before the run is stopped as collapsed.
pub const COLLAPSE_EVENTS: u64 = 2000;

/// Longest time (s) between two re-anchorings of the grid frame under gravity, and the
/// shortest: the grid frame is re-anchored once ½|g|T² reaches [`GRID_DRIFT_CELLS`] of a cell.
pub const GRID_ANCHOR_MAX_S: f64 = 1.0;
/// See [`GRID_ANCHOR_MAX_S`].
pub const GRID_ANCHOR_MIN_S: f64 = 0.005;
/// Drift of the grid frame from the lab (in cells) after which it is re-anchored.
pub const GRID_DRIFT_CELLS: f64 = 0.05;

/// Counts of processed events.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EventStats {
    /// Grain–grain collisions.
    pub pair: u64,
    /// Grain–wall collisions.
    pub wall: u64,
    /// Cell crossings.
    pub cell: u64,
    /// Re-predictions at the look-ahead limit.
    pub recheck: u64,
    /// Stale events popped and dropped.
    pub stale: u64,
    /// Grain–grain collisions where the TC model set ε = 1.
    pub tc_elastic: u64,
    /// Largest (previous event time − popped event time) seen, s: > 0 would be an event in
    /// the past.
    pub max_lateness_s: f64,
}

impl EventStats {
    /// Collisions and crossings (every valid event).
    pub fn events(&self) -> u64 {
        self.pair + self.wall + self.cell + self.recheck
    }
}

#[derive(Clone, Copy, Debug)]
struct Pulse {
    wall: usize,
    t0_s: f64,
    duration_s: f64,
    impulse_n_s: Vector3<f64>,
    done: f64,
}

/// The worst invariant violations at one instant (see [`EventEngine::invariants`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Invariants {
    /// Largest grain–grain overlap divided by the smaller radius (0 if none).
    pub pair_overlap_rel: f64,
    /// Largest grain–wall overlap divided by the radius (0 if none).
    pub wall_overlap_rel: f64,
    /// A grain outside the cell, if any.
    pub escaped: Option<usize>,
}

/// A grain's free-fall-frame motion, packed in one cache line: what every pair prediction
/// reads of each candidate (position X at `t_loc_s`, velocity V, radius). The pair scan is
/// bound by memory; one line per candidate instead of four.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Kin {
    pos_m: Vector3<f64>,
    t_loc_s: f64,
    vel_mps: Vector3<f64>,
    radius_m: f64,
}

impl Kin {
    /// Free-fall-frame position at `t_s`.
    #[inline(always)]
    fn at(&self, t_s: f64) -> Vector3<f64> {
        self.pos_m + self.vel_mps * (t_s - self.t_loc_s)
    }
}

/// The event-driven hard-sphere engine of one cell.
pub struct EventEngine {
    config: SimConfig,
    walls: Walls,
    table: ContactTable,
    /// Static grain data, ω and orientation; X and V are in `kin` (`g.pos` and `g.vel` are
    /// not kept up to date: [`EventEngine::grains`] gives the lab state).
    g: Grains,
    /// Free-fall-frame X, V at each grain's own time.
    kin: Vec<Kin>,
    /// Time at which each grain's stored orientation holds: it is brought forward only when
    /// ω changes (a collision) or for a snapshot, not at every event.
    t_rot: Vec<f64>,
    last_coll_s: Vec<f64>,
    last_partner: Vec<u32>,
    counter: Vec<u32>,
    /// Time of each grain's own next event (crossing, wall or recheck) as last scheduled.
    own_t: Vec<f64>,
    grid: Grid,
    /// The grid frame: the inertial frame that matched the lab in position and velocity at
    /// `anchor_t_s` (D and U of the gravity track then). Cell membership and crossings are in
    /// it, so a crossing is a straight line (see [`EventEngine::grid_motion`]).
    anchor_t_s: f64,
    anchor_d_m: Vector3<f64>,
    anchor_u_mps: Vector3<f64>,
    cal: Calendar,
    gravity: GravityTrack,
    dt_s: f64,
    step: u64,
    t_now: f64,
    dirty: bool,
    a_bound: [f64; 2],
    /// Highest z the bottom piston face and lowest z the top face can reach, queued ramps
    /// included (opposed pistons; ±∞ for the moving box, whose faces are always searched).
    piston_reach_m: [f64; 2],
    pulses: Vec<Pulse>,
    wall_impulse_n_s: Vec<Vector3<f64>>,
    impacts: Vec<ImpactEvent>,
    impacts_dropped: u64,
    view: OnceCell<Grains>,
    stats: EventStats,
    window_start_s: f64,
    window_count: Vec<u32>,
    collapse_limit: u64,
    /// Calendar size at which stale events are swept out.
    compact_at: usize,
}

impl std::fmt::Debug for EventEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EventEngine")
            .field("grains", &self.g.len())
            .field("t_s", &self.t_now)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

/// Impacts kept between two drains (as the soft-sphere engine).
const MAX_PENDING_IMPACTS: usize = crate::model::MAX_PENDING_IMPACTS;

impl EventEngine {
    /// Validates the configuration (the soft-sphere engine's validation) and places the
    /// grains at random with the same seeded placement as the soft-sphere engine.
    pub fn new(config: SimConfig) -> Result<Self, EngineError> {
        let (walls, init) = seeded_start(&config)?;
        Self::build(config, walls, &init)
    }

    /// Validates the configuration and starts from the given grains.
    pub fn from_grains(config: SimConfig, init: &[GrainInit]) -> Result<Self, EngineError> {
        config.validate()?;
        let walls = Walls::from_config(&config.cell);
        Self::build(config, walls, init)
    }

    fn build(config: SimConfig, walls: Walls, init: &[GrainInit]) -> Result<Self, EngineError> {
        let g = Grains::from_init(&config, init)?;
        let table = ContactTable::from_config(&config);
        let dt_s = table.min_contact_time_s() / config.integration.steps_per_contact;
        let n = g.len();
        let r_max = g.radius.iter().copied().fold(config.max_radius_m(), f64::max);
        let (z_lo, z_hi) = config.cell.z_extent_m();
        let lo = Vector3::new(-walls.half_x_m, -walls.half_y_m, z_lo);
        let hi = Vector3::new(walls.half_x_m, walls.half_y_m, z_hi);
        // Cubes one largest contact distance wide: the fewest pair candidates. (Cells of
        // (V/N)^⅓ cross less often in a dilute gas but cost 1.5× more CPU at N = 4000; 1.3×
        // and 1.6× cut the crossings by 21 % and 38 % and still cost 2–7 % more.)
        let cell_m = 2.0 * r_max * (1.0 + 1e-6);
        let mut grid = Grid::new(lo, hi, cell_m, n);
        for i in 0..n {
            let c = grid.coords_of(&g.pos[i]);
            grid.insert(i, c);
        }
        let nwalls = walls.count();
        let mut e = EventEngine {
            config,
            walls,
            table,
            kin: (0..n)
                .map(|i| Kin { pos_m: g.pos[i], t_loc_s: 0.0, vel_mps: g.vel[i], radius_m: g.radius[i] })
                .collect(),
            g,
            t_rot: vec![0.0; n],
            last_coll_s: vec![f64::NEG_INFINITY; n],
            last_partner: vec![u32::MAX; n],
            counter: vec![0; n],
            own_t: vec![f64::NEG_INFINITY; n],
            grid,
            anchor_t_s: 0.0,
            anchor_d_m: Vector3::zeros(),
            anchor_u_mps: Vector3::zeros(),
            cal: Calendar::default(),
            gravity: GravityTrack::none(),
            dt_s,
            step: 0,
            t_now: 0.0,
            dirty: true,
            a_bound: [0.0; 2],
            piston_reach_m: [f64::INFINITY, f64::NEG_INFINITY],
            pulses: Vec::new(),
            wall_impulse_n_s: vec![Vector3::zeros(); nwalls],
            impacts: Vec::new(),
            impacts_dropped: 0,
            view: OnceCell::new(),
            stats: EventStats::default(),
            window_start_s: 0.0,
            window_count: vec![0; n],
            collapse_limit: COLLAPSE_EVENTS,
            compact_at: 8 * n + 4096,
        };
        e.repredict_all();
        Ok(e)
    }

    /// Sets the collapse guard's limit: events one grain may have within
    /// [`COLLAPSE_WINDOW_S`] (default [`COLLAPSE_EVENTS`]; at least 1).
    pub fn set_collapse_limit(&mut self, events: u64) {
        self.collapse_limit = events.max(1);
    }

    /// Event counts so far.
    pub fn stats(&self) -> EventStats {
        self.stats
    }

    /// Time of the last processed event or step boundary (s).
    pub fn event_time_s(&self) -> f64 {
        self.t_now
    }

    /// Events held by the calendar (valid and stale).
    pub fn calendar_len(&self) -> usize {
        self.cal.len()
    }

    /// Bytes of engine state (grains, calendar, cells), approximately.
    pub fn memory_bytes(&self) -> usize {
        self.g.memory_bytes()
            + self.cal.len() * Calendar::slot_bytes()
            + self.grid.memory_bytes()
            + self.g.len() * (std::mem::size_of::<Kin>() + 8 + 8 + 4 + 4 + 4)
    }

    /// Linear momentum Σ m v in the lab frame now (kg·m/s).
    pub fn momentum(&self) -> Vector3<f64> {
        let g = self.grains();
        (0..g.len()).fold(Vector3::zeros(), |acc, i| acc + g.vel[i] * g.mass[i])
    }

    fn refresh_bounds(&mut self) {
        self.a_bound =
            [self.walls.bottom.acceleration_bound_mps2(), self.walls.top.acceleration_bound_mps2()];
        if self.walls.motion == CellMotion::WholeBox {
            self.a_bound[1] = self.a_bound[0];
            self.piston_reach_m = [f64::INFINITY, f64::NEG_INFINITY];
        } else {
            let (b, t) = (&self.walls.bottom, &self.walls.top);
            self.piston_reach_m =
                [b.rest_m() + b.max_excursion_m().abs(), t.rest_m() - t.max_excursion_m().abs()];
        }
    }

    /// Brings every grain to `t_now`, re-anchors the grid frame to the lab (each grain into
    /// the cell of its lab position) and predicts every event again.
    fn repredict_all(&mut self) {
        self.refresh_bounds();
        self.cal.clear();
        let t = self.t_now;
        self.gravity.extend_to(t + RECHECK_S);
        let (d, u, _) = self.gravity.at(t);
        (self.anchor_t_s, self.anchor_d_m, self.anchor_u_mps) = (t, d, u);
        for i in 0..self.g.len() {
            self.advance(i, t);
            self.counter[i] = self.counter[i].wrapping_add(1);
            let c = self.grid.coords_of(&(self.kin[i].pos_m + d));
            if c != self.grid.cell_of(i) {
                self.grid.remove(i);
                self.grid.insert(i, c);
            }
        }
        for i in 0..self.g.len() {
            self.predict(i);
        }
        self.dirty = false;
    }

    /// Moves grain `i`'s stored position forward to `t` (free flight); the orientation
    /// follows in [`Self::advance_rotation`].
    #[inline]
    fn advance(&mut self, i: usize, t: f64) {
        let k = &mut self.kin[i];
        let dt = t - k.t_loc_s;
        if dt != 0.0 {
            k.pos_m += k.vel_mps * dt;
            k.t_loc_s = t;
        }
    }

    /// Brings grain `i`'s orientation forward to `t` (before its ω changes).
    #[inline]
    fn advance_rotation(&mut self, i: usize, t: f64) {
        let dt = t - self.t_rot[i];
        if dt != 0.0 {
            let w = self.g.omega[i];
            if w != Vector3::zeros() {
                self.g.orientation[i] = rotate(self.g.orientation[i], w * dt);
            }
            self.t_rot[i] = t;
        }
    }

    /// Lab position and velocity of grain `i` at `t` (knots must reach `t`).
    #[inline]
    fn lab(&self, i: usize, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (d, u, _) = self.gravity.at(t);
        let k = &self.kin[i];
        (k.at(t) + d, k.vel_mps + u)
    }

    /// Grain `i`'s position and velocity at `t` in the grid frame: a straight line,
    /// P(t) = X + V (t − t_i) + D_a + U_a (t − t_a). The lab position is P + G(t) with
    /// G = D(t) − D_a − U_a (t − t_a), the same for every grain, so grid cells hold the same
    /// neighbours as lab cells would; |G| ≤ ½ |g|max (t − t_a)².
    #[inline]
    fn grid_motion(&self, i: usize, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let k = &self.kin[i];
        let w = k.vel_mps + self.anchor_u_mps;
        let p = k.pos_m
            + k.vel_mps * (t - k.t_loc_s)
            + self.anchor_d_m
            + self.anchor_u_mps * (t - self.anchor_t_s);
        (p, w)
    }

    /// How long the grid frame may stay anchored under the gravity bound `gb` (s).
    fn anchor_period_s(&self) -> f64 {
        let g = self.gravity.bound().amax();
        if g <= 0.0 {
            return f64::INFINITY;
        }
        let cell_m = self.grid.cell_size_m();
        (2.0 * GRID_DRIFT_CELLS * cell_m / g).sqrt().clamp(GRID_ANCHOR_MIN_S, GRID_ANCHOR_MAX_S)
    }

    /// Predicts grain `i`'s next events from `t_now` and schedules them.
    fn predict(&mut self, i: usize) {
        let t = self.t_now;
        let ci = self.counter[i];
        let Kin { pos_m: x, t_loc_s: tl, vel_mps: v, radius_m: r } = self.kin[i];
        let tol = CONTACT_TOLERANCE * r;
        let gb = self.gravity.bound();
        let grav = &self.gravity;
        let path = |tt: f64| {
            let (d, u, _) = grav.at(tt);
            (x + v * (tt - tl) + d, v + u)
        };
        let mut own_t = t + RECHECK_S;
        let mut own = EventKind::Recheck;
        // Cell crossing: a straight line in the grid frame.
        let c = self.grid.cell_of(i);
        let (pg, wg) = self.grid_motion(i, t);
        for axis in 0..3 {
            let (lo, hi, outer_lo, outer_hi) = self.grid.bounds(axis, c[axis]);
            let (p, w) = (pg[axis], wg[axis]);
            let (face, dir) = if w > 0.0 && !outer_hi {
                (hi, 1)
            } else if w < 0.0 && !outer_lo {
                (lo, -1)
            } else {
                continue;
            };
            let tc = t + ((face - p) / w).max(0.0);
            if tc < own_t {
                (own_t, own) = (tc, EventKind::Cell { axis: axis as u8, dir });
            }
        }
        // The lab is the grid frame shifted by G (see `grid_motion`): over [t, own_t],
        // |G| ≤ |G(t)| + |G'(t)| h + ½ g h² per axis.
        let h = own_t - t;
        let (d_now, u_now, _) = grav.at(t);
        let g_now = d_now - self.anchor_d_m - self.anchor_u_mps * (t - self.anchor_t_s);
        let gp_now = u_now - self.anchor_u_mps;
        let drift = g_now.abs() + gp_now.abs() * h + gb * (0.5 * h * h);
        // Walls.
        let walls = &self.walls;
        let a_box = if walls.motion == CellMotion::WholeBox { self.a_bound[0] } else { 0.0 };
        // The centre stays in its cell [lo, hi] until own_t (a crossing is an own event), so a
        // fixed side wall or a piston beyond the cell's reach cannot be touched before then:
        // its search is skipped (it could only find nothing). The margin covers a centre a
        // rounding error outside the cell just after a crossing; an outer cell is open on
        // its outer side (a grain beyond the grid is clamped into it).
        let margin = tol + 1e-9 * r;
        let open_bounds = |axis: usize| {
            let (lo, hi, outer_lo, outer_hi) = self.grid.bounds(axis, c[axis]);
            let (lo, hi) = (lo - drift[axis], hi + drift[axis]);
            (if outer_lo { f64::NEG_INFINITY } else { lo }, if outer_hi { f64::INFINITY } else { hi })
        };
        let (x_lo, x_hi) = open_bounds(0);
        let (y_lo, y_hi) = open_bounds(1);
        let (z_lo, z_hi) = open_bounds(2);
        let out_of_reach = [
            z_lo - r - self.piston_reach_m[0],
            self.piston_reach_m[1] - z_hi - r,
            x_lo + walls.half_x_m - r,
            walls.half_x_m - x_hi - r,
            y_lo + walls.half_y_m - r,
            walls.half_y_m - y_hi - r,
        ];
        for w in 0..walls.count() {
            if out_of_reach.get(w).is_some_and(|&gap| gap > margin) {
                continue;
            }
            let m = match w {
                0 => gb.z + self.a_bound[0],
                1 => gb.z + self.a_bound[1],
                2 | 3 => gb.x,
                4 | 5 => gb.y,
                _ => gb.norm() + a_box,
            };
            match first_contact(t, own_t, m, tol, |tt| {
                let (p, vel) = path(tt);
                let gap = wall_gap(walls, w, &p, &vel, r, tt);
                (gap.f, gap.fp)
            }) {
                Hit::At(tw) => (own_t, own) = (tw, EventKind::Wall(WallId(w as u8))),
                Hit::Stalled(ts) => (own_t, own) = (ts, EventKind::Recheck),
                Hit::None => {}
            }
        }
        self.cal.push(own_t, i as u32, ci, own);
        self.own_t[i] = own_t;
        // Pairs that collide before i's own next event, and not after j's: j's own event
        // (pushed before this one, so first at equal times) or an earlier event of j changes
        // j's counter first, so such a pair event could only be popped as stale.
        let xi = x + v * (t - tl);
        let (kin, counter, own_ts, cal) = (&self.kin, &self.counter, &self.own_t, &mut self.cal);
        self.grid.for_each_near(c, |j| {
            let ju = j as usize;
            if ju == i {
                return;
            }
            let kj = &kin[ju];
            let xj = kj.at(t);
            if let Some(d) = pair_time(xi - xj, v - kj.vel_mps, r + kj.radius_m) {
                let tp = t + d;
                if tp <= own_t && tp < own_ts[ju] {
                    cal.push(tp, i as u32, ci, EventKind::Pair { j, count_j: counter[ju] });
                }
            }
        });
    }

    fn valid(&self, ev: &Event) -> bool {
        let i = ev.i as usize;
        if self.counter[i] != ev.count_i {
            return false;
        }
        match ev.kind {
            EventKind::Pair { j, count_j } => self.counter[j as usize] == count_j,
            _ => true,
        }
    }

    fn bump(&mut self, i: usize) -> Result<(), EngineError> {
        self.counter[i] = self.counter[i].wrapping_add(1);
        let c = &mut self.window_count[i];
        *c += 1;
        if u64::from(*c) > self.collapse_limit {
            let p = self.last_partner[i];
            let partner = if p == u32::MAX {
                "none".to_string()
            } else if p >= 1 << 24 {
                format!("wall {}", WallId((p - (1 << 24)) as u8).name())
            } else {
                format!("grain {p}")
            };
            return Err(EngineError::InelasticCollapse {
                t_s: self.t_now,
                grain: i,
                partner,
                events: u64::from(*c),
                window_s: COLLAPSE_WINDOW_S,
                limit: self.collapse_limit,
            });
        }
        Ok(())
    }

    /// Processes the next valid event if it is due at or before `t_limit`; returns its kind.
    fn process_next(&mut self, t_limit: f64) -> Result<Option<EventKind>, EngineError> {
        loop {
            let Some(ev) = self.cal.peek() else { return Ok(None) };
            if ev.t_s > t_limit {
                return Ok(None);
            }
            self.cal.pop();
            if !self.valid(&ev) {
                self.stats.stale += 1;
                continue;
            }
            self.stats.max_lateness_s = self.stats.max_lateness_s.max(self.t_now - ev.t_s);
            let t = ev.t_s.max(self.t_now);
            self.t_now = t;
            if t - self.window_start_s >= COLLAPSE_WINDOW_S {
                self.window_count.fill(0);
                self.window_start_s = t;
            }
            self.gravity.extend_to(t + RECHECK_S);
            let i = ev.i as usize;
            match ev.kind {
                EventKind::Pair { j, .. } => {
                    let j = j as usize;
                    self.advance(i, t);
                    self.advance(j, t);
                    self.advance_rotation(i, t);
                    self.advance_rotation(j, t);
                    self.collide_pair(i, j, t)?;
                    self.bump(i)?;
                    self.bump(j)?;
                    self.predict(i);
                    self.predict(j);
                    self.stats.pair += 1;
                }
                EventKind::Wall(w) => {
                    self.advance(i, t);
                    self.advance_rotation(i, t);
                    self.collide_wall(i, w, t)?;
                    self.bump(i)?;
                    self.predict(i);
                    self.stats.wall += 1;
                }
                EventKind::Cell { axis, dir } => {
                    self.advance(i, t);
                    self.grid.shift(i, axis as usize, dir);
                    self.bump(i)?;
                    self.predict(i);
                    self.stats.cell += 1;
                }
                EventKind::Recheck => {
                    self.advance(i, t);
                    self.bump(i)?;
                    self.predict(i);
                    self.stats.recheck += 1;
                }
            }
            if self.cal.len() > self.compact_at {
                let counter = &self.counter;
                self.cal.retain(|e| {
                    counter[e.i as usize] == e.count_i
                        && match e.kind {
                            EventKind::Pair { j, count_j } => counter[j as usize] == count_j,
                            _ => true,
                        }
                });
                self.compact_at = 2 * self.cal.len() + 8 * self.g.len() + 4096;
            }
            self.view = OnceCell::new();
            return Ok(Some(ev.kind));
        }
    }

    /// Processes exactly one event (for tests and tools): returns its kind, or None if the
    /// calendar is empty. The step counter does not move.
    pub fn next_event(&mut self) -> Result<Option<EventKind>, EngineError> {
        if self.dirty {
            self.repredict_all();
        }
        self.process_next(f64::INFINITY)
    }

    fn collide_pair(&mut self, i: usize, j: usize, t: f64) -> Result<(), EngineError> {
        let g = &mut self.g;
        let kin = &mut self.kin;
        let d = kin[i].pos_m - kin[j].pos_m;
        let dist = d.norm();
        if dist <= 0.0 {
            return Err(EngineError::NonFinite { t_s: t, step: self.step, grain: i });
        }
        let n = d / dist;
        let (ri, rj) = (g.radius[i], g.radius[j]);
        let gv = collide::contact_velocity(n, kin[i].vel_mps, g.omega[i], ri, kin[j].vel_mps, g.omega[j], rj);
        let p = self.table.pair(g.species[i], g.species[j]);
        let recent = t - self.last_coll_s[i] < p.contact_time_s || t - self.last_coll_s[j] < p.contact_time_s;
        if recent {
            self.stats.tc_elastic += 1;
        }
        let eps = if recent { 1.0 } else { self.config.material.restitution };
        let m_eff = g.mass[i] * g.mass[j] / (g.mass[i] + g.mass[j]);
        let jv = collide::impulse(n, gv, m_eff, eps, p.mu);
        kin[i].vel_mps += jv * g.inv_mass[i];
        kin[j].vel_mps -= jv * g.inv_mass[j];
        let tq = n.cross(&jv);
        g.omega[i] -= tq * (ri * g.inv_inertia[i]);
        g.omega[j] -= tq * (rj * g.inv_inertia[j]);
        self.last_coll_s[i] = t;
        self.last_coll_s[j] = t;
        self.last_partner[i] = j as u32;
        self.last_partner[j] = i as u32;
        for k in [i, j] {
            let ok = kin[k].vel_mps.iter().chain(g.omega[k].iter()).all(|x| x.is_finite());
            if !ok {
                return Err(EngineError::NonFinite { t_s: t, step: self.step, grain: k });
            }
        }
        Ok(())
    }

    fn collide_wall(&mut self, i: usize, w: WallId, t: f64) -> Result<(), EngineError> {
        let (p, v) = self.lab(i, t);
        let r = self.g.radius[i];
        let gap = wall_gap(&self.walls, w.index(), &p, &v, r, t);
        let wp = self.table.wall(self.g.species[i]);
        let (tc, mu) = (wp.contact_time_s, wp.mu);
        let gv = collide::contact_velocity(gap.n, v, self.g.omega[i], r, gap.wall_v, Vector3::zeros(), 0.0);
        let recent = t - self.last_coll_s[i] < tc;
        let eps = if recent { 1.0 } else { self.config.material.restitution };
        let m = self.g.mass[i];
        let jv = collide::impulse(gap.n, gv, m, eps, mu);
        self.kin[i].vel_mps += jv * self.g.inv_mass[i];
        self.g.omega[i] -= gap.n.cross(&jv) * (r * self.g.inv_inertia[i]);
        self.last_coll_s[i] = t;
        self.last_partner[i] = (1 << 24) + w.0 as u32;
        if !self.kin[i].vel_mps.iter().chain(self.g.omega[i].iter()).all(|x| x.is_finite()) {
            return Err(EngineError::NonFinite { t_s: t, step: self.step, grain: i });
        }
        let jn = jv.dot(&gap.n);
        if jn > 0.0 {
            self.pulses.push(Pulse { wall: w.index(), t0_s: t, duration_s: tc, impulse_n_s: -jv, done: 0.0 });
            let ev = ImpactEvent {
                grain: i as u32,
                wall: w,
                t_start_s: t,
                t_end_s: t + tc,
                normal_speed_mps: -gv.dot(&gap.n),
                impulse_normal_n_s: jn,
                impulse_n_s: -jv,
                peak_force_n: std::f64::consts::FRAC_PI_2 * jn / tc,
                point_m: p - gap.n * r,
            };
            if self.impacts.len() < MAX_PENDING_IMPACTS {
                self.impacts.push(ev);
            } else {
                self.impacts_dropped += 1;
            }
        }
        Ok(())
    }

    /// Processes every event up to simulated time `t_s` (without moving the step counter).
    pub fn advance_to(&mut self, t_s: f64) -> Result<(), EngineError> {
        if self.t_now - self.anchor_t_s >= self.anchor_period_s() {
            self.dirty = true;
        }
        if self.dirty {
            self.repredict_all();
        }
        while self.process_next(t_s)?.is_some() {}
        if t_s > self.t_now {
            self.t_now = t_s;
            self.gravity.extend_to(t_s + RECHECK_S);
            self.gravity.prune_before(t_s);
            self.view = OnceCell::new();
        }
        Ok(())
    }

    /// The grain state in the lab frame at `t_now`.
    fn snapshot(&self) -> Grains {
        let mut out = self.g.clone();
        let t = self.t_now;
        let (d, u, _) = self.gravity.at(t);
        for i in 0..out.len() {
            let k = &self.kin[i];
            out.pos[i] = k.pos_m + k.vel_mps * (t - k.t_loc_s) + d;
            out.vel[i] = k.vel_mps + u;
            let dt_rot = t - self.t_rot[i];
            if dt_rot != 0.0 && self.g.omega[i] != Vector3::zeros() {
                out.orientation[i] = rotate(self.g.orientation[i], self.g.omega[i] * dt_rot);
            }
        }
        out
    }

    /// Worst overlaps and any escaped grain at the current time (grid pairs, all walls).
    pub fn invariants(&self) -> Invariants {
        let g = self.grains();
        let frame = self.wall_frame();
        let mut out = Invariants { pair_overlap_rel: 0.0, wall_overlap_rel: 0.0, escaped: None };
        for i in 0..g.len() {
            let c = self.grid.cell_of(i);
            self.grid.for_each_near(c, |j| {
                let j = j as usize;
                if j <= i {
                    return;
                }
                let s = g.radius[i] + g.radius[j];
                let d = (g.pos[i] - g.pos[j]).norm();
                if d < s {
                    out.pair_overlap_rel = out.pair_overlap_rel.max((s - d) / g.radius[i].min(g.radius[j]));
                }
            });
            let r = g.radius[i];
            crate::model::walls::for_each_wall_contact(&self.walls, &frame, &g.pos[i], r, |tch| {
                out.wall_overlap_rel = out.wall_overlap_rel.max(-tch.overlap_m / r);
            });
            let p = g.pos[i];
            let escaped = p.x.abs() > self.walls.half_x_m
                || p.y.abs() > self.walls.half_y_m
                || p.z < frame.z_bottom_m
                || p.z > frame.z_top_m
                || !p.iter().all(|x| x.is_finite());
            if escaped && out.escaped.is_none() {
                out.escaped = Some(i);
            }
        }
        out
    }
}

impl Engine for EventEngine {
    fn kind(&self) -> EngineKind {
        EngineKind::Event
    }
    fn events_processed(&self) -> Option<u64> {
        Some(self.stats.events())
    }
    fn config(&self) -> &SimConfig {
        &self.config
    }
    fn dt_s(&self) -> f64 {
        self.dt_s
    }
    fn step_index(&self) -> u64 {
        self.step
    }
    fn time_s(&self) -> f64 {
        self.step as f64 * self.dt_s
    }
    fn run_steps(&mut self, n: u64) -> Result<(), EngineError> {
        let target = (self.step + n) as f64 * self.dt_s;
        self.advance_to(target)?;
        self.step += n;
        Ok(())
    }
    fn grains(&self) -> &Grains {
        self.view.get_or_init(|| self.snapshot())
    }
    fn walls(&self) -> &Walls {
        &self.walls
    }
    fn walls_mut(&mut self) -> &mut Walls {
        // The drive changes from now on: every prediction is redone before the next event.
        self.dirty = true;
        &mut self.walls
    }
    fn wall_frame(&self) -> WallFrame {
        self.walls.frame(self.t_now, self.t_now)
    }
    fn set_gravity(&mut self, field: Box<dyn AccelerationField>) {
        let t = self.t_now;
        let (d_old, u_old, _) = self.gravity.at(t);
        let mut track = GravityTrack::new(field, t);
        track.extend_to(t + RECHECK_S);
        let (d_new, u_new, _) = track.at(t);
        for i in 0..self.g.len() {
            self.advance(i, t);
            self.kin[i].pos_m += d_old - d_new;
            self.kin[i].vel_mps += u_old - u_new;
        }
        self.gravity = track;
        self.dirty = true;
        self.view = OnceCell::new();
    }
    fn take_wall_impulses_n_s(&mut self, out: &mut Vec<Vector3<f64>>) {
        let t = self.t_now;
        for p in &mut self.pulses {
            let u = ((t - p.t0_s) / p.duration_s).clamp(0.0, 1.0);
            let frac = 0.5 * (1.0 - (std::f64::consts::PI * u).cos());
            let frac = if u >= 1.0 { 1.0 } else { frac };
            if let Some(acc) = self.wall_impulse_n_s.get_mut(p.wall) {
                *acc += p.impulse_n_s * (frac - p.done);
            }
            p.done = frac;
        }
        self.pulses.retain(|p| p.done < 1.0);
        out.clear();
        out.extend_from_slice(&self.wall_impulse_n_s);
        self.wall_impulse_n_s.fill(Vector3::zeros());
    }
    fn drain_impacts(&mut self) -> Vec<ImpactEvent> {
        std::mem::take(&mut self.impacts)
    }
    fn impacts_dropped(&self) -> u64 {
        self.impacts_dropped
    }
    fn wall_contacts(&self) -> &[WallContact] {
        &[]
    }
    fn kinetic_energy_j(&self) -> f64 {
        let g = self.grains();
        (0..g.len())
            .map(|i| {
                0.5 * g.mass[i] * g.vel[i].norm_squared() + 0.5 / g.inv_inertia[i] * g.omega[i].norm_squared()
            })
            .sum()
    }
}

impl From<EventEngine> for Box<dyn Engine> {
    fn from(e: EventEngine) -> Self {
        Box::new(e)
    }
}

/// A grain–wall gap and its rate, with the contact normal and the wall's surface velocity.
#[derive(Clone, Copy, Debug)]
struct Gap {
    f: f64,
    fp: f64,
    n: Vector3<f64>,
    wall_v: Vector3<f64>,
}

/// Position and velocity of the bottom (or top) piston, and the box's z offset and velocity.
#[inline]
fn piston(walls: &Walls, top: bool, t: f64) -> (f64, f64) {
    match walls.motion {
        CellMotion::OpposedPistons => {
            let k = if top { walls.top.kinematics(t) } else { walls.bottom.kinematics(t) };
            (k.z_m, k.v_mps)
        }
        CellMotion::WholeBox => {
            let b = walls.bottom.kinematics(t);
            if top {
                (walls.top.rest_m() + b.z_m - walls.bottom.rest_m(), b.v_mps)
            } else {
                (b.z_m, b.v_mps)
            }
        }
    }
}

#[inline]
fn box_motion(walls: &Walls, t: f64) -> (f64, f64) {
    match walls.motion {
        CellMotion::OpposedPistons => (0.0, 0.0),
        CellMotion::WholeBox => {
            let b = walls.bottom.kinematics(t);
            (b.z_m - walls.bottom.rest_m(), b.v_mps)
        }
    }
}

/// Gap between a grain (lab centre `p`, velocity `v`, radius `r`) and wall `w` at `t`.
#[inline]
fn wall_gap(walls: &Walls, w: usize, p: &Vector3<f64>, v: &Vector3<f64>, r: f64, t: f64) -> Gap {
    let side = |n: Vector3<f64>, f: f64, fp: f64| {
        let vz = if walls.motion == CellMotion::WholeBox { box_motion(walls, t).1 } else { 0.0 };
        Gap { f, fp, n, wall_v: Vector3::new(0.0, 0.0, vz) }
    };
    match w {
        0 => {
            let (z, vz) = piston(walls, false, t);
            Gap { f: p.z - z - r, fp: v.z - vz, n: Vector3::z(), wall_v: Vector3::new(0.0, 0.0, vz) }
        }
        1 => {
            let (z, vz) = piston(walls, true, t);
            Gap { f: z - p.z - r, fp: vz - v.z, n: -Vector3::z(), wall_v: Vector3::new(0.0, 0.0, vz) }
        }
        2 => side(Vector3::x(), p.x + walls.half_x_m - r, v.x),
        3 => side(-Vector3::x(), walls.half_x_m - p.x - r, -v.x),
        4 => side(Vector3::y(), p.y + walls.half_y_m - r, v.y),
        5 => side(-Vector3::y(), walls.half_y_m - p.y - r, -v.y),
        k => {
            let Some(pg) = walls.partitions.get(k - WallId::FIXED_COUNT) else {
                return Gap { f: f64::INFINITY, fp: 0.0, n: Vector3::z(), wall_v: Vector3::zeros() };
            };
            let (dz, vz) = box_motion(walls, t);
            let (nc, sc) = match pg.axis {
                PartitionAxis::X => (p.x, p.y),
                PartitionAxis::Y => (p.y, p.x),
            };
            let cz = (p.z - dz).clamp(pg.z_lo_m, pg.z_hi_m) + dz;
            let cs = sc.clamp(-pg.half_span_m, pg.half_span_m);
            let d = match pg.axis {
                PartitionAxis::X => Vector3::new(nc, sc - cs, p.z - cz),
                PartitionAxis::Y => Vector3::new(sc - cs, nc, p.z - cz),
            };
            let dist = d.norm();
            if dist <= 0.0 {
                return Gap { f: -r, fp: -1.0, n: Vector3::x(), wall_v: Vector3::new(0.0, 0.0, vz) };
            }
            let n = d / dist;
            let wall_v = Vector3::new(0.0, 0.0, vz);
            Gap { f: dist - r, fp: n.dot(&(v - wall_v)), n, wall_v }
        }
    }
}

/// P ← q(θ) ∗ P for the rotation vector θ (axis θ̂, angle |θ|), normalised.
#[inline]
fn rotate(p: Quaternion<f64>, theta: Vector3<f64>) -> Quaternion<f64> {
    let a = theta.norm();
    if a == 0.0 {
        return p;
    }
    let (s, c) = (0.5 * a).sin_cos();
    let k = s / a;
    let q = Quaternion::new(c, theta.x * k, theta.y * k, theta.z * k) * p;
    let n = q.norm();
    if n > 0.0 {
        q / n
    } else {
        Quaternion::identity()
    }
}
