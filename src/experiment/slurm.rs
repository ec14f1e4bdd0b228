//! The Slurm side of [`emit_jobs`]: the array of trainings (`jobs.slurm`), the report as
//! a job that waits for the whole array (`report.slurm`), and the script that submits
//! both (`submit.sh`); the resources they ask for ([`SlurmOptions`]).

use super::jobs::{resumable_command, sq, THREADS_VAR};
use super::*;
use crate::error::{Error, Result};
use crate::run_dir;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Seconds before the time limit at which Slurm sends SIGTERM to the batch shell
/// (`--signal=B:TERM@120`): time to write a checkpoint before the limit's own kill.
pub const SIGNAL_LEAD_S: u64 = 120;
/// The array script after its `case` of runs: skip a done run, resume one with a
/// checkpoint, set aside one without, then train with SIGTERM handed on and requeue a
/// training the signal stopped.
const ARRAY_TAIL: &str = r#"  *) echo "no run for array index $SLURM_ARRAY_TASK_ID" >&2; exit 2 ;;
esac
echo "task $SLURM_ARRAY_TASK_ID, attempt $(( ${SLURM_RESTART_COUNT:-0} + 1 )), on $(hostname) at $(date -u +%FT%TZ)"
if [ -f "$DIR/{done}" ]; then echo "$DIR is done"; exit 0; fi
if [ -f "$DIR/{marker}" ]; then
  ARGS=("${RESUME[@]}")
else
  # Died before its first checkpoint: keep it aside, start over.
  if [ -e "$DIR" ]; then
    # A training still writing to it (its first checkpoint to come) holds its lock.
    if [ -f "$DIR/{lock}" ] && command -v flock >/dev/null && ! flock -n "$DIR/{lock}" true; then
      echo "$DIR: a training is writing to it (it holds {lock}); not started again" >&2; exit 1
    fi
    mkdir -p "$STALE"; mv "$DIR" "$STALE/$(basename "$DIR")-$(date +%s)"
  fi
  ARGS=("${FRESH[@]}")
fi
# --signal=B:TERM reaches this shell alone: hand it on to the training, which writes
# its checkpoint and exits {term}. `wait` returns early when the trap runs, so it is
# called again for the training's own exit code.
TERMINATED=0
"$BRICKGRASP" "${ARGS[@]}" &
TRAIN_PID=$!
trap 'TERMINATED=1; kill -TERM "$TRAIN_PID" 2>/dev/null || true' TERM
CODE=0
wait "$TRAIN_PID" || CODE=$?
if [ "$TERMINATED" = 1 ]; then CODE=0; wait "$TRAIN_PID" || CODE=$?; fi
if [ "$CODE" = {term} ] && [ -n "${SLURM_JOB_ID:-}" ]; then
  # Stopped with a checkpoint. Only the time limit's signal finds the task still running:
  # back into the queue, to resume. A scancel (or a requeue or preemption, which put the
  # task back in the queue themselves) has already ended it, and is left as it is.
  TASK="${SLURM_ARRAY_JOB_ID:-$SLURM_JOB_ID}_$SLURM_ARRAY_TASK_ID"
  STATE="$(squeue -h -j "$TASK" -o %T 2>/dev/null | head -n 1 || true)"
  if [ "$STATE" = RUNNING ]; then
    echo "stopped with a checkpoint; requeueing $TASK" >&2
    scontrol requeue "$TASK" || echo "requeue refused; submit jobs.slurm again to resume" >&2
  else
    echo "stopped with a checkpoint; not requeued (the task is ${STATE:-not found}: cancelled, or requeued already); submit jobs.slurm again to resume" >&2
  fi
fi
exit "$CODE"
"#;

/// The report job's time limit, at most (it reads the run folders and draws figures).
const REPORT_TIME_S: u64 = 30 * 60;
/// Exit code of a training stopped by SIGTERM with its checkpoint written (128 + 15).
pub const EXIT_SIGTERM: i32 = 143;

/// What the Slurm jobs ask for; `None` leaves the cluster's default. The flags of
/// `experiment --emit-jobs slurm`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct SlurmOptions {
    /// Slurm: time limit of each training (MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM or
    /// D-HH:MM:SS). A training still running 120 s before it checkpoints and is requeued.
    #[arg(long)]
    pub time: Option<String>,
    /// Slurm: memory of each training (4G, 4096M, 500K, or a bare number of MB).
    #[arg(long)]
    pub mem: Option<String>,
    /// Slurm: partition (or comma-separated partitions) to run in.
    #[arg(long)]
    pub partition: Option<String>,
    /// Slurm: account to charge.
    #[arg(long)]
    pub account: Option<String>,
    /// Slurm: trainings of the array running at once (`--array=0-N%MAX`).
    #[arg(long)]
    pub max_running: Option<usize>,
}

