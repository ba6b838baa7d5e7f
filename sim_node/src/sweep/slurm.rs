//! Export of a grid sweep as a Slurm job array: `sweep.sbatch` runs point
//! `$SLURM_ARRAY_TASK_ID` (`sim_node sweep point`), `merge.sbatch` collects the point files
//! (`sim_node sweep merge`), and `submit.sh` chains them with `--dependency=afterok`.
//! A bisection is sequential and is not exported.

use std::path::Path;

use super::grid::{write_spec, SweepSpec};
use crate::study::{write_atomic, StudyError};

/// What the export wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmExport {
    /// Number of array tasks (points).
    pub array_len: usize,
    /// Per-task time limit written (s).
    pub time_limit_s: u64,
}

fn hms(s: u64) -> String {
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Writes `sweep.toml`, `sweep.sbatch`, `merge.sbatch` and `submit.sh` into `dir`; the
/// scripts call `sim_node` at `exe` (overridable with `$SIM_NODE` at submission).
pub fn export(dir: &Path, spec: &SweepSpec, exe: &Path) -> Result<SlurmExport, StudyError> {
    if spec.bisect.is_some() {
        return Err(StudyError::invalid(
            "bisect",
            &spec.name,
            "a bisection runs one point after the other and cannot be a job array; export a [grid] instead",
        ));
    }
    let points = spec.points()?;
    let mut worst_core_s: f64 = 0.0;
    for p in &points {
        worst_core_s = worst_core_s.max(p.setup.estimated_core_s()?);
    }
    // Twice the estimate for slower nodes, at least ten minutes.
    let time_limit_s = ((2.0 * worst_core_s).ceil() as u64).max(600);
    std::fs::create_dir_all(dir.join("logs")).map_err(|e| StudyError::io(dir, e))?;
    write_spec(dir, spec)?;
    let abs = std::fs::canonicalize(dir).map_err(|e| StudyError::io(dir, e))?;
    let d = abs.display().to_string();
    let exe_q = quote(&exe.display().to_string());
    let array = format!(
        "#!/bin/bash\n\
         #SBATCH --job-name=sg-{name}\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --time={time}\n\
         #SBATCH --output={d}/logs/%A_%a.out\n\
         # One point of sweep '{name}' per array task ({n} points). Results: {d}/points/<key>.json;\n\
         # a task whose point file exists returns at once, so resubmitting resumes.\n\
         set -euo pipefail\n\
         SIM_NODE=\"${{SIM_NODE:-{exe_q}}}\"\n\
         exec \"$SIM_NODE\" sweep point {spec} --index \"$SLURM_ARRAY_TASK_ID\" --out {dq}\n",
        name = spec.name,
        last = points.len().saturating_sub(1),
        time = hms(time_limit_s),
        n = points.len(),
        spec = quote(&format!("{d}/sweep.toml")),
        dq = quote(&d),
    );
    let merge = format!(
        "#!/bin/bash\n\
         #SBATCH --job-name=sg-{name}-merge\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --time=00:10:00\n\
         #SBATCH --output={d}/logs/merge_%j.out\n\
         # Collects {d}/points/*.json into results.csv and results.json.\n\
         set -euo pipefail\n\
         SIM_NODE=\"${{SIM_NODE:-{exe_q}}}\"\n\
         exec \"$SIM_NODE\" sweep merge {dq}\n",
        name = spec.name,
        dq = quote(&d),
    );
    let submit = format!(
        "#!/bin/bash\n\
         # Submits the array, then the merge once every task has succeeded.\n\
         set -euo pipefail\n\
         cd {dq}\n\
         jid=$(sbatch --parsable sweep.sbatch)\n\
         sbatch --dependency=afterok:\"${{jid%%;*}}\" merge.sbatch\n",
        dq = quote(&d),
    );
    write_atomic(&dir.join("sweep.sbatch"), array.as_bytes())?;
    write_atomic(&dir.join("merge.sbatch"), merge.as_bytes())?;
    write_atomic(&dir.join("submit.sh"), submit.as_bytes())?;
    Ok(SlurmExport { array_len: points.len(), time_limit_s })
}
