//! `[[timeline]]` entries as written → the expanded timeline: each step's fields checked and
//! converted to SI, `repeat` blocks unrolled (each repeated step keeps the path of the entry
//! that wrote it, `timeline[3].steps[1]`, so that its errors name the line), `at_s` tags and
//! `wait_until` conditions read. Timing (when a tag or a condition falls) is the schedule's.

use super::build::{finite, mm, non_negative, only, positive, required, Origin, R};
use super::raw::{ActionName, ConditionName, OnTimeoutName, PistonName, RawStep};
use super::types::{Condition, OnTimeout, PistonSel, StepAction, TimelineStep};
use crate::instrument::gravity::STANDARD_GRAVITY_MPS2;

/// Most steps the timeline may expand to (repeat blocks unrolled): a flight of 31 parabolas
/// takes a few hundred, and a count of 10⁹ is refused rather than allocated.
pub const MAX_EXPANDED_STEPS: usize = 100_000;

/// Deepest nesting of `repeat` blocks.
pub const MAX_REPEAT_DEPTH: usize = 4;

/// The timeline's steps, expanded.
pub(super) fn build_timeline(o: &Origin, raw: &[RawStep]) -> R<Vec<TimelineStep>> {
    let mut out = Vec::new();
    for (i, s) in raw.iter().enumerate() {
        build_into(o, &format!("timeline[{i}]"), s, "", 0, &mut out)?;
    }
    Ok(out)
}

/// Appends the expansion of step `s` (at field path `p`, inside `depth` repeat blocks whose
/// repetitions read `repetition`) to `out`.
fn build_into(
    o: &Origin,
    p: &str,
    s: &RawStep,
    repetition: &str,
    depth: usize,
    out: &mut Vec<TimelineStep>,
) -> R<()> {
    if s.action != ActionName::Repeat {
        if out.len() >= MAX_EXPANDED_STEPS {
            return Err(o.refused(
                p,
                format!(
                    "the timeline expands to more than {MAX_EXPANDED_STEPS} steps (repeat blocks unrolled)"
                ),
            ));
        }
        let action = build_action(o, p, s)?;
        let at_s = s.at_s.map(|v| non_negative(o, &format!("{p}.at_s"), v)).transpose()?;
        out.push(TimelineStep {
            label: s.label.clone(),
            action,
            at_s,
            path: p.to_string(),
            repetition: repetition.to_string(),
        });
        return Ok(());
    }
    only(o, p, "action = \"repeat\"", &["action", "label", "count", "steps"], &set_fields(s))?;
    if depth >= MAX_REPEAT_DEPTH {
        return Err(o.refused(p, format!("repeat blocks nest at most {MAX_REPEAT_DEPTH} deep")));
    }
    let count = required(o, &format!("{p}.count"), "action = \"repeat\"", s.count)?;
    if count < 1 {
        return Err(o.refused(&format!("{p}.count"), format!("must be ≥ 1 (got {count})")));
    }
    let inner = s.steps.as_deref().unwrap_or_default();
    if inner.is_empty() {
        return Err(o.malformed(
            &format!("{p}.steps"),
            "a repeat block needs at least one step: [[timeline.steps]] tables after it",
        ));
    }
    let total = (count as u128).saturating_mul(inner.len() as u128);
    if out.len() as u128 + total > MAX_EXPANDED_STEPS as u128 {
        return Err(o.refused(
            &format!("{p}.count"),
            format!(
                "{count} repetitions of {} steps expand the timeline beyond {MAX_EXPANDED_STEPS} steps",
                inner.len()
            ),
        ));
    }
    for k in 1..=count {
        let rep = match &s.label {
            Some(l) => format!("{repetition} [{l} {k}/{count}]"),
            None => format!("{repetition} [{k}/{count}]"),
        };
        for (j, step) in inner.iter().enumerate() {
            build_into(o, &format!("{p}.steps[{j}]"), step, &rep, depth + 1, out)?;
        }
    }
    Ok(())
}

/// Which of the optional fields `s` sets, for [`only`].
fn set_fields(s: &RawStep) -> Vec<(&'static str, bool)> {
    vec![
        ("piston", s.piston.is_some()),
        ("amplitude_mm", s.amplitude_mm.is_some()),
        ("frequency_hz", s.frequency_hz.is_some()),
        ("phase_deg", s.phase_deg.is_some()),
        ("ramp_s", s.ramp_s.is_some()),
        ("duration_s", s.duration_s.is_some()),
        ("at_s", s.at_s.is_some()),
        ("text", s.text.is_some()),
        ("condition", s.condition.is_some()),
        ("threshold_g", s.threshold_g.is_some()),
        ("hold_s", s.hold_s.is_some()),
        ("timeout_s", s.timeout_s.is_some()),
        ("on_timeout", s.on_timeout.is_some()),
        ("count", s.count.is_some()),
        ("steps", s.steps.is_some()),
    ]
}