fn refuse<T>(name: &'static str, reason: String) -> Result<T> {
    Err(Error::InvalidArgument { name, reason })
}

/// Seconds of a Slurm time limit: `MM`, `MM:SS`, `HH:MM:SS`, `D-HH`, `D-HH:MM` or
/// `D-HH:MM:SS`. The leading field may be any size (`90` minutes, `100:00:00`), the
/// others are within their unit (`MM:SS` seconds under 60, `D-HH` hours under 24).
pub fn parse_time(s: &str) -> Result<u64> {
    let bad = || -> Result<u64> {
        refuse(
            "--time",
            format!("{s:?} is not a Slurm time (MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM, D-HH:MM:SS)"),
        )
    };
    let num = |t: &str| -> Option<u64> {
        (!t.is_empty() && t.len() <= 9 && t.bytes().all(|b| b.is_ascii_digit()))
            .then(|| t.parse().ok())
            .flatten()
    };
    let (days, rest) = match s.split_once('-') {
        Some((d, rest)) => match num(d) {
            Some(d) => (Some(d), rest),
            None => return bad(),
        },
        None => (None, s),
    };
    let Some(fields) = rest.split(':').map(num).collect::<Option<Vec<u64>>>() else {
        return bad();
    };
    // Seconds per field, first to last, and the limit of each field after the first.
    let (units, limits): (&[u64], &[u64]) = match (days.is_some(), fields.len()) {
        (false, 1) => (&[60], &[]),
        (false, 2) => (&[60, 1], &[60]),
        (false, 3) => (&[3600, 60, 1], &[60, 60]),
        (true, 1) => (&[3600], &[]),
        (true, 2) => (&[3600, 60], &[60]),
        (true, 3) => (&[3600, 60, 1], &[60, 60]),
        _ => return bad(),
    };
    if fields.iter().skip(1).zip(limits).any(|(v, lim)| v >= lim) {
        return bad();
    }
    if days.is_some() && fields[0] >= 24 {
        return bad();
    }
    let secs =
        days.unwrap_or(0) * 86_400 + fields.iter().zip(units).map(|(v, u)| v * u).sum::<u64>();
    if secs <= SIGNAL_LEAD_S {
        return refuse(
            "--time",
            format!(
                "`{s}` is {secs} s: a training is told to checkpoint {SIGNAL_LEAD_S} s before its limit, so give more"
            ),
        );
    }
    Ok(secs)
}

/// Check a Slurm memory request: a number with an optional unit K, M, G or T (a bare
/// number is MB; 0 asks for all of a node's memory).
pub fn check_mem(s: &str) -> Result<()> {
    let digits = s.trim_end_matches(|c: char| "KMGTkmgt".contains(c));
    let ok = s.len() - digits.len() <= 1
        && !digits.is_empty()
        && digits.len() <= 12
        && digits.bytes().all(|b| b.is_ascii_digit());
    if ok {
        Ok(())
    } else {
        refuse(
            "--mem",
            format!("{s:?} is not a Slurm memory size (e.g. 4G, 4096M, 500K, or a number of MB)"),
        )
    }
}

/// A partition or account name: it goes into an `#SBATCH` line, so one plain word
/// (letters, digits, `_ - .`; commas between partitions).
fn check_name(name: &'static str, s: &str) -> Result<()> {
    let ok = !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_-.,".contains(&b));
    if ok {
        Ok(())
    } else {
        refuse(
            name,
            format!("{s:?} is not a Slurm name (letters, digits, _ - . and commas)"),
        )
    }
}

impl SlurmOptions {
    /// Whether any option is given (they mean something only to `--emit-jobs slurm`).
    pub fn any(&self) -> bool {
        *self != SlurmOptions::default()
    }

    /// Refuse a malformed option, naming its flag.
    pub fn validate(&self) -> Result<()> {
        if let Some(t) = &self.time {
            parse_time(t)?;
        }
        if let Some(m) = &self.mem {
            check_mem(m)?;
        }
        if let Some(p) = &self.partition {
            check_name("--partition", p)?;
        }
        if let Some(a) = &self.account {
            check_name("--account", a)?;
        }
        if self.max_running == Some(0) {
            return refuse("--max-running", "0: must be at least 1".into());
        }
        Ok(())
    }

    /// The `#SBATCH` lines of the partition, account and memory, shared by both jobs.
    fn placement_lines(&self) -> String {
        let mut s = String::new();
        for (flag, v) in [
            ("partition", &self.partition),
            ("account", &self.account),
            ("mem", &self.mem),
        ] {
            if let Some(v) = v {
                s.push_str(&format!("#SBATCH --{flag}={v}\n"));
            }
        }
        s
    }
}

