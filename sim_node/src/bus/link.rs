//! The link between the instrument and the ground, as a protocol's link faults make it
//! (`loss_of_signal`, `bus_delay`): what the bus carries is held or dropped as a real link
//! would, in order (first in, first out); the MCAP recording is never affected (it records
//! what the instrument produced).

use std::collections::VecDeque;

use msgs::catalogue::TopicKey;

/// Most payload bytes held on board while the link is down or slow: beyond it, a message is
/// dropped and counted (the same bound as a transport's own buffer).
pub const MAX_HELD_BYTES: usize = 64 << 20;

/// A link fault over a window of simulated time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkFault {
    /// Start (s).
    pub start_s: f64,
    /// End (s), exclusive.
    pub end_s: f64,
    /// What the link does meanwhile.
    pub kind: LinkFaultKind,
}

/// What a link fault does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinkFaultKind {
    /// No telemetry gets through; with `queue` it is held and sent when the link returns.
    LossOfSignal {
        /// Store and forward instead of dropping.
        queue: bool,
    },
    /// Every message produced in the window reaches the bus `delay_s` later.
    Delay {
        /// Delay (s).
        delay_s: f64,
    },
}

/// A message held on board: due at `release_s`, then published with its own stamp `t_s`.
#[derive(Debug)]
pub(super) struct Held {
    pub release_s: f64,
    pub key: TopicKey,
    pub t_s: f64,
    pub cdr: Vec<u8>,
}

/// The link's state: its faults, what it holds, and what it lost.
#[derive(Debug, Default)]
pub struct Link {
    faults: Vec<LinkFault>,
    held: VecDeque<Held>,
    held_bytes: usize,
    /// Messages dropped by a loss of signal or a full on-board buffer.
    pub dropped: u64,
    /// Messages held (queued by a loss of signal or delayed) so far.
    pub held_total: u64,
}

/// What the link does with a message produced now.
#[derive(Debug, PartialEq)]
pub(super) enum Route {
    /// Publish it now (after whatever `due` released).
    Now,
    /// Held on board.
    Held,
    /// Lost.
    Dropped,
}

impl Link {
    /// A link with `faults`.
    pub fn new(faults: Vec<LinkFault>) -> Self {
        Link { faults, ..Link::default() }
    }

    /// Whether the link has any fault (else every message goes out at once).
    pub fn is_plain(&self) -> bool {
        self.faults.is_empty() && self.held.is_empty()
    }

    /// Messages held now.
    pub fn held_now(&self) -> usize {
        self.held.len()
    }

    /// Routes a message produced at simulated time `t_s`.
    pub(super) fn route(&mut self, key: TopicKey, t_s: f64, cdr: &[u8]) -> Route {
        let inside = |f: &LinkFault| t_s >= f.start_s - 1e-9 && t_s < f.end_s - 1e-9;
        let mut release_s = t_s;
        for f in self.faults.iter().filter(|f| inside(f)) {
            match f.kind {
                LinkFaultKind::LossOfSignal { queue: false } => {
                    self.dropped += 1;
                    return Route::Dropped;
                }
                LinkFaultKind::LossOfSignal { queue: true } => release_s = release_s.max(f.end_s),
                LinkFaultKind::Delay { delay_s } => release_s = release_s.max(t_s + delay_s),
            }
        }
        // First in, first out: nothing overtakes what the link still holds.
        if let Some(last) = self.held.back() {
            release_s = release_s.max(last.release_s);
        }
        if release_s <= t_s && self.held.is_empty() {
            return Route::Now;
        }
        if self.held_bytes + cdr.len() > MAX_HELD_BYTES {
            self.dropped += 1;
            return Route::Dropped;
        }
        self.held_bytes += cdr.len();
        self.held_total += 1;
        self.held.push_back(Held { release_s, key, t_s, cdr: cdr.to_vec() });
        Route::Held
    }

    /// The held messages due at simulated time `now_s` (all of them with `now_s` infinite), in
    /// order.
    pub(super) fn due(&mut self, now_s: f64) -> Vec<Held> {
        let mut out = Vec::new();
        while self.held.front().is_some_and(|h| h.release_s <= now_s + 1e-12) {
            if let Some(h) = self.held.pop_front() {
                self.held_bytes -= h.cdr.len();
                out.push(h);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lost_link_drops_or_queues_and_a_slow_one_delays_in_order() {
        let mut drop = Link::new(vec![LinkFault {
            start_s: 1.0,
            end_s: 2.0,
            kind: LinkFaultKind::LossOfSignal { queue: false },
        }]);
        assert_eq!(drop.route(TopicKey::Clock, 0.5, &[1]), Route::Now);
        assert_eq!(drop.route(TopicKey::Clock, 1.5, &[2]), Route::Dropped);
        assert_eq!(drop.route(TopicKey::Clock, 2.0, &[3]), Route::Now);
        assert_eq!(drop.dropped, 1);

        let mut queue = Link::new(vec![LinkFault {
            start_s: 1.0,
            end_s: 2.0,
            kind: LinkFaultKind::LossOfSignal { queue: true },
        }]);
        assert_eq!(queue.route(TopicKey::Clock, 1.2, &[1]), Route::Held);
        assert_eq!(queue.route(TopicKey::Clock, 1.7, &[2]), Route::Held);
        assert!(queue.due(1.9).is_empty());
        let out: Vec<f64> = queue.due(2.0).iter().map(|h| h.t_s).collect();
        assert_eq!(out, [1.2, 1.7]);
        assert!(queue.is_plain() || queue.held_now() == 0);

        let mut slow = Link::new(vec![LinkFault {
            start_s: 0.0,
            end_s: 1.0,
            kind: LinkFaultKind::Delay { delay_s: 0.5 },
        }]);
        assert_eq!(slow.route(TopicKey::Clock, 0.9, &[1]), Route::Held);
        // After the window a message would go at once, but it queues behind the held one.
        assert_eq!(slow.route(TopicKey::Clock, 1.1, &[2]), Route::Held);
        assert!(slow.due(1.39).is_empty());
        assert_eq!(slow.due(1.4).len(), 2);
        assert_eq!(slow.route(TopicKey::Clock, 1.5, &[3]), Route::Now);
    }
}
