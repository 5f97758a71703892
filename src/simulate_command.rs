//! `rigcal simulate CONFIG.toml --out DIR`, with a progress bar over the simulated time.

use super::InputError;
use indicatif::{ProgressBar, ProgressStyle};
use rigcal::simulate::{load_simulation_config, run_simulation, SimulateError};
use std::path::{Path, PathBuf};

/// The command's arguments.
#[derive(Clone, Debug, clap::Args)]
pub struct Args {
    /// The simulation config.
    pub config: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Override the config's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the config's duration (seconds).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// Runs the command; `seed` and `duration` override the config's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let out: &Path = &args.out;
    let mut cfg = load_simulation_config(&args.config).map_err(|e| anyhow::Error::new(InputError(Box::new(e))))?;
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if let Some(d) = args.duration {
        cfg.duration_s = d;
    }
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {msg} [{elapsed} / {duration}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let run = run_simulation(&cfg, out, &mut |p| {
        bar.set_position((1000.0 * p.done_s / p.total_s) as u64);
        bar.set_message(format!("{:.1} / {:.1} s simulated", p.done_s, p.total_s));
    });
    bar.finish_and_clear();
    let run = run.map_err(|e| match e {
        SimulateError::Config(c) => anyhow::Error::new(InputError(Box::new(c))),
        other => anyhow::Error::new(other).context("simulation failed"),
    })?;
    let t = &run.recording.truth;
    println!(
        "simulated {:.1} s, {:.1} m travelled (seed {}): {} topics",
        t.end_s - t.start_s,
        t.distance_m,
        t.seed,
        t.topics.len()
    );
    for topic in &t.topics {
        println!("  {:<32} {:>7} × {:<34} {}", topic.name, topic.count, topic.kind, topic.what);
    }
    let q = t.lidar_camera.q_xyzw;
    let p = t.lidar_camera.t_xyz_m;
    println!(
        "truth: T_lidar_camera q_xyzw [{:.6}, {:.6}, {:.6}, {:.6}] t_xyz_m [{:.4}, {:.4}, {:.4}], time offset {:.4} s",
        q[0], q[1], q[2], q[3], p[0], p[1], p[2], t.time_offset_s
    );
    for s in &t.camera_scale {
        println!(
            "  VO map {}: scale {:.5} camera units per metre, {:.2}–{:.2} s",
            s.map_index,
            s.scale,
            s.start_s - t.start_s,
            s.end_s - t.start_s
        );
    }
    let files: Vec<PathBuf> = run.files;
    for f in &files {
        println!("wrote {}", f.display());
    }
    Ok(())
}
