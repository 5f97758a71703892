//! `rigcal overlay --kitti DIR --frame N [--perturb-deg D] [--perturb-m M] --out DIR`: the
//! projection overlay (`overlay.png`), the coloured point cloud (`colored_cloud.ply`) and the
//! edge-alignment score of one KITTI object frame, optionally with a deliberately perturbed
//! extrinsic to see what a miscalibration looks like.
//!
//! `rigcal overlay --config C.toml --frame N [--extrinsic calibrated|truth] [--calibration
//! FILE] [--perturb-deg D] [--perturb-m M] [--out DIR]`: the same on image `N` of a rigcal
//! recording (the first `[[calibrate]]` pair; the bag its sensors read holds the images, the
//! camera info and the scans: [`rigcal::visualize::recording`]), with the calibrated extrinsic
//! (`calibration.json` of the config's output folder, or `--calibration`) or the pair's truth.

use super::InputError;
use anyhow::Context;
use rigcal::output::StagedFiles;
use rigcal::visualize::{
    colored_cloud, edge_alignment_score, encode_png, lidar_edge_points, render_overlay, ColoredCloudOptions,
    EdgeOptions, ImageEdgeMap, OverlayOptions,
};
use rigcal_engine::lie::SE3;
use rigcal_io::kitti_object::read_frame;
use rigcal_io::pointcloud::{write_ply_with, PlyEncoding};
use rigcal_sim::rig::pose_se3;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The command's arguments.
#[derive(Clone, Debug, clap::Args)]
pub struct Args {
    /// KITTI object folder (velodyne/, calib/, image_2/).
    #[arg(long, conflicts_with = "config", required_unless_present = "config")]
    pub kitti: Option<PathBuf>,
    /// A rigcal calibration config (its first pair; the sensors' bag has the images and
    /// scans).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Frame number: KITTI NNNNNN, or the image index in the recording.
    #[arg(long)]
    pub frame: usize,
    /// With --config: `calibrated` (calibration.json from --calibration or the config's
    /// output folder) or `truth` (the pair's truth file).
    #[arg(long, default_value = "calibrated", hide_possible_values = true)]
    pub extrinsic: Extrinsic,
    /// With --config --extrinsic calibrated: the calibration.json to use.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Rotation perturbation, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub perturb_deg: f64,
    /// Translation perturbation, metres.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub perturb_m: f64,
    /// Output folder (required with --kitti; with --config the default is the config's
    /// output folder + /overlay).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `--extrinsic`: which `T_lidar_camera` a recording's frame is drawn with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Extrinsic {
    /// The calibration (`calibration.json` of `--calibration` or the config's output folder).
    Calibrated,
    /// The pair's truth file.
    Truth,
}

/// `T_lidar_camera · Exp([ω; v])` with `ω`, `v` along `(1, 1, 1)/√3` of lengths `deg`
/// (converted to radians) and `m`.
pub fn perturb(t_lidar_camera: &SE3, deg: f64, m: f64) -> SE3 {
    rigcal::visualize::recording::perturb(t_lidar_camera, deg, m)
}

fn input_error(e: impl std::error::Error + Send + Sync + 'static) -> anyhow::Error {
    anyhow::Error::new(InputError(Box::new(e)))
}

fn invalid(message: String) -> anyhow::Error {
    input_error(std::io::Error::new(std::io::ErrorKind::InvalidInput, message))
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    for (name, value) in [("--perturb-deg", args.perturb_deg), ("--perturb-m", args.perturb_m)] {
        if !value.is_finite() {
            return Err(invalid(format!("{name} must be a finite number, got {value}")));
        }
    }
    match (&args.kitti, &args.config) {
        (Some(kitti), None) => {
            let out = args.out.clone().ok_or_else(|| invalid("--out DIR is required with --kitti".into()))?;
            run_kitti(kitti, &out, &args)
        }
        (None, Some(config)) => run_recording(config, &args),
        _ => Err(invalid("give one of --kitti DIR or --config C.toml".into())),
    }
}