/// The action of a step that is not a repeat block.
fn build_action(o: &Origin, p: &str, s: &RawStep) -> R<StepAction> {
    let set = set_fields(s);
    let piston = match s.piston.unwrap_or(PistonName::Both) {
        PistonName::Both => PistonSel::Both,
        PistonName::Bottom => PistonSel::Bottom,
        PistonName::Top => PistonSel::Top,
    };
    let ramp = |v: Option<f64>| non_negative(o, &format!("{p}.ramp_s"), v.unwrap_or(0.0));
    let takes = |what: &str, fields: &[&str]| {
        let all: Vec<&str> = ["action", "label", "at_s"].iter().chain(fields).copied().collect();
        only(o, p, what, &all, &set)
    };
    Ok(match s.action {
        ActionName::Drive => {
            takes("action = \"drive\"", &["piston", "amplitude_mm", "frequency_hz", "phase_deg", "ramp_s"])?;
            StepAction::Drive {
                piston,
                amplitude_m: s
                    .amplitude_mm
                    .map(|v| non_negative(o, &format!("{p}.amplitude_mm"), v).map(mm))
                    .transpose()?,
                frequency_hz: s
                    .frequency_hz
                    .map(|v| positive(o, &format!("{p}.frequency_hz"), v))
                    .transpose()?,
                phase_rad: s
                    .phase_deg
                    .map(|v| finite(o, &format!("{p}.phase_deg"), v).map(f64::to_radians))
                    .transpose()?,
                ramp_s: ramp(s.ramp_s)?,
            }
        }
        ActionName::Wait => {
            takes("action = \"wait\"", &["duration_s"])?;
            let d = required(o, &format!("{p}.duration_s"), "action = \"wait\"", s.duration_s)?;
            StepAction::Wait { duration_s: positive(o, &format!("{p}.duration_s"), d)? }
        }
        ActionName::StopDrive => {
            takes("action = \"stop_drive\"", &["piston", "ramp_s"])?;
            StepAction::StopDrive { piston, ramp_s: ramp(s.ramp_s)? }
        }
        ActionName::Prompt => {
            takes("action = \"prompt\"", &["text"])?;
            let text = s.text.clone().ok_or_else(|| {
                o.malformed(&format!("{p}.text"), "missing field (required by action = \"prompt\")")
            })?;
            if text.trim().is_empty() {
                return Err(o.refused(&format!("{p}.text"), "an operator prompt must say something"));
            }
            StepAction::Prompt { text }
        }
        ActionName::WaitUntil => wait_until(o, p, s, &set)?,
        ActionName::Repeat => unreachable_repeat(o, p)?,
    })
}

/// `repeat` is unrolled by [`build_into`] before any action is built.
fn unreachable_repeat(o: &Origin, p: &str) -> R<StepAction> {
    Err(o.refused(p, "internal: a repeat block reached the step builder"))
}

/// `action = "wait_until"`: the condition with its fields, the timeout and its rule.
fn wait_until(o: &Origin, p: &str, s: &RawStep, set: &[(&str, bool)]) -> R<StepAction> {
    let what = "action = \"wait_until\"";
    let f = |name: &str| format!("{p}.{name}");
    let condition = required(o, &f("condition"), what, s.condition)?;
    let condition = match condition {
        ConditionName::GravityBelow => {
            let what = "condition = \"gravity_below\"";
            only(
                o,
                p,
                what,
                &["action", "label", "at_s", "condition", "threshold_g", "hold_s", "timeout_s", "on_timeout"],
                set,
            )?;
            let threshold_g =
                positive(o, &f("threshold_g"), required(o, &f("threshold_g"), what, s.threshold_g)?)?;
            let hold_s = non_negative(o, &f("hold_s"), s.hold_s.unwrap_or(0.0))?;
            if hold_s > MAX_WAIT_S {
                return Err(o.refused(&f("hold_s"), format!("at most {MAX_WAIT_S} s (got {hold_s})")));
            }
            Condition::GravityBelow { threshold_mps2: threshold_g * STANDARD_GRAVITY_MPS2, hold_s }
        }
    };
    let timeout_s = positive(o, &f("timeout_s"), required(o, &f("timeout_s"), what, s.timeout_s)?)?;
    if timeout_s > MAX_WAIT_S {
        return Err(o.refused(
            &f("timeout_s"),
            format!(
                "at most {MAX_WAIT_S} s (got {timeout_s}): a condition is looked for on every millisecond"
            ),
        ));
    }
    let on_timeout = match s.on_timeout.unwrap_or(OnTimeoutName::Fail) {
        OnTimeoutName::Fail => OnTimeout::Fail,
        OnTimeoutName::Continue => OnTimeout::Continue,
    };
    Ok(StepAction::WaitUntil { condition, timeout_s, on_timeout })
}

/// Longest `timeout_s` and `hold_s` of a `wait_until` (s): one day.
pub const MAX_WAIT_S: f64 = 86_400.0;
