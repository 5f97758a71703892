//! `rigcal study`: the Monte-Carlo study of the trajectory calibration over a generator grid
//! (`rigcal::study`), printed as a Markdown table and written as `study.json` (everything,
//! every run) and `study.md` (the table) into the output folder, all-or-nothing (temporary
//! files renamed once both are written).

use super::handeye::{check_output_folder, input};
use super::InputError;
use rigcal::study::grid::Grid;
use rigcal::study::{run_study, StudyError, StudyMode, StudyReport, StudySettings};
use std::fmt::Write as _;
use std::path::PathBuf;

/// The command's arguments.
#[derive(Clone, Debug, clap::Args)]
pub struct Args {
    /// The grid file (TOML, one `[[cell]]` per generator setting; see configs/study.toml).
    pub config: PathBuf,
    /// Runs per cell and estimator.
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Estimators, comma-separated: two-stage, joint, sliding-window, baseline.
    #[arg(long, value_delimiter = ',', default_value = "two-stage,joint,sliding-window,baseline")]
    pub modes: Vec<StudyMode>,
    /// Study seed (each run's generator seed derives from it, the cell's seed and the run).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder (default: out/study/tuning or out/study/held-out).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run the held-out cells instead of the tuning cells.
    #[arg(long)]
    pub held_out: bool,
}

/// `YYYY-MM-DD` (UTC) of the system clock.
fn utc_date() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    // Days to civil date (H. Hinnant's algorithm).
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.filter(|x| x.is_finite()).map_or("n/a".into(), |x| format!("{x:.digits$}"))
}

/// The study's Markdown table (one row per cell and estimator) with its legend.
pub fn markdown(report: &StudyReport, command: &str, date: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "### Study, {} set ({} runs per cell, seed {})\n", report.set, report.runs, report.seed);
    let _ = writeln!(s, "`{command}` ({date} UTC)\n");
    s.push_str(
        "| cell | mode | runs | fail | RMS rot (°) | RMS trans (mm) | bias rot (°) / trans (mm) | mean NEES [95 %] | NEES ok | \
         eff. rot / trans | CRB rot (°) / trans (mm) | RMS δ (ms) | RMS scale (%) |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for c in &report.cells {
        let crb = match &c.bound {
            Some(b) if b.unobservable.is_empty() => format!("{:.4} / {:.2}", b.rotation_deg, b.translation_mm),
            Some(b) => format!("{:.4} / {:.2} ({} unobs.)", b.rotation_deg, b.translation_mm, b.unobservable.len()),
            None => "n/a".into(),
        };
        for m in &c.modes {
            let (rr, rt, bias) = match &m.stats {
                Some(st) => (
                    format!("{:.4}", st.rms_rotation_deg),
                    format!("{:.2}", st.rms_translation_mm),
                    format!("{:.4} / {:.2}", st.bias_rotation_deg, st.bias_translation_mm),
                ),
                None => ("n/a".into(), "n/a".into(), "n/a".into()),
            };
            let (nees, ok) = match &m.nees {
                Some(n) => (
                    format!(
                        "{:.2} [{:.2}, {:.2}]{}",
                        n.mean,
                        n.interval.0,
                        n.interval.1,
                        if n.mean_dof < 6.0 { format!(" dof {:.1}", n.mean_dof) } else { String::new() }
                    ),
                    if n.consistent { "yes" } else { "no" }.to_string(),
                ),
                None => ("n/a".into(), "n/a".into()),
            };
            let _ = writeln!(
                s,
                "| {}{} | {} | {} | {} | {} | {} | {} | {} | {} | {} / {} | {} | {} | {} |",
                c.cell.name,
                if c.cell.held_out { " (held out)" } else { "" },
                m.mode,
                m.runs,
                m.failures,
                rr,
                rt,
                bias,
                nees,
                ok,
                opt(m.efficiency_rotation, 2),
                opt(m.efficiency_translation, 2),
                crb,
                opt(m.rms_time_offset_ms, 2),
                opt(m.rms_scale_percent, 3),
            );
        }
    }
    let failures: Vec<String> = report
        .cells
        .iter()
        .flat_map(|c| {
            c.modes
                .iter()
                .filter_map(move |m| m.first_failure.as_ref().map(|f| format!("- {} / {}: {f}", c.cell.name, m.mode)))
        })
        .collect();
    if !failures.is_empty() {
        s.push_str("\nFirst failure per cell and mode:\n\n");
        s.push_str(&failures.join("\n"));
        s.push('\n');
    }
    s.push_str(
        "\nError `e = Log(X_true⁻¹ X_est)` (`[ω; v]`, camera frame); bias = norm of the mean error; NEES with the \
         pipeline's covariance, weak directions excluded (dof = 6 − weak), consistent (\"ok\") when the mean lies in \
         the 95 % interval `[χ²₀.₀₂₅(D), χ²₀.₉₇₅(D)]/N`; efficiency = RMS / √tr(CRB), the Cramér–Rao bound of the \
         generating model (LiDAR noise included; unobservable directions projected out of the errors).\n",
    );
    s
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<()> {
    let grid = Grid::load(&a.config).map_err(|e| anyhow::Error::new(InputError(Box::new(e))))?;
    if a.runs == 0 {
        return Err(input("--runs: expected at least 1 run".into()));
    }
    let mut modes = Vec::new();
    for m in &a.modes {
        if !modes.contains(m) {
            modes.push(*m);
        }
    }
    let set = if a.held_out { "held-out" } else { "tuning" };
    let folder = a.out.clone().unwrap_or_else(|| PathBuf::from("out/study").join(set));
    check_output_folder(&folder)?;
    let settings = StudySettings { runs: a.runs, modes, seed: a.seed, held_out: a.held_out };
    let report = run_study(&grid, &settings, &mut |i, n, cell| {
        eprintln!("cell {}/{n}: {} ({} runs)", i + 1, cell.name, settings.runs);
    })
    .map_err(|e| match e {
        StudyError::Interrupted => anyhow::Error::new(rigcal::interrupt::Interrupted),
        e @ StudyError::EmptySet(_) => input(format!("{}: {e}", a.config.display())),
    })?;
    let mut command = format!("rigcal study {} --runs {}", a.config.display(), a.runs);
    let _ = write!(command, " --modes {}", settings.modes.iter().map(|m| m.to_string()).collect::<Vec<_>>().join(","));
    let _ = write!(command, " --seed {}", a.seed);
    if a.held_out {
        command.push_str(" --held-out");
    }
    let date = utc_date();
    let md = markdown(&report, &command, &date);
    #[derive(serde::Serialize)]
    struct Json<'a> {
        command: &'a str,
        date_utc: &'a str,
        #[serde(flatten)]
        report: &'a StudyReport,
    }
    let json = serde_json::to_string_pretty(&Json { command: &command, date_utc: &date, report: &report })?;
    rigcal::interrupt::check()?;
    rigcal::calibration_output::write_files_atomically(
        &folder,
        &[("study.json".into(), json.into_bytes()), ("study.md".into(), md.clone().into_bytes())],
    )
    .map_err(|e| input(format!("output folder {}: writing the study: {e}", folder.display())))?;
    print!("{md}");
    println!("wrote {}/study.json and study.md", folder.display());
    Ok(())
}