/// The extrinsic and time offset of a `calibration.json` for `parent → child`.
fn read_calibration(path: &Path, parent: &str, child: &str) -> anyhow::Result<(SE3, f64)> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        invalid(format!(
            "{}: {e} (run `rigcal calibrate` first, give --calibration FILE, or use --extrinsic truth)",
            path.display()
        ))
    })?;
    let out: rigcal::calibration_output::CalibrationOutput = serde_json::from_str(&text)
        .map_err(|e| invalid(format!("{}: {e} (expected rigcal's calibration.json)", path.display())))?;
    let e = out
        .extrinsics
        .iter()
        .find(|e| e.parent_frame == parent && e.child_frame == child)
        .ok_or_else(|| invalid(format!("{}: no extrinsic {parent} → {child}", path.display())))?;
    let x =
        e.transform.to_se3().ok_or_else(|| invalid(format!("{}: the transform is not a rotation", path.display())))?;
    Ok((x, e.time_offset_s.unwrap_or(0.0)))
}

/// `--config`: image `frame` of the recording of the config's first pair.
fn run_recording(config: &Path, args: &Args) -> anyhow::Result<()> {
    use rigcal::visualize::recording::read_validation_frame;
    let loaded = rigcal::config::load_config(config).map_err(input_error)?;
    let cfg = &loaded.config;
    let pair = cfg.calibrate.first().ok_or_else(|| invalid(format!("{}: no [[calibrate]] pair", config.display())))?;
    let sensor =
        |name: &str| cfg.sensor(name).ok_or_else(|| invalid(format!("{}: no sensor `{name}`", config.display())));
    let reference = sensor(&pair.reference)?;
    let data = reference.load(&loaded.base_dir).map_err(input_error)?;
    let lidar = data
        .trajectory
        .ok_or_else(|| invalid(format!("sensor `{}` has no trajectory to move the scan with", pair.reference)))?;
    let (x, delta, what) = match args.extrinsic {
        Extrinsic::Truth => {
            let file = pair
                .truth
                .as_ref()
                .ok_or_else(|| invalid(format!("{}: the pair has no `truth` file", config.display())))?;
            let path = loaded.resolve(file);
            let t = rigcal::calibrate::truth_check::load_truth(&path).map_err(input_error)?;
            let x = pose_se3(&t.lidar_camera, "T_lidar_camera").map_err(|e| invalid(e.to_string()))?;
            (x, t.time_offset_s, format!("the truth ({})", path.display()))
        }
        Extrinsic::Calibrated => {
            let path = args.calibration.clone().unwrap_or_else(|| loaded.output_folder().join("calibration.json"));
            let (x, d) = read_calibration(&path, &pair.reference, &pair.target)?;
            (x, d, format!("the calibration ({})", path.display()))
        }
    };
    let mut bags = Vec::new();
    for name in [&pair.target, &pair.reference] {
        let value = serde_json::to_value(sensor(name)?).unwrap_or_default();
        if let Some(b) = value.pointer("/trajectory/bag").and_then(|b| b.as_str()) {
            bags.push(loaded.resolve(Path::new(b)));
        }
    }
    let bag = bags
        .first()
        .ok_or_else(|| invalid(format!("{}: the pair's sensors are not read from a bag", config.display())))?;
    let frame = read_validation_frame(bag, &lidar, delta, Some(args.frame)).map_err(input_error)?;
    let used = perturb(&x, args.perturb_deg, args.perturb_m);
    let perturbed = args.perturb_deg != 0.0 || args.perturb_m != 0.0;
    let v = frame.validate(&used).context("rendering the validation frame")?;
    let out = args.out.clone().unwrap_or_else(|| loaded.output_folder().join("overlay"));
    let mut staged = StagedFiles::new(&out).with_context(|| format!("creating {}", out.display()))?;
    staged.write("overlay.png", &v.overlay_png).with_context(|| format!("writing overlay.png in {}", out.display()))?;
    staged
        .write("colored_cloud.ply", &v.cloud_ply)
        .with_context(|| format!("writing colored_cloud.ply in {}", out.display()))?;
    let written = staged.commit().map_err(|(path, e)| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    println!(
        "{}: image {} of {} (camera clock {:.3} s), scan at {:.3} s (LiDAR clock){}, image {} x {}",
        bag.display(),
        frame.index,
        frame.images,
        frame.image_stamp,
        frame.scan_stamp,
        if frame.deskewed { ", deskewed" } else { "" },
        frame.image.width(),
        frame.image.height()
    );
    let t = used.translation;
    let q = used.rotation.quaternion();
    println!(
        "T_{}_{} from {what}{}: q_xyzw [{:.6}, {:.6}, {:.6}, {:.6}] t_xyz_m [{:.4}, {:.4}, {:.4}], time offset {:.4} s",
        pair.reference,
        pair.target,
        if perturbed {
            format!(" perturbed by {} deg, {} m about / along camera (1,1,1)", args.perturb_deg, args.perturb_m)
        } else {
            String::new()
        },
        q.i,
        q.j,
        q.k,
        q.w,
        t.x,
        t.y,
        t.z,
        delta
    );
    println!("overlay: {} points in the image, {} visible after the z-buffer", v.overlay_points.0, v.overlay_points.1);
    println!("coloured cloud: {} points", v.cloud_points);
    println!(
        "edge alignment: {:.5} ({} of {} LiDAR edge points visible)",
        v.edge.score, v.edge.used_points, v.edge.edge_points
    );
    if perturbed {
        println!("edge alignment unperturbed: {:.5}", frame.edge_score(&x).context("scoring")?.score);
    }
    for f in written {
        println!("wrote {}", f.display());
    }
    Ok(())
}

/// `--kitti`: one KITTI object frame.
fn run_kitti(kitti: &Path, out: &Path, args: &Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let frame = read_frame(kitti, args.frame).map_err(input_error)?;
    let read_s = started.elapsed().as_secs_f64();
    let truth = frame.t_lidar_camera;
    let perturbed = args.perturb_deg != 0.0 || args.perturb_m != 0.0;
    let used = perturb(&truth, args.perturb_deg, args.perturb_m);
    let points = &frame.cloud.points;

    let overlay = render_overlay(&frame.image, points, &used, &frame.camera, &OverlayOptions::default())
        .context("rendering the overlay")?;
    let cloud = colored_cloud(&frame.image, points, &used, &frame.camera, &ColoredCloudOptions::default())
        .context("colouring the point cloud")?;
    let edge_options = EdgeOptions::default();
    let edge_map = ImageEdgeMap::new(&frame.image, &edge_options)?;
    let edges = lidar_edge_points(points, &edge_options)?;
    let score = edge_alignment_score(&edge_map, points, &edges, &used, &frame.camera, &edge_options)?;
    let render_s = started.elapsed().as_secs_f64() - read_s;

    let png = encode_png(&overlay.image)?;
    let ply = write_ply_with(&cloud, PlyEncoding::BinaryLittleEndian);
    let mut staged = StagedFiles::new(out).with_context(|| format!("creating {}", out.display()))?;
    let folder: &Path = out;
    staged.write("overlay.png", &png).with_context(|| format!("writing overlay.png in {}", folder.display()))?;
    staged
        .write("colored_cloud.ply", &ply)
        .with_context(|| format!("writing colored_cloud.ply in {}", folder.display()))?;
    let written = staged.commit().map_err(|(path, e)| anyhow::anyhow!("writing {}: {e}", path.display()))?;

    println!(
        "KITTI frame {:06}: {} points, image {} x {}, camera 2 fx {:.3} fy {:.3} cx {:.3} cy {:.3}",
        frame.index,
        points.len(),
        frame.image.width(),
        frame.image.height(),
        frame.camera.fx(),
        frame.camera.fy(),
        frame.camera.cx(),
        frame.camera.cy()
    );
    let t = used.translation;
    let q = used.rotation.quaternion();
    println!(
        "T_lidar_camera{}: q_xyzw [{:.6}, {:.6}, {:.6}, {:.6}] t_xyz_m [{:.4}, {:.4}, {:.4}]",
        if perturbed {
            format!(" (perturbed by {} deg, {} m about / along camera (1,1,1))", args.perturb_deg, args.perturb_m)
        } else {
            String::new()
        },
        q.i,
        q.j,
        q.k,
        q.w,
        t.x,
        t.y,
        t.z
    );
    println!(
        "overlay: {} points in the image, {} visible after the z-buffer, depth colours {:.1}–{:.1} m",
        overlay.projected, overlay.visible, overlay.depth_range_m.0, overlay.depth_range_m.1
    );
    println!("coloured cloud: {} points", cloud.len());
    println!(
        "edge alignment: {:.5} ({} of {} LiDAR edge points visible)",
        score.score, score.used_points, score.edge_points
    );
    if perturbed {
        let file = edge_alignment_score(&edge_map, points, &edges, &truth, &frame.camera, &edge_options)?;
        println!("edge alignment with the file's calibration: {:.5}", file.score);
    }
    println!("time: read {read_s:.3} s, project + render + score {render_s:.3} s");
    for f in written {
        println!("wrote {}", f.display());
    }
    Ok(())
}
