//! Seeing is believing: the KITTI object reader, the projection overlay, the coloured cloud and
//! the edge-alignment score on the real KITTI frames 000000 and 000001 (`../shared/data`), the
//! z-buffer on a synthetic scene, bad input, and `rigcal overlay` end to end.

use nalgebra::{Matrix3, Matrix3x4, Vector3, Vector4, Vector6};
use rigcal::output::StagedFiles;
use rigcal::visualize::{
    colored_cloud, edge_alignment_score, encode_png, lidar_edge_points, project_points, render_overlay,
    z_buffer_visibility, ColoredCloudOptions, EdgeOptions, EdgePoint, ImageEdgeMap, OverlayOptions, ZBufferOptions,
};
use rigcal_engine::lie::{SE3, SO3};
use rigcal_factors::camera_model::CameraModel;
use rigcal_io::kitti_object::{read_frame, KittiFrame, KittiFramePaths};
use rigcal_io::pointcloud::{read_ply, write_ply_with, PlyEncoding};
use std::path::{Path, PathBuf};
use std::process::Command;

fn kitti_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/lidar_camera/kitti_object")
}

const FRAMES: [usize; 2] = [0, 1];

/// The named calibration line's numbers, parsed here independently of the reader.
fn calib_field(frame: usize, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(KittiFramePaths::new(&kitti_dir(), frame).calib).unwrap();
    let line = text.lines().find(|l| l.starts_with(&format!("{name}:"))).unwrap();
    line.split_once(':').unwrap().1.split_whitespace().map(|t| t.parse().unwrap()).collect()
}

#[test]
fn the_reader_gives_the_published_calibration() {
    for frame in FRAMES {
        let f = read_frame(&kitti_dir(), frame).unwrap();
        let p2 = calib_field(frame, "P2");
        let r0 = calib_field(frame, "R0_rect");
        let tr = calib_field(frame, "Tr_velo_to_cam");
        assert_eq!(p2.len(), 12);
        // Known entries against the file's text: fx = P2[0][0], cx = P2[0][2], fy = P2[1][1],
        // cy = P2[1][2]; the matrices as read are the file's.
        assert_eq!(f.camera.fx(), p2[0]);
        assert_eq!(f.camera.cx(), p2[2]);
        assert_eq!(f.camera.fy(), p2[5]);
        assert_eq!(f.camera.cy(), p2[6]);
        assert_eq!(f.calibration.p[2], Matrix3x4::from_row_slice(&p2));
        assert_eq!(f.calibration.r0_rect, Matrix3::from_row_slice(&r0));
        assert_eq!(f.calibration.tr_velo_to_cam, Matrix3x4::from_row_slice(&tr));
        assert!(f.calibration.tr_imu_to_velo.is_some());
        // The devkit's projection y = P2 · R0_rect · Tr_velo_to_cam · x equals π(T_lidar_camera⁻¹ x)
        // for points of the scan in front of the camera.
        let p2m = Matrix3x4::from_row_slice(&p2);
        let r0m = Matrix3::from_row_slice(&r0);
        let trm = Matrix3x4::from_row_slice(&tr);
        let t_camera_lidar = f.t_lidar_camera.inverse();
        let mut checked = 0;
        for p in f.cloud.points.iter().step_by(97) {
            let x_cam0 = r0m * (trm * Vector4::new(p.x, p.y, p.z, 1.0));
            let y = p2m * Vector4::new(x_cam0.x, x_cam0.y, x_cam0.z, 1.0);
            if y.z < 1.0 {
                continue;
            }
            let uv = f.camera.project_point(&t_camera_lidar.act(p)).unwrap();
            // Within 0.01 px: the reader projects R0_rect · R_v (7 printed digits, orthonormal
            // to ~1e-7) onto the nearest rotation, which moves far points by ~1e-3 px.
            let (du, dv) = ((uv.x - y.x / y.z).abs(), (uv.y - y.y / y.z).abs());
            assert!(du < 1e-2 && dv < 1e-2, "{uv:?} vs {y:?}: {du:.2e}, {dv:.2e} px");
            checked += 1;
        }
        assert!(checked > 100, "frame {frame}: only {checked} points checked");
        // Camera 2 sits about 27 cm ahead of the LiDAR's origin, 8 cm below it (KITTI's rig
        // drawing): the translation of T_lidar_camera in the LiDAR frame (x forward, z up).
        let t = f.t_lidar_camera.translation;
        assert!((0.2..0.4).contains(&t.x) && t.z < 0.0 && t.z > -0.15, "{t:?}");
        // Scan size and image size are the files'.
        let bin_len = std::fs::metadata(&f.files.velodyne).unwrap().len() as usize;
        assert_eq!(f.cloud.len(), bin_len / 16);
        let (w, h) = image::image_dimensions(&f.files.image).unwrap();
        assert_eq!(f.image.dimensions(), (w, h));
    }
}

