//! The end of a run: the checks' protocol events and the JSON run report.

use std::path::Path;

use msgs::spacegrains_msgs::ProtocolEvent;

use super::plan::RunPlan;
use super::stepping::RunOutcome;
use crate::bus::{Fanout, Pace};
use crate::protocol::CheckOutcome;
use crate::record::{ProtocolEventOut, RunReport};

/// Records one protocol event per check outcome, at simulated time `t_s`. Best effort: the
/// run is ending, and a failed write is already the recording's error.
pub fn check_events(sink: &mut Fanout, outcomes: &[CheckOutcome], t_s: f64) {
    for o in outcomes {
        // The recording reports its own write errors when it is finished.
        let _ = sink.protocol_event(&ProtocolEventOut {
            t_s,
            kind: if o.passed { ProtocolEvent::CHECK_PASSED } else { ProtocolEvent::CHECK_FAILED },
            step_index: 0,
            step_name: o.name.clone(),
            text: format!("measured {}; expected {}", o.measured, o.expected),
        });
    }
}

/// The run report of `outcome` (written beside the recording as JSON).
pub fn run_report(
    plan: &RunPlan,
    outcome: &RunOutcome,
    outcomes: &[CheckOutcome],
    sink: &Fanout,
    transports: std::collections::BTreeMap<String, serde_json::Value>,
    wall_s: f64,
    recording: &Path,
) -> RunReport {
    let passed = outcome.error.is_none()
        && outcome.refused.is_none()
        && !outcome.interrupted
        && outcomes.iter().all(|o| o.passed);
    let final_regime = outcome
        .observations
        .last()
        .and_then(|o| o.regime)
        .map_or("unknown".to_string(), |r| r.name().to_string());
    let paced = plan.on_bus || plan.pace == Pace::Realtime;
    let commands = sink.command_counts();
    RunReport {
        protocol: plan.protocol.name().to_string(),
        seed: plan.config.seed,
        fidelity: plan.fidelity_name().into(),
        engine: plan.engine.name().into(),
        simulated_s: outcome.simulated_s,
        wall_s,
        real_time_factor: outcome.simulated_s / wall_s.max(1e-9),
        grains: plan.config.grain_count(),
        steps: outcome.steps,
        final_regime,
        checks: outcomes.iter().map(|o| serde_json::to_value(o).unwrap_or_default()).collect(),
        passed,
        messages: sink.recording().counts.clone(),
        recording: recording.display().to_string(),
        error: outcome.error.clone(),
        refused_command: outcome.refused.as_ref().map(|r| r.to_string()),
        pacing: paced.then(|| {
            serde_json::json!({
                "pace": plan.pace.name(),
                "real_time_factor": outcome.pacing.real_time_factor,
                "final_lag_s": outcome.pacing.lag_s,
                "max_lag_s": outcome.pacing.max_lag_s,
                "commands_received": commands.received,
                "commands_rejected": commands.rejected,
                "commands_max_per_poll": commands.max_per_poll,
            })
        }),
        mission_epoch: (!plan.mission_epoch.is_unix()).then(|| plan.mission_epoch.to_string()),
        transports,
    }
}
