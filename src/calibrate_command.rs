//! `rigcal calibrate CONFIG [--out DIR]`: the calibration a TOML config defines, with progress
//! and a summary.

use super::handeye::{check_output_folder, input};
use super::InputError;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::Duration;

/// The command's arguments.
#[derive(Clone, Debug, clap::Args)]
pub struct Args {
    /// The config (see configs/ for annotated examples).
    pub config: PathBuf,
    /// Output folder (default: the config's `output.folder`, relative to the config).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args { config, out } = args;
    let loaded = rigcal::config::load_config(&config).map_err(|e| anyhow::Error::new(InputError(Box::new(e))))?;
    let folder = out.unwrap_or_else(|| loaded.output_folder());
    check_output_folder(&folder)?;
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.enable_steady_tick(Duration::from_millis(120));
    let run = rigcal::calibrate::config_run::run_config_with_loading(
        &loaded,
        &mut |sensor, p| {
            let total = p.total.map(|t| format!("/{t}")).unwrap_or_default();
            bar.set_message(format!("{sensor}: {} {}{total} frames", p.what, p.done));
        },
        &mut |pair, stage| bar.set_message(format!("{pair}: {}", stage.label())),
    );
    bar.finish_and_clear();
    let run = run.map_err(|e| {
        if e.is_input_error() {
            anyhow::Error::new(InputError(Box::new(e)))
        } else {
            anyhow::Error::new(e).context("calibration failed")
        }
    })?;
    let written = run
        .write(&loaded, &folder)
        .map_err(|e| input(format!("output folder {}: writing the results: {e}", folder.display())))?;
    for p in &run.pairs {
        print!("{}", rigcal::calibrate::config_run::summary(&p.reference, &p.target, &p.result));
        if let Some(t) = &p.truth {
            print!("{}", t.summary());
        }
    }
    for t in &run.targets {
        print!("{}", t.summary());
    }
    for c in run.comparisons() {
        print!("{}", c.text());
    }
    for w in &written {
        println!("wrote {}", w.display());
    }
    Ok(())
}
