//! `rigcal overlay --kitti DIR --frame N [--perturb-deg D] [--perturb-m M] --out DIR`: the
//! projection overlay (`overlay.png`), the coloured point cloud (`colored_cloud.ply`) and the
//! edge-alignment score of one KITTI object frame, optionally with a deliberately perturbed
//! extrinsic to see what a miscalibration looks like.

use super::InputError;
use anyhow::Context;
use nalgebra::{Vector3, Vector6};
use rigcal::output::StagedFiles;
use rigcal::visualize::{
    colored_cloud, edge_alignment_score, encode_png, lidar_edge_points, render_overlay, ColoredCloudOptions,
    EdgeOptions, ImageEdgeMap, OverlayOptions,
};
use rigcal_engine::lie::SE3;
use rigcal_sensors::kitti_object::read_frame;
use rigcal_sensors::pointcloud::{write_ply_with, PlyEncoding};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The command's arguments.
pub struct Args {
    /// KITTI object folder (with velodyne/, calib/, image_2/).
    pub kitti: PathBuf,
    /// Frame number.
    pub frame: usize,
    /// Rotation perturbation, degrees, about the camera axis `(1, 1, 1)/√3`.
    pub perturb_deg: f64,
    /// Translation perturbation, metres, along the camera axis `(1, 1, 1)/√3`.
    pub perturb_m: f64,
    /// Output folder.
    pub out: PathBuf,
}

/// `T_lidar_camera · Exp([ω; v])` with `ω`, `v` along `(1, 1, 1)/√3` of lengths `deg`
/// (converted to radians) and `m`.
pub fn perturb(t_lidar_camera: &SE3, deg: f64, m: f64) -> SE3 {
    let axis = Vector3::new(1.0, 1.0, 1.0).normalize();
    let w = axis * deg.to_radians();
    let v = axis * m;
    t_lidar_camera.compose(&SE3::exp(&Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)))
}

fn input_error(e: impl std::error::Error + Send + Sync + 'static) -> anyhow::Error {
    anyhow::Error::new(InputError(Box::new(e)))
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    for (name, value) in [("--perturb-deg", args.perturb_deg), ("--perturb-m", args.perturb_m)] {
        if !value.is_finite() {
            return Err(input_error(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("{name} must be a finite number, got {value}"),
            )));
        }
    }
    let started = Instant::now();
    let frame = read_frame(&args.kitti, args.frame).map_err(input_error)?;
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
    let mut staged = StagedFiles::new(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let folder: &Path = &args.out;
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