#[test]
fn projected_points_are_in_the_image_and_in_front_of_the_camera() {
    for frame in FRAMES {
        let f = read_frame(&kitti_dir(), frame).unwrap();
        let (w, h) = f.image.dimensions();
        let projected = project_points(&f.cloud.points, &f.t_lidar_camera, &f.camera, w, h);
        // The camera sees the front quarter of the 360° scan, above the ground near the car.
        assert!(projected.len() > f.cloud.len() / 10, "frame {frame}: {} points project", projected.len());
        assert!(projected.len() < f.cloud.len() / 2);
        let t_camera_lidar = f.t_lidar_camera.inverse();
        for p in &projected {
            assert!(p.uv.x >= 0.0 && p.uv.x <= f64::from(w - 1) && p.uv.y >= 0.0 && p.uv.y <= f64::from(h - 1));
            let pc = t_camera_lidar.act(&f.cloud.points[p.index]);
            assert!(pc.z > 0.0 && (pc.z - p.depth).abs() < 1e-12);
            // In front of the camera means ahead of the LiDAR too (x forward).
            assert!(f.cloud.points[p.index].x > 0.0);
        }
    }
}

#[test]
fn overlay_png_and_colored_ply_are_written_and_read_back() {
    let dir = tempfile::tempdir().unwrap();
    for frame in FRAMES {
        let f = read_frame(&kitti_dir(), frame).unwrap();
        let overlay =
            render_overlay(&f.image, &f.cloud.points, &f.t_lidar_camera, &f.camera, &OverlayOptions::default())
                .unwrap();
        assert!(overlay.visible > 0 && overlay.visible < overlay.projected, "the z-buffer culls some points");
        let cloud =
            colored_cloud(&f.image, &f.cloud.points, &f.t_lidar_camera, &f.camera, &ColoredCloudOptions::default())
                .unwrap();
        assert_eq!(cloud.len(), overlay.visible, "the cloud holds the visible points");
        let mut staged = StagedFiles::new(dir.path()).unwrap();
        let png_name = format!("overlay_{frame}.png");
        let ply_name = format!("cloud_{frame}.ply");
        staged.write(&png_name, &encode_png(&overlay.image).unwrap()).unwrap();
        staged.write(&ply_name, &write_ply_with(&cloud, PlyEncoding::BinaryLittleEndian)).unwrap();
        staged.commit().unwrap();

        let png = image::open(dir.path().join(&png_name)).unwrap().to_rgb8();
        assert_eq!(png.dimensions(), f.image.dimensions());
        assert_eq!(png, overlay.image);
        // Grey background plus coloured discs: many pixels are not grey.
        let coloured = png.pixels().filter(|p| !(p.0[0] == p.0[1] && p.0[1] == p.0[2])).count();
        assert!(coloured > overlay.visible, "frame {frame}: {coloured} coloured pixels");

        let back = read_ply(&dir.path().join(&ply_name)).unwrap();
        assert_eq!(back.len(), cloud.len());
        assert_eq!(back.points, cloud.points);
        let red = back.channel("red").unwrap();
        let green = back.channel("green").unwrap();
        let blue = back.channel("blue").unwrap();
        assert!(red.iter().all(|v| (0.0..=255.0).contains(v) && v.fract() == 0.0));
        assert!(red.iter().any(|v| *v != red[0]) && green.iter().any(|v| *v != green[0]));
        assert!(red.iter().zip(blue).any(|(r, b)| r != b), "colours, not grey only");
        // The colour is the image's at the projection: a point's colour is that of its pixel's
        // neighbourhood (bilinear).
        let t_camera_lidar = f.t_lidar_camera.inverse();
        for k in (0..back.len()).step_by(501) {
            let uv = f.camera.project_point(&t_camera_lidar.act(&back.points[k])).unwrap();
            let (i, j) = (uv.x.floor() as u32, uv.y.floor() as u32);
            let corners = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
                .map(|(x, y)| f.image.get_pixel(x.min(f.image.width() - 1), y.min(f.image.height() - 1)).0);
            for (c, channel) in [red, green, blue].iter().enumerate() {
                let lo = corners.iter().map(|p| p[c]).min().unwrap();
                let hi = corners.iter().map(|p| p[c]).max().unwrap();
                assert!((f64::from(lo)..=f64::from(hi)).contains(&channel[k]));
            }
        }
    }
}

