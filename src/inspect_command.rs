//! `rigcal inspect FILE [--json]`: what a recording or data file holds.

use super::InputError;
use std::path::PathBuf;

/// The command's arguments.
#[derive(Clone, Debug, clap::Args)]
pub struct Args {
    /// An .mcap / .db3 file, rosbag2 folder or ROS 1 .bag, a .pcd / .ply cloud, or a trajectory file.
    pub file: PathBuf,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let report = rigcal::inspect::inspect_path(&args.file).map_err(InputError::from)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    Ok(())
}
