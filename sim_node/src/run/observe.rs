//! The observations a protocol's checks read, collected by a sink of their own on the way to
//! the recording and the bus.

use anyhow::Result;

use crate::instrument::{Output, OutputSink};
use crate::protocol::Observation;

/// Forwards every output to `inner` and keeps each science sample as an [`Observation`].
pub struct Observing<'a> {
    /// Where the outputs go (the recording and the bus).
    pub inner: &'a mut dyn OutputSink,
    /// The observations so far, in time order.
    pub observations: &'a mut Vec<Observation>,
}

impl OutputSink for Observing<'_> {
    fn output(&mut self, out: Output) -> Result<()> {
        if let Output::Science(s) = &out {
            self.observations.push(Observation {
                t_s: s.t_s,
                regime: s.regime,
                ks_z_statistic: s.ks_z,
                ks_threshold: s.ks_threshold,
                cluster_z_m: s.cluster_z_m,
                granular_temperature_j: s.granular_temperature_j,
                compartment_counts: s.compartments,
            });
        }
        self.inner.output(out)
    }
}
