//! The engine's start on the console: a line every few seconds while millions of grains are
//! placed and the engine builds its neighbour structures (`sim_node check` and `run`), so that
//! a long start is never silent, on a terminal or in a batch log alike.

use std::sync::atomic::{AtomicU8, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use granular::StartStage;

/// How often a line is printed while the start lasts; nothing is printed for a start shorter
/// than this.
pub const REPORT_EVERY: Duration = Duration::from_secs(5);

/// Where the start is, written by the engine's thread, read by the reporter.
#[derive(Default)]
pub struct StartProgress {
    /// 0: placing, 1: building.
    stage: AtomicU8,
    placed: AtomicUsize,
    total: AtomicUsize,
}

impl StartProgress {
    /// Records a stage reported by `granular::build_engine_reporting`.
    pub fn record(&self, stage: StartStage) {
        match stage {
            StartStage::Placing { placed, total } => {
                self.placed.store(placed, Ordering::Relaxed);
                self.total.store(total, Ordering::Relaxed);
            }
            StartStage::Building { grains } => {
                self.placed.store(grains, Ordering::Relaxed);
                self.stage.store(1, Ordering::Relaxed);
            }
        }
    }

    /// One console line for the start so far.
    pub fn line(&self, elapsed: Duration) -> String {
        let placed = self.placed.load(Ordering::Relaxed);
        let t_s = elapsed.as_secs_f64();
        if self.stage.load(Ordering::Relaxed) == 1 {
            return format!(
                "starting: {placed} grains placed, building the engine's neighbour lists ({t_s:.0} s)"
            );
        }
        let total = self.total.load(Ordering::Relaxed).max(1);
        let percent = 100.0 * placed as f64 / total as f64;
        format!("starting: placing the grains, {placed} of {total} ({percent:.0} %, {t_s:.0} s)")
    }
}

/// Runs `start` (which reports into the given [`StartProgress`]) while a reporter thread prints
/// a line on stderr every [`REPORT_EVERY`]; after a start that printed, says how long it took.
pub fn with_progress<T>(start: impl FnOnce(&StartProgress) -> T) -> T {
    let progress = StartProgress::default();
    let shown = &progress;
    let t0 = Instant::now();
    let (done_tx, done_rx) = mpsc::channel::<()>();
    std::thread::scope(|scope| {
        let reporter = scope.spawn(move || {
            let mut printed = false;
            while let Err(mpsc::RecvTimeoutError::Timeout) = done_rx.recv_timeout(REPORT_EVERY) {
                eprintln!("{}", shown.line(t0.elapsed()));
                printed = true;
            }
            if printed {
                eprintln!("starting: engine ready after {:.0} s", t0.elapsed().as_secs_f64());
            }
        });
        let out = start(&progress);
        drop(done_tx);
        let _ = reporter.join();
        out
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_say_the_stage_and_how_far() {
        let p = StartProgress::default();
        p.record(StartStage::Placing { placed: 5_000_000, total: 20_000_000 });
        assert_eq!(
            p.line(Duration::from_secs(12)),
            "starting: placing the grains, 5000000 of 20000000 (25 %, 12 s)"
        );
        p.record(StartStage::Building { grains: 20_000_000 });
        assert!(
            p.line(Duration::from_secs(30)).contains("20000000 grains placed, building"),
            "{}",
            p.line(Duration::ZERO)
        );
    }

    #[test]
    fn a_start_returns_its_value() {
        assert_eq!(
            with_progress(|p| {
                p.record(StartStage::Building { grains: 1 });
                7
            }),
            7
        );
    }
}