/// What [`write_slurm`] writes: the array script, the report job and the submit script.
pub(super) struct SlurmFiles {
    pub array: PathBuf,
    pub report: PathBuf,
    pub submit: PathBuf,
}

/// Write `jobs.slurm`, `report.slurm` and `submit.sh` for `specs` into the experiment
/// folder `out` (absolute), training with `program`; returns their paths and how to
/// submit.
pub(super) fn write_slurm(
    specs: &[RunSpec],
    out: &Path,
    program: &str,
    threads: usize,
    opts: &SlurmOptions,
) -> Result<(SlurmFiles, String)> {
    opts.validate()?;
    let files = SlurmFiles {
        array: out.join("jobs.slurm"),
        report: out.join("report.slurm"),
        submit: out.join("submit.sh"),
    };
    let texts = [
        (
            &files.array,
            array_script(specs, out, program, threads, opts),
        ),
        (&files.report, report_script(out, program, opts)),
        (&files.submit, submit_script(&files)),
    ];
    for (path, text) in texts {
        crate::fsutil::write_atomic(path, text.as_bytes())?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755));
        }
    }
    let how = format!(
        "submit:   {}\n(sbatch {}, then sbatch --dependency=afterany:<its job id> {}: the report starts once every training has ended)",
        sq(&files.submit.display().to_string()),
        sq(&files.array.display().to_string()),
        sq(&files.report.display().to_string())
    );
    Ok((files, how))
}

/// The array's `#SBATCH` header.
fn array_header(n: usize, out: &Path, threads: usize, opts: &SlurmOptions) -> String {
    let throttle = opts.max_running.map_or(String::new(), |m| format!("%{m}"));
    let mut s = format!(
        "#!/bin/bash\n#SBATCH --job-name=brickgrasp-experiment\n#SBATCH --array=0-{}{throttle}\n#SBATCH --cpus-per-task={threads}\n",
        n - 1
    );
    if let Some(t) = &opts.time {
        s.push_str(&format!("#SBATCH --time={t}\n"));
    }
    s.push_str(&opts.placement_lines());
    s.push_str(&format!(
        "#SBATCH --output={}/logs/slurm-%A_%a.log\n\
         # SIGTERM to this shell {SIGNAL_LEAD_S} s before the time limit; requeue after it or a\n\
         # preemption; the requeued task appends to the first attempt's log.\n\
         #SBATCH --signal=B:TERM@{SIGNAL_LEAD_S}\n#SBATCH --requeue\n#SBATCH --open-mode=append\n",
        out.display()
    ));
    s
}

/// The Slurm array script of `specs` (one array task each, `threads` CPUs per task) in
/// the experiment folder `out`, training with `program`.
fn array_script(
    specs: &[RunSpec],
    out: &Path,
    program: &str,
    threads: usize,
    opts: &SlurmOptions,
) -> String {
    let (n, t) = (specs.len(), threads);
    let outq = sq(&out.display().to_string());
    let mut s = array_header(n, out, t, opts);
    s.push_str(&format!(
        "# {n} trainings of the experiment in {}: one array task per (algorithm, seed).\n\
         # A task does nothing for a finished run (done.json) and resumes an unfinished\n\
         # one, so the array can be resubmitted after a time limit or preemption.\n\
         set -euo pipefail\n\
         STALE={outq}/stale\n\
         BRICKGRASP=\"${{BRICKGRASP:-{}}}\"\n\
         THREADS=\"${{SLURM_CPUS_PER_TASK:-{t}}}\"\n\
         case \"${{SLURM_ARRAY_TASK_ID:?submit with sbatch}}\" in\n",
        out.display(),
        program
    ));
    for (i, spec) in specs.iter().enumerate() {
        let (fresh, resume) = resumable_command("$BRICKGRASP", spec, THREADS_VAR);
        s.push_str(&format!(
            "  {i}) DIR={}\n     FRESH=({})\n     RESUME=({}) ;;\n",
            sq(&spec.dir.display().to_string()),
            fresh[1..].join(" "),
            resume[1..].join(" ")
        ));
    }
    s.push_str(
        &ARRAY_TAIL
            .replace("{done}", run_dir::DONE)
            .replace("{lock}", run_dir::LOCK)
            .replace("{term}", &EXIT_SIGTERM.to_string())
            .replace(
                "{marker}",
                &format!("{}/{}", run_dir::CHECKPOINT_DIR, run_dir::CHECKPOINT_META),
            ),
    );
    s
}