/// `T ⊕ [ω; v]` (right perturbation, camera frame).
fn perturbed(t: &SE3, w: Vector3<f64>, v: Vector3<f64>) -> SE3 {
    t.compose(&SE3::exp(&Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)))
}

fn score(f: &KittiFrame, map: &ImageEdgeMap, edges: &[EdgePoint], t: &SE3, options: &EdgeOptions) -> f64 {
    edge_alignment_score(map, &f.cloud.points, edges, t, &f.camera, options).unwrap().score
}

#[test]
fn the_true_calibration_aligns_edges_better_than_every_perturbation() {
    let options = EdgeOptions::default();
    for frame in FRAMES {
        let f = read_frame(&kitti_dir(), frame).unwrap();
        let map = ImageEdgeMap::new(&f.image, &options).unwrap();
        let edges = lidar_edge_points(&f.cloud.points, &options).unwrap();
        let truth = score(&f, &map, &edges, &f.t_lidar_camera, &options);
        eprintln!("frame {frame}: edge score with the file's calibration {truth:.5} ({} edge points)", edges.len());
        let mut perturbations = Vec::new();
        for axis in 0..3 {
            let e = Vector3::ith(axis, 1.0);
            for deg in [-2.0, -1.0, 1.0, 2.0f64] {
                perturbations.push((
                    format!("{deg:+} deg about camera {}", ["x", "y", "z"][axis]),
                    e * deg.to_radians(),
                    Vector3::zeros(),
                ));
            }
            for m in [-0.2, -0.1, 0.1, 0.2] {
                perturbations.push((
                    format!("{m:+} m along camera {}", ["x", "y", "z"][axis]),
                    Vector3::zeros(),
                    e * m,
                ));
            }
        }
        for (name, w, v) in perturbations {
            let s = score(&f, &map, &edges, &perturbed(&f.t_lidar_camera, w, v), &options);
            eprintln!("frame {frame}: {name}: {s:.5} ({:+.1} %)", 100.0 * (s / truth - 1.0));
            // A shift along the optical axis hardly moves far points in the image: in frame 1,
            // whose edges are mostly far, the score is flat along camera z (measured +0.5 % at
            // both −10 and −20 cm), so that direction is only required to lose in frame 0.
            let along_optical_axis = v.z != 0.0;
            if frame == 1 && along_optical_axis {
                assert!((s / truth - 1.0).abs() < 0.05, "frame 1: {name}: the flat direction moved: {s:.5}");
                continue;
            }
            assert!(s < truth, "frame {frame}: {name} scores {s:.5}, not below the truth's {truth:.5}");
        }
    }
}

