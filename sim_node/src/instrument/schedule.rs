//! When a stream is due: a whole number of engine steps per sample, so every stamp is exact
//! simulated time and every stream is deterministic.

/// A periodic stream's next due step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Schedule {
    /// Steps between two samples (≥ 1).
    pub(crate) period: u64,
    /// The next step at which the stream is due.
    pub(crate) next: u64,
}

impl Schedule {
    /// A stream at `rate_hz` with steps of `dt_s`; `None` for a stream that is off (rate 0,
    /// negative or not finite).
    pub(crate) fn new(rate_hz: f64, dt_s: f64) -> Option<Schedule> {
        if rate_hz.is_finite() && rate_hz > 0.0 {
            let period = ((1.0 / (rate_hz * dt_s)).round() as u64).max(1);
            Some(Schedule { period, next: period })
        } else {
            None
        }
    }

    /// A schedule that is never due.
    pub(crate) fn never() -> Schedule {
        Schedule { period: u64::MAX, next: u64::MAX }
    }

    /// Whether the stream is due at `step`; if so, the next due step moves one period on.
    pub(crate) fn due(&mut self, step: u64) -> bool {
        if step >= self.next {
            self.next += self.period;
            true
        } else {
            false
        }
    }
}

/// Whether an optional stream is due at `step` (and advances it if so).
pub(crate) fn due(s: &mut Option<Schedule>, step: u64) -> bool {
    s.as_mut().is_some_and(|s| s.due(step))
}