/// The report job: `experiment --aggregate-only`, which also closes the manifest.
fn report_script(out: &Path, program: &str, opts: &SlurmOptions) -> String {
    let mut s = String::from(
        "#!/bin/bash\n#SBATCH --job-name=brickgrasp-report\n#SBATCH --cpus-per-task=1\n",
    );
    // Its own limit: short, within the trainings' own where that is shorter.
    let limit = opts
        .time
        .as_deref()
        .and_then(|t| parse_time(t).ok())
        .map_or(REPORT_TIME_S, |t| t.min(REPORT_TIME_S));
    s.push_str(&format!("#SBATCH --time={}\n", limit.div_ceil(60)));
    s.push_str(&opts.placement_lines());
    s.push_str(&format!(
        "#SBATCH --output={}/logs/slurm-report-%j.log\n#SBATCH --open-mode=append\n\
         # Submitted by submit.sh with --dependency=afterany:<the array's job id>: it runs once\n\
         # every training has ended (done, failed or out of time alike), builds report/ from\n\
         # the run folders and records each run's status and the finish time in manifest.json.\n\
         set -euo pipefail\n\
         BRICKGRASP=\"${{BRICKGRASP:-{}}}\"\n\
         exec \"$BRICKGRASP\" experiment --aggregate-only --out {}\n",
        out.display(),
        program,
        sq(&out.display().to_string())
    ));
    s
}

/// `submit.sh`: the array, then the report job depending on the whole array.
fn submit_script(files: &SlurmFiles) -> String {
    format!(
        "#!/bin/bash\n\
         # Submit the experiment: the array of trainings, then the report as a job that starts\n\
         # once every task of the array has ended (afterany). Flags given to this script (e.g.\n\
         # --qos=long) go to both sbatch calls.\n\
         set -euo pipefail\n\
         ARRAY_ID=$(sbatch --parsable \"$@\" {array})\n\
         ARRAY_ID=${{ARRAY_ID%%;*}}  # --parsable prints <id> or <id>;<cluster>\n\
         REPORT_ID=$(sbatch --parsable \"$@\" --dependency=afterany:\"$ARRAY_ID\" {report})\n\
         REPORT_ID=${{REPORT_ID%%;*}}\n\
         echo \"trainings: array job $ARRAY_ID; report: job $REPORT_ID (after the whole array)\"\n\
         echo \"follow: squeue -j $ARRAY_ID,$REPORT_ID\"\n",
        array = sq(&files.array.display().to_string()),
        report = sq(&files.report.display().to_string()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slurm_times_parse_in_every_form_slurm_takes() {
        for (t, secs) in [
            ("30", 1800),
            ("90", 5400),
            ("30:30", 1830),
            ("02:00:00", 7200),
            ("100:00:00", 360_000),
            ("1-00", 86_400),
            ("1-12", 129_600),
            ("2-03:04", 183_840),
            ("0-01:00:05", 3605),
        ] {
            assert_eq!(parse_time(t).expect(t), secs, "{t}");
        }
        for bad in [
            "", "1h", "1:2:3:4", "-5", "1-", "1-24", "10:60", "1:00:60", "a-01", "1.5", "2", "0",
        ] {
            let err = parse_time(bad).expect_err(bad).to_string();
            assert!(err.contains("--time"), "{bad}: {err}");
        }
    }

    #[test]
    fn slurm_memory_sizes_are_checked() {
        for ok in ["4G", "4096M", "500K", "2048", "1T", "16g", "0"] {
            check_mem(ok).expect(ok);
        }
        for bad in ["", "G", "4GB", "4.5G", "-1", "4 G", "lots"] {
            let err = check_mem(bad).expect_err(bad).to_string();
            assert!(err.contains("--mem"), "{bad}: {err}");
        }
    }

    #[test]
    fn options_name_their_flag_when_refused() {
        let cases = [
            (
                SlurmOptions {
                    max_running: Some(0),
                    ..Default::default()
                },
                "--max-running",
            ),
            (
                SlurmOptions {
                    partition: Some("gpu\n#SBATCH --x".into()),
                    ..Default::default()
                },
                "--partition",
            ),
            (
                SlurmOptions {
                    account: Some("my acct".into()),
                    ..Default::default()
                },
                "--account",
            ),
        ];
        for (opts, flag) in cases {
            let err = opts.validate().expect_err(flag).to_string();
            assert!(err.contains(flag) && !err.contains('\n'), "{err}");
        }
        assert!(!SlurmOptions::default().any());
        SlurmOptions {
            time: Some("1-00".into()),
            mem: Some("8G".into()),
            partition: Some("cpu,long".into()),
            account: Some("proj_1".into()),
            max_running: Some(4),
        }
        .validate()
        .expect("valid");
    }
}