#[test]
fn the_z_buffer_removes_points_behind_nearer_ones() {
    // Camera looking along +z (T_lidar_camera = identity, f = 200 px): a near plane z = 5 over
    // the image's centre square, sampled every 3 px (sparse, like LiDAR rows), and a far plane
    // z = 10 over the whole view, sampled every pixel.
    let camera = CameraModel::pinhole(200.0, 200.0, 100.0, 100.0).unwrap();
    let (w, h) = (201, 201);
    let mut points = Vec::new();
    let mut near = Vec::new();
    for (z, half, step) in [(5.0, 1.0, 0.075), (10.0, 4.5, 0.05)] {
        let n = (2.0 * half / step) as i32;
        for i in 0..=n {
            for j in 0..=n {
                points.push(Vector3::new(-half + f64::from(i) * step, -half + f64::from(j) * step, z));
                near.push(z == 5.0);
            }
        }
    }
    let projected = project_points(&points, &SE3::identity(), &camera, w, h);
    let splat = z_buffer_visibility(&projected, w, h, &ZBufferOptions::default()).unwrap();
    let per_pixel =
        z_buffer_visibility(&projected, w, h, &ZBufferOptions { splat_radius_px: 0, ..ZBufferOptions::default() })
            .unwrap();
    let (mut hidden, mut shown, mut leaked_per_pixel) = (0, 0, 0);
    for ((p, v), v1) in projected.iter().zip(&splat).zip(&per_pixel) {
        let q = points[p.index];
        if near[p.index] {
            assert!(*v && *v1, "a near-plane point is never hidden: {q:?}");
            continue;
        }
        // The near square's image is |u − 100|, |v − 100| <= 40 px.
        let (du, dv) = ((p.uv.x - 100.0).abs(), (p.uv.y - 100.0).abs());
        if du < 39.0 && dv < 39.0 {
            assert!(!*v, "far point {q:?} at {:?} behind the near plane is culled", p.uv);
            hidden += 1;
            if *v1 {
                leaked_per_pixel += 1;
            }
        } else if du > 44.0 || dv > 44.0 {
            assert!(*v && *v1, "far point {q:?} at {:?} beside the near plane is kept", p.uv);
            shown += 1;
        }
    }
    assert!(hidden > 1000 && shown > 1000, "{hidden} hidden, {shown} shown");
    // A per-pixel test lets most far points through the near plane's gaps: the splat is needed.
    assert!(leaked_per_pixel > hidden / 2, "{leaked_per_pixel} of {hidden} leak per pixel");
}

/// Copies frame 0 of the KITTI folder into `dir` (as frame 0) for corruption.
fn copy_frame(dir: &Path) -> KittiFramePaths {
    let from = KittiFramePaths::new(&kitti_dir(), 0);
    let to = KittiFramePaths::new(dir, 0);
    for (a, b) in [(&from.velodyne, &to.velodyne), (&from.calib, &to.calib), (&from.image, &to.image)] {
        std::fs::create_dir_all(b.parent().unwrap()).unwrap();
        std::fs::copy(a, b).unwrap();
    }
    to
}

