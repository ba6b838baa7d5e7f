//! The event calendar: a binary heap of predicted events, earliest first, with lazy
//! invalidation by per-grain event counters (an event is stale once any grain it involves
//! has had another event since it was predicted). O(log n) per push and pop.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::engine::WallId;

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
    /// Insertion number: ties in time are broken by it, so the order is deterministic.
    seq: u64,
}

impl Eq for Event {}

impl Ord for Event {
    fn cmp(&self, other: &Self) -> Ordering {
        // Reversed: BinaryHeap is a max-heap and the earliest event must come first.
        other.t_s.total_cmp(&self.t_s).then_with(|| other.seq.cmp(&self.seq))
    }
}

impl PartialOrd for Event {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The calendar.
#[derive(Debug, Default)]
pub struct Calendar {
    heap: BinaryHeap<Event>,
    seq: u64,
}

impl Calendar {
    /// Schedules an event.
    pub fn push(&mut self, t_s: f64, i: u32, count_i: u32, kind: EventKind) {
        self.seq += 1;
        self.heap.push(Event { t_s, i, count_i, kind, seq: self.seq });
    }

    /// The earliest event, without removing it.
    pub fn peek(&self) -> Option<&Event> {
        self.heap.peek()
    }

    /// Removes and returns the earliest event.
    pub fn pop(&mut self) -> Option<Event> {
        self.heap.pop()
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
    pub fn retain(&mut self, valid: impl FnMut(&Event) -> bool) {
        self.heap.retain(valid);
    }
}
