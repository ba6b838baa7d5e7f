//! The built profile: phase segments (or CSV samples) plus jitter, as a function of time.

use std::f64::consts::PI;

use nalgebra::Vector3;

use granular::AccelerationField;

use super::jitter::Jitter;
use super::{FlightPhase, PhaseSegment};

/// A built profile: the field as a deterministic function of simulated time.
#[derive(Clone, Debug)]
pub struct GravityTimeline {
    pub(super) source: Source,
    pub(super) jitter: Option<Jitter>,
    pub(super) nominal_end_s: Option<f64>,
}

#[derive(Clone, Debug)]
pub(super) enum Source {
    Segments(Vec<Level>),
    Samples(Samples),
}

#[derive(Clone, Copy, Debug)]
pub(super) struct Level {
    segment: PhaseSegment,
    shape: Shape,
    jitter: bool,
}

#[derive(Clone, Copy, Debug)]
pub(super) enum Shape {
    Constant(Vector3<f64>),
    /// `peak · sin(π (t − start) / (end − start))`.
    HalfSine(Vector3<f64>),
}

/// Samples in simulated time (record time − offset), strictly increasing, at least one.
#[derive(Clone, Debug)]
pub(super) struct Samples {
    pub(super) t_s: Vec<f64>,
    pub(super) field_mps2: Vec<Vector3<f64>>,
}

#[derive(Default)]
pub(super) struct SegmentBuilder {
    pub(super) levels: Vec<Level>,
    pub(super) t_s: f64,
}

impl SegmentBuilder {
    /// Appends a segment of `duration_s` (skipped when zero).
    pub(super) fn push(
        &mut self,
        phase: FlightPhase,
        parabola: u32,
        duration_s: f64,
        shape: Shape,
        jitter: bool,
    ) {
        if duration_s <= 0.0 {
            return;
        }
        let end_s = self.t_s + duration_s;
        self.levels.push(Level {
            segment: PhaseSegment { phase, parabola, start_s: self.t_s, end_s },
            shape,
            jitter,
        });
        self.t_s = end_s;
    }
}

impl GravityTimeline {
    pub(super) fn steady(phase: FlightPhase, a: Vector3<f64>, jitter: Option<Jitter>) -> Self {
        let segment = PhaseSegment { phase, parabola: 0, start_s: 0.0, end_s: f64::INFINITY };
        GravityTimeline {
            source: Source::Segments(vec![Level { segment, shape: Shape::Constant(a), jitter: true }]),
            jitter,
            nominal_end_s: None,
        }
    }

    /// Duration of the nominal profile (s): the end of the last pull-out, of the drop (with its
    /// rest after the stop), of the rocket's microgravity phase or of the CSV record; `None`
    /// for unbounded steady profiles (`None`, `Constant`, `Iss`).
    pub fn duration_s(&self) -> Option<f64> {
        self.nominal_end_s
    }

    /// The phase at simulated time `t_s` (times before 0 belong to the first phase).
    pub fn phase_at(&self, t_s: f64) -> FlightPhase {
        match &self.source {
            Source::Segments(levels) => self.level_at(levels, t_s).segment.phase,
            Source::Samples(s) => {
                let (first, last) = (s.t_s[0], s.t_s[s.t_s.len() - 1]);
                if t_s >= first && t_s <= last {
                    FlightPhase::Recorded
                } else {
                    FlightPhase::Held
                }
            }
        }
    }

    /// The phases in time order (for a CSV record: one `Recorded` segment over its span).
    pub fn segments(&self) -> Vec<PhaseSegment> {
        match &self.source {
            Source::Segments(levels) => levels.iter().map(|l| l.segment).collect(),
            Source::Samples(s) => vec![PhaseSegment {
                phase: FlightPhase::Recorded,
                parabola: 0,
                start_s: s.t_s[0],
                end_s: s.t_s[s.t_s.len() - 1],
            }],
        }
    }

    fn level_at<'a>(&self, levels: &'a [Level], t_s: f64) -> &'a Level {
        let k = levels.partition_point(|l| l.segment.start_s <= t_s).saturating_sub(1);
        &levels[k.min(levels.len() - 1)]
    }

    /// The field at `t_s` (m/s², cell frame).
    pub fn field_mps2(&self, t_s: f64) -> Vector3<f64> {
        match &self.source {
            Source::Segments(levels) => {
                let l = self.level_at(levels, t_s);
                let base = match l.shape {
                    Shape::Constant(a) => a,
                    Shape::HalfSine(peak) => {
                        let s = &l.segment;
                        let x = ((t_s - s.start_s) / (s.end_s - s.start_s)).clamp(0.0, 1.0);
                        peak * (PI * x).sin()
                    }
                };
                match (&self.jitter, l.jitter) {
                    (Some(j), true) => base + j.value_mps2(t_s),
                    _ => base,
                }
            }
            Source::Samples(s) => s.interpolate(t_s),
        }
    }
}

impl AccelerationField for GravityTimeline {
    fn acceleration_mps2(&self, t_s: f64) -> Vector3<f64> {
        self.field_mps2(t_s)
    }
}

impl Samples {
    fn interpolate(&self, t_s: f64) -> Vector3<f64> {
        let n = self.t_s.len();
        let k = self.t_s.partition_point(|&t| t <= t_s);
        if k == 0 {
            return self.field_mps2[0];
        }
        if k >= n {
            return self.field_mps2[n - 1];
        }
        let (t0, t1) = (self.t_s[k - 1], self.t_s[k]);
        let x = (t_s - t0) / (t1 - t0);
        self.field_mps2[k - 1] * (1.0 - x) + self.field_mps2[k] * x
    }
}