#[test]
fn bad_input_is_an_error_naming_the_file() {
    // Missing file.
    let dir = tempfile::tempdir().unwrap();
    let paths = copy_frame(dir.path());
    std::fs::remove_file(&paths.image).unwrap();
    let e = read_frame(dir.path(), 0).unwrap_err().to_string();
    assert!(e.contains("000000.png"), "{e}");
    let e = read_frame(dir.path(), 7).unwrap_err().to_string();
    assert!(e.contains("000007.txt"), "{e}");

    // Truncated scan.
    let dir = tempfile::tempdir().unwrap();
    let paths = copy_frame(dir.path());
    let bytes = std::fs::read(&paths.velodyne).unwrap();
    std::fs::write(&paths.velodyne, &bytes[..bytes.len() - 5]).unwrap();
    let e = read_frame(dir.path(), 0).unwrap_err().to_string();
    assert!(e.contains("000000.bin") && e.contains("truncated"), "{e}");

    // Malformed calibration line (line 5, R0_rect).
    let dir = tempfile::tempdir().unwrap();
    let paths = copy_frame(dir.path());
    let text = std::fs::read_to_string(&paths.calib).unwrap();
    let bad: Vec<String> = text
        .lines()
        .map(|l| if l.starts_with("R0_rect") { l.replacen("e-01", "e-O1", 1) } else { l.to_string() })
        .collect();
    std::fs::write(&paths.calib, bad.join("\n")).unwrap();
    let e = read_frame(dir.path(), 0).unwrap_err().to_string();
    assert!(e.contains("000000.txt:5") && e.contains("R0_rect"), "{e}");

    // An image that is not a PNG.
    let dir = tempfile::tempdir().unwrap();
    let paths = copy_frame(dir.path());
    std::fs::write(&paths.image, b"not an image").unwrap();
    let e = read_frame(dir.path(), 0).unwrap_err().to_string();
    assert!(e.contains("000000.png") && e.contains("decode"), "{e}");
}

#[test]
fn the_overlay_command_writes_both_files_and_scores_a_perturbation_lower() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str], out: &Path| {
        Command::new(env!("CARGO_BIN_EXE_rigcal"))
            .arg("overlay")
            .arg("--kitti")
            .arg(kitti_dir())
            .args(["--frame", "1", "--out"])
            .arg(out)
            .args(extra)
            .output()
            .unwrap()
    };
    let score_of = |stdout: &str| -> f64 {
        let line = stdout.lines().find(|l| l.starts_with("edge alignment: ")).unwrap();
        line["edge alignment: ".len()..].split_whitespace().next().unwrap().parse().unwrap()
    };
    let good = run(&[], &dir.path().join("good"));
    assert!(good.status.success(), "{}", String::from_utf8_lossy(&good.stderr));
    let good_out = String::from_utf8_lossy(&good.stdout).to_string();
    let bad = run(&["--perturb-deg", "1.5", "--perturb-m", "0.05"], &dir.path().join("bad"));
    assert!(bad.status.success(), "{}", String::from_utf8_lossy(&bad.stderr));
    let bad_out = String::from_utf8_lossy(&bad.stdout).to_string();
    assert!(score_of(&bad_out) < score_of(&good_out), "{good_out}\n{bad_out}");
    for sub in ["good", "bad"] {
        let png = image::open(dir.path().join(sub).join("overlay.png")).unwrap();
        assert_eq!(
            (png.width(), png.height()),
            image::image_dimensions(KittiFramePaths::new(&kitti_dir(), 1).image).unwrap()
        );
        let cloud = read_ply(&dir.path().join(sub).join("colored_cloud.ply")).unwrap();
        assert!(cloud.channel("red").is_some() && !cloud.is_empty());
        assert_eq!(std::fs::read_dir(dir.path().join(sub)).unwrap().count(), 2, "no temporary file left");
    }

    // Bad input: exit code 2, the message names the file, nothing written.
    let out = dir.path().join("missing");
    let missing = Command::new(env!("CARGO_BIN_EXE_rigcal"))
        .args(["overlay", "--kitti"])
        .arg(dir.path())
        .args(["--frame", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("000003.txt"));
    assert!(!out.exists());
}

#[test]
fn the_camera_looks_along_the_lidar_forward_axis() {
    // T_lidar_camera's rotation is the published one: it maps the camera's optical axis (z)
    // onto the LiDAR's forward axis (x) within a degree.
    for frame in FRAMES {
        let f = read_frame(&kitti_dir(), frame).unwrap();
        let forward = f.t_lidar_camera.rotation.act(&Vector3::z());
        assert!(forward.dot(&Vector3::x()) > 1f64.to_radians().cos(), "{forward:?}");
        let r: SO3 = f.t_lidar_camera.rotation;
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-9);
    }
}
