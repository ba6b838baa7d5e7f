//! The event calendar: a 4-ary min-heap of predicted events, earliest first, with lazy
//! invalidation by per-grain event counters (an event is stale once any grain it involves
//! has had another event since it was predicted). O(log n) per push and pop.

use std::cmp::Ordering;

use crate::model::WallId;

/// What a predicted event is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EventKind {
    /// Collision of grain `i` with grain `j`; `count_j` is j's counter at prediction time.
    Pair {
        /// The other grain.
        j: u32,
        /// j's event counter when the event was predicted.
        count_j: u32,
    },
    /// Collision of grain `i` with a wall.
    Wall(WallId),
    /// Grain `i`'s centre leaves its cell along `axis` (0 x, 1 y, 2 z) towards `dir` (±1).
    Cell {
        /// Axis.
        axis: u8,
        /// Direction, −1 or +1.
        dir: i8,
    },
    /// No wall contact before this time could be excluded further ahead: predict again.
    Recheck,
}

/// One predicted event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Event {
    /// When (s).
    pub t_s: f64,
    /// The grain whose prediction made the event.
    pub i: u32,
    /// i's event counter when the event was predicted.
    pub count_i: u32,
    /// What.
    pub kind: EventKind,
}

/// An event as the heap stores it: 32 bytes (the kind packed into two words and the
/// insertion number's low bits), so two fit a cache line.
#[derive(Clone, Copy, Debug)]
struct Slot {
    t_s: f64,
    /// Insertion number × 4 + kind tag (0 pair, 1 wall, 2 cell, 3 recheck): ordering by it
    /// is ordering by insertion (the numbers are distinct).
    seq_tag: u64,
    i: u32,
    count_i: u32,
    a: u32,
    b: u32,
}

impl Slot {
    fn new(t_s: f64, i: u32, count_i: u32, kind: EventKind, seq: u64) -> Self {
        let (tag, a, b) = match kind {
            EventKind::Pair { j, count_j } => (0, j, count_j),
            EventKind::Wall(w) => (1, u32::from(w.0), 0),
            EventKind::Cell { axis, dir } => (2, u32::from(axis), dir as u8 as u32),
            EventKind::Recheck => (3, 0, 0),
        };
        Slot { t_s, seq_tag: (seq << 2) | tag, i, count_i, a, b }
    }

    fn event(&self) -> Event {
        let kind = match self.seq_tag & 3 {
            0 => EventKind::Pair { j: self.a, count_j: self.b },
            1 => EventKind::Wall(WallId(self.a as u8)),
            2 => EventKind::Cell { axis: self.a as u8, dir: self.b as u8 as i8 },
            _ => EventKind::Recheck,
        };
        Event { t_s: self.t_s, i: self.i, count_i: self.count_i, kind }
    }

    /// Earliest first; ties in time broken by insertion order, so the order is deterministic.
    #[inline(always)]
    fn before(&self, other: &Slot) -> bool {
        match self.t_s.total_cmp(&other.t_s) {
            Ordering::Less => true,
            Ordering::Greater => false,
            Ordering::Equal => self.seq_tag < other.seq_tag,
        }
    }
}

/// Children per node of the heap: a 4-ary heap has half the levels of a binary one and its
/// four children share two cache lines, so a pop touches fewer lines.
const ARITY: usize = 4;

/// The calendar: a 4-ary min-heap of `Slot`s. The pop order is the strict total order
/// (time, insertion number), whatever the heap's layout.
#[derive(Debug, Default)]
pub struct Calendar {
    heap: Vec<Slot>,
    seq: u64,
}

impl Calendar {
    /// Schedules an event.
    pub fn push(&mut self, t_s: f64, i: u32, count_i: u32, kind: EventKind) {
        self.seq += 1;
        let slot = Slot::new(t_s, i, count_i, kind, self.seq);
        let mut k = self.heap.len();
        self.heap.push(slot);
        while k > 0 {
            let parent = (k - 1) / ARITY;
            if !slot.before(&self.heap[parent]) {
                break;
            }
            self.heap[k] = self.heap[parent];
            k = parent;
        }
        self.heap[k] = slot;
    }

    /// The earliest event, without removing it.
    pub fn peek(&self) -> Option<Event> {
        self.heap.first().map(Slot::event)
    }

    /// Removes and returns the earliest event.
    pub fn pop(&mut self) -> Option<Event> {
        let last = self.heap.pop()?;
        let Some(&top) = self.heap.first() else { return Some(last.event()) };
        self.sift_down(0, last);
        Some(top.event())
    }

    /// Puts `slot` at hole `k` and moves it down to its place.
    fn sift_down(&mut self, mut k: usize, slot: Slot) {
        let n = self.heap.len();
        loop {
            let first = k * ARITY + 1;
            if first >= n {
                break;
            }
            let end = (first + ARITY).min(n);
            let mut best = first;
            for c in first + 1..end {
                if self.heap[c].before(&self.heap[best]) {
                    best = c;
                }
            }
            if !self.heap[best].before(&slot) {
                break;
            }
            self.heap[k] = self.heap[best];
            k = best;
        }
        self.heap[k] = slot;
    }

    /// Events held (valid and stale).
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// Whether no event is held.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// Drops every event.
    pub fn clear(&mut self) {
        self.heap.clear();
    }

    /// Keeps only the events `valid` accepts (compaction when stale events pile up).
    pub fn retain(&mut self, mut valid: impl FnMut(&Event) -> bool) {
        self.heap.retain(|s| valid(&s.event()));
        // Heapify bottom-up.
        let n = self.heap.len();
        if n > 1 {
            for k in (0..=(n - 2) / ARITY).rev() {
                let slot = self.heap[k];
                self.sift_down(k, slot);
            }
        }
    }

    /// Bytes per stored event.
    pub const fn slot_bytes() -> usize {
        std::mem::size_of::<Slot>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pops come out in (time, insertion) order for a shuffled mix of times with ties, and
    /// every kind survives the packing.
    #[test]
    fn pops_in_time_then_insertion_order() {
        let mut c = Calendar::default();
        let kinds = [
            EventKind::Pair { j: 7, count_j: u32::MAX },
            EventKind::Wall(WallId(9)),
            EventKind::Cell { axis: 2, dir: -1 },
            EventKind::Cell { axis: 0, dir: 1 },
            EventKind::Recheck,
        ];
        let mut want = Vec::new();
        for k in 0..1000u32 {
            // Times with many exact ties, out of order.
            let t = f64::from((k * 7919) % 97) * 0.25;
            let kind = kinds[k as usize % kinds.len()];
            c.push(t, k, k + 1, kind);
            want.push((t, k, kind));
        }
        want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut got = Vec::new();
        while let Some(e) = c.pop() {
            assert_eq!(e.count_i, e.i + 1);
            got.push((e.t_s, e.i, e.kind));
        }
        assert_eq!(got, want);
    }

    /// Retain keeps the heap order.
    #[test]
    fn retain_keeps_the_order() {
        let mut c = Calendar::default();
        for k in 0..500u32 {
            c.push(f64::from((k * 31) % 101), k, 0, EventKind::Recheck);
        }
        c.retain(|e| e.i % 3 != 0);
        let mut last = (f64::NEG_INFINITY, 0);
        let mut count = 0;
        while let Some(e) = c.pop() {
            assert!(e.i % 3 != 0);
            assert!((e.t_s, e.i) > last, "{:?} after {last:?}", (e.t_s, e.i));
            last = (e.t_s, e.i);
            count += 1;
        }
        assert_eq!(count, 500 - 167);
    }
}
