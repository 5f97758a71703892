//! KITTI object-detection frames (`velodyne/`, `calib/`, `image_2/`) in rigcal's terms.
//!
//! A KITTI object folder holds, for frame `NNNNNN` (six digits):
//!
//! * `velodyne/NNNNNN.bin`: the Velodyne HDL-64E scan, little-endian `f32` quadruples
//!   `x y z reflectance` (metres, LiDAR frame: x forward, y left, z up), in firing order (ring
//!   by ring, azimuth increasing within a ring);
//! * `calib/NNNNNN.txt`: lines `NAME: v1 v2 …` with `P0 P1 P2 P3` (3x4, row-major),
//!   `R0_rect` (3x3), `Tr_velo_to_cam` and `Tr_imu_to_velo` (3x4);
//! * `image_2/NNNNNN.png`: the rectified left colour image (camera 2).
//!
//! # From KITTI's calibration to `CameraModel` and `T_lidar_camera`
//!
//! The KITTI devkit projects a LiDAR point `x` (homogeneous) into image 2 by
//!
//! ```text
//! y = P2 · R0_rect · Tr_velo_to_cam · x          (R0_rect and Tr_velo_to_cam padded to 4x4)
//! ```
//!
//! `Tr_velo_to_cam = [R_v | t_v]` maps LiDAR points into the *unrectified* camera-0 frame and
//! `R0_rect` rotates that frame into the *rectified* camera-0 frame. `P2` is the rectified
//! projection of camera 2 written in rectified camera-0 coordinates:
//!
//! ```text
//! P2 = [[fx, 0, cx, p03], [0, fy, cy, p13], [0, 0, 1, p23]] = K · [I | b],   b = K⁻¹ (p03, p13, p23)
//! b_z = p23,   b_y = (p13 − cy · b_z) / fy,   b_x = (p03 − cx · b_z) / fx
//! ```
//!
//! i.e. camera 2 is a pinhole camera with intrinsics `K` (no distortion: the images are
//! rectified) whose frame is the rectified camera-0 frame translated by `b` (≈ 6 cm along x for
//! the colour camera: P2's "baseline" term). A LiDAR point therefore lands in camera 2's frame
//! at
//!
//! ```text
//! p_c = R0_rect (R_v p_l + t_v) + b = R p_l + t,    R = R0_rect · R_v,   t = R0_rect · t_v + b
//! ```
//!
//! so `T_camera_lidar = (R, t)` and, in rigcal's convention (`p_l = T_lidar_camera · p_c`),
//! `T_lidar_camera = T_camera_lidar⁻¹ = (Rᵀ, −Rᵀ t)`. `R` is checked to be a rotation within
//! [`ROTATION_TOLERANCE`] (KITTI prints seven significant digits) and projected onto the nearest
//! rotation. [`KittiCalibration::camera_model`] and [`KittiCalibration::t_lidar_camera`] do this
//! for any of the four cameras; [`read_frame`] for camera 2.
//!
//! `P`'s left 3x3 block must have the pinhole form above (zero skew and zero off-diagonal
//! entries within [`SKEW_TOLERANCE`], last row `(0, 0, 1)`), since [`CameraModel`] has no skew.
//!
//! # Errors
//!
//! Every problem is a [`ReadError`] naming the file and the line (calibration: a missing or
//! duplicated field, a wrong number of values, a value that is not a finite number, a `P` that is
//! not a pinhole, a rotation block that is not a rotation) or the byte offset (a `.bin` whose
//! length is not a multiple of 16 bytes, a non-finite coordinate); missing files are
//! [`ReadError::Io`] naming the file. Nothing here panics.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Matrix3x4, Vector3};
use rigcal_engine::lie::{SE3, SO3};
use rigcal_factors::camera_model::CameraModel;

use crate::error::{read_bytes, read_text, ReadError};
use crate::pointcloud::{Channel, PointCloud};

/// Largest `‖RᵀR − I‖` (max entry) accepted for a rotation block of the calibration.
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// Largest `|skew|`, `|P[1][0]|`, `|P[2][0]|`, `|P[2][1]|` and `|P[2][2] − 1|` relative to
/// `max(fx, 1)` accepted for a projection matrix (KITTI writes exact zeros and ones).
pub const SKEW_TOLERANCE: f64 = 1e-9;

/// Bytes per point of a KITTI `.bin` scan (four little-endian `f32`).
pub const BYTES_PER_POINT: usize = 16;

/// The calibration file of one KITTI object frame, as written (one matrix per field).
#[derive(Clone, Debug, PartialEq)]
pub struct KittiCalibration {
    /// `P0 … P3`: rectified 3x4 projection matrices of cameras 0–3 (rectified camera-0
    /// coordinates to pixels).
    pub p: [Matrix3x4<f64>; 4],
    /// `R0_rect`: unrectified camera 0 to rectified camera 0.
    pub r0_rect: Matrix3<f64>,
    /// `Tr_velo_to_cam`: LiDAR to unrectified camera 0 (`[R | t]`, metres).
    pub tr_velo_to_cam: Matrix3x4<f64>,
    /// `Tr_imu_to_velo`: IMU to LiDAR, when the file has it.
    pub tr_imu_to_velo: Option<Matrix3x4<f64>>,
    /// The file the calibration was read from (used in later errors).
    pub source: PathBuf,
    /// 1-based line of each `P0 … P3` in the file (for errors about them).
    p_lines: [usize; 4],
    /// 1-based lines of `R0_rect` and `Tr_velo_to_cam`.
    rotation_lines: [usize; 2],
}

/// One KITTI object frame in rigcal's terms: the scan, the image and camera 2's calibration.
#[derive(Clone, Debug)]
pub struct KittiFrame {
    /// The frame number (`NNNNNN`).
    pub index: usize,
    /// The scan in the LiDAR frame, with a `reflectance` channel; unorganized, in firing order.
    pub cloud: PointCloud,
    /// The rectified colour image of camera 2.
    pub image: image::RgbImage,
    /// Camera 2's rectified intrinsics (no distortion).
    pub camera: CameraModel,
    /// `T_lidar_camera` of camera 2 (see the module documentation).
    pub t_lidar_camera: SE3,
    /// The calibration file's matrices.
    pub calibration: KittiCalibration,
    /// Paths of the scan, calibration and image files.
    pub files: KittiFramePaths,
}

/// The three files of a KITTI object frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct KittiFramePaths {
    /// `velodyne/NNNNNN.bin`.
    pub velodyne: PathBuf,
    /// `calib/NNNNNN.txt`.
    pub calib: PathBuf,
    /// `image_2/NNNNNN.png`.
    pub image: PathBuf,
}

impl KittiFramePaths {
    /// The paths of frame `index` under the object folder `dir`.
    pub fn new(dir: &Path, index: usize) -> Self {
        let name = format!("{index:06}");
        Self {
            velodyne: dir.join("velodyne").join(format!("{name}.bin")),
            calib: dir.join("calib").join(format!("{name}.txt")),
            image: dir.join("image_2").join(format!("{name}.png")),
        }
    }
}

/// Parses the numbers of one calibration line into exactly `N` values.
fn parse_values<const N: usize>(source: &Path, line: usize, field: &str, rest: &str) -> Result<[f64; N], ReadError> {
    let tokens: Vec<&str> = rest.split_whitespace().collect();
    if tokens.len() != N {
        return Err(ReadError::at_line(source, line, format!("{field}: expected {N} numbers, found {}", tokens.len())));
    }
    let mut values = [0.0; N];
    for (k, (slot, token)) in values.iter_mut().zip(&tokens).enumerate() {
        let v: f64 = token.parse().map_err(|_| {
            ReadError::at_line(source, line, format!("{field}: value {}: expected a number, got {token:?}", k + 1))
        })?;
        if !v.is_finite() {
            return Err(ReadError::at_line(
                source,
                line,
                format!("{field}: value {}: expected a finite number, got {token:?}", k + 1),
            ));
        }
        *slot = v;
    }
    Ok(values)
}

fn matrix3x4(v: &[f64; 12]) -> Matrix3x4<f64> {
    Matrix3x4::from_row_slice(v)
}

impl KittiCalibration {
    /// Parses a calibration file's text; `source` names it in errors. Fields other than the
    /// seven KITTI ones are ignored; blank lines are skipped; `Tr_imu_to_velo` is optional.
    pub fn parse(text: &str, source: &Path) -> Result<Self, ReadError> {
        let mut p: [Option<(usize, Matrix3x4<f64>)>; 4] = [None; 4];
        let mut r0: Option<(usize, Matrix3<f64>)> = None;
        let mut tr: Option<(usize, Matrix3x4<f64>)> = None;
        let mut imu: Option<(usize, Matrix3x4<f64>)> = None;
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            let content = raw.trim();
            if content.is_empty() {
                continue;
            }
            let Some((name, rest)) = content.split_once(':') else {
                return Err(ReadError::at_line(
                    source,
                    line,
                    format!("expected `NAME: numbers…`, got {:?}", content.chars().take(40).collect::<String>()),
                ));
            };
            let name = name.trim();
            let duplicate = || ReadError::at_line(source, line, format!("{name}: given twice"));
            match name {
                "P0" | "P1" | "P2" | "P3" => {
                    let k = match name {
                        "P0" => 0,
                        "P1" => 1,
                        "P2" => 2,
                        _ => 3,
                    };
                    let v = parse_values::<12>(source, line, name, rest)?;
                    let slot = p.get_mut(k).ok_or_else(|| ReadError::at_line(source, line, "bad camera index"))?;
                    if slot.is_some() {
                        return Err(duplicate());
                    }
                    *slot = Some((line, matrix3x4(&v)));
                }
                "R0_rect" | "R_rect" => {
                    let v = parse_values::<9>(source, line, name, rest)?;
                    if r0.is_some() {
                        return Err(duplicate());
                    }
                    r0 = Some((line, Matrix3::from_row_slice(&v)));
                }
                "Tr_velo_to_cam" | "Tr_velo_cam" => {
                    let v = parse_values::<12>(source, line, name, rest)?;
                    if tr.is_some() {
                        return Err(duplicate());
                    }
                    tr = Some((line, matrix3x4(&v)));
                }
                "Tr_imu_to_velo" | "Tr_imu_velo" => {
                    let v = parse_values::<12>(source, line, name, rest)?;
                    if imu.is_some() {
                        return Err(duplicate());
                    }
                    imu = Some((line, matrix3x4(&v)));
                }
                _ => {}
            }
        }
        let missing = |field: &str| ReadError::in_file(source, format!("missing field {field}"));
        let mut matrices = [Matrix3x4::zeros(); 4];
        let mut p_lines = [0; 4];
        for (k, entry) in p.iter().enumerate() {
            let (line, m) = entry.ok_or_else(|| missing(&format!("P{k}")))?;
            if let (Some(slot), Some(l)) = (matrices.get_mut(k), p_lines.get_mut(k)) {
                *slot = m;
                *l = line;
            }
        }
        let (r0_line, r0_rect) = r0.ok_or_else(|| missing("R0_rect"))?;
        let (tr_line, tr_velo_to_cam) = tr.ok_or_else(|| missing("Tr_velo_to_cam"))?;
        let calibration = Self {
            p: matrices,
            r0_rect,
            tr_velo_to_cam,
            tr_imu_to_velo: imu.map(|(_, m)| m),
            source: source.to_path_buf(),
            p_lines,
            rotation_lines: [r0_line, tr_line],
        };
        check_rotation(source, r0_line, "R0_rect", &r0_rect)?;
        check_rotation(source, tr_line, "Tr_velo_to_cam", &tr_velo_to_cam.fixed_view::<3, 3>(0, 0).into_owned())?;
        for k in 0..4 {
            calibration.pinhole(k)?;
        }
        Ok(calibration)
    }

    /// Reads and parses a calibration file.
    pub fn read(path: &Path) -> Result<Self, ReadError> {
        Self::parse(&read_text(path)?, path)
    }

    /// `(fx, fy, cx, cy, b)` of camera `camera` (0–3): `P = K · [I | b]` (module
    /// documentation).
    fn pinhole(&self, camera: usize) -> Result<(f64, f64, f64, f64, Vector3<f64>), ReadError> {
        let field = format!("P{camera}");
        let (p, line) = match (self.p.get(camera), self.p_lines.get(camera)) {
            (Some(p), Some(line)) => (p, *line),
            _ => return Err(ReadError::in_file(&self.source, format!("no camera {camera}: KITTI has cameras 0–3"))),
        };
        let (fx, fy, cx, cy) = (p.m11, p.m22, p.m13, p.m23);
        let scale = fx.abs().max(1.0);
        let entries = [
            ("P[0][1] (skew)", p.m12, 0.0),
            ("P[1][0]", p.m21, 0.0),
            ("P[2][0]", p.m31, 0.0),
            ("P[2][1]", p.m32, 0.0),
            ("P[2][2]", p.m33, 1.0),
        ];
        for (name, value, expected) in entries {
            if (value - expected).abs() > SKEW_TOLERANCE * scale {
                return Err(ReadError::at_line(
                    &self.source,
                    line,
                    format!("{field}: {name} is {value}; expected {expected} (a pinhole without skew)"),
                ));
            }
        }
        if !(fx > 0.0 && fy > 0.0) {
            return Err(ReadError::at_line(
                &self.source,
                line,
                format!("{field}: focal lengths fx = {fx}, fy = {fy}; expected positive values"),
            ));
        }
        let bz = p.m34;
        let b = Vector3::new((p.m14 - cx * bz) / fx, (p.m24 - cy * bz) / fy, bz);
        Ok((fx, fy, cx, cy, b))
    }

    /// The rectified intrinsics of camera `camera` (0–3; 2 is the left colour camera) as a
    /// distortion-free [`CameraModel`].
    pub fn camera_model(&self, camera: usize) -> Result<CameraModel, ReadError> {
        let (fx, fy, cx, cy, _) = self.pinhole(camera)?;
        CameraModel::pinhole(fx, fy, cx, cy).map_err(|e| {
            ReadError::at_line(&self.source, self.p_lines.get(camera).copied().unwrap_or(0), format!("P{camera}: {e}"))
        })
    }

    /// `T_camera_lidar` of camera `camera` (0–3): LiDAR points into that camera's rectified
    /// frame, `p_c = (R0_rect R_v) p_l + R0_rect t_v + b`.
    pub fn t_camera_lidar(&self, camera: usize) -> Result<SE3, ReadError> {
        let (_, _, _, _, b) = self.pinhole(camera)?;
        let r_v = self.tr_velo_to_cam.fixed_view::<3, 3>(0, 0).into_owned();
        let t_v = self.tr_velo_to_cam.column(3).into_owned();
        let r = self.r0_rect * r_v;
        let [r0_line, tr_line] = self.rotation_lines;
        check_rotation(&self.source, tr_line.max(r0_line), "R0_rect · Tr_velo_to_cam", &r)?;
        Ok(SE3::new(SO3::from_matrix(&r), self.r0_rect * t_v + b))
    }

    /// `T_lidar_camera` of camera `camera` (0–3): the inverse of [`Self::t_camera_lidar`].
    pub fn t_lidar_camera(&self, camera: usize) -> Result<SE3, ReadError> {
        Ok(self.t_camera_lidar(camera)?.inverse())
    }
}

/// Checks that `m` is a rotation within [`ROTATION_TOLERANCE`].
fn check_rotation(source: &Path, line: usize, field: &str, m: &Matrix3<f64>) -> Result<(), ReadError> {
    let err = (m.transpose() * m - Matrix3::identity()).abs().max();
    let det = m.determinant();
    if !(err <= ROTATION_TOLERANCE && det > 0.0) {
        return Err(ReadError::at_line(
            source,
            line,
            format!(
                "{field}: the rotation block is not a rotation (max |RᵀR − I| = {err:.3e}, det = {det:.6}; \
                 expected within {ROTATION_TOLERANCE:e} and det > 0)"
            ),
        ));
    }
    Ok(())
}

/// Parses a KITTI `.bin` scan: `f32` quadruples `x y z reflectance`; `source` names it in
/// errors. The cloud has a `reflectance` channel and keeps the file's order.
pub fn parse_velodyne(data: &[u8], source: &Path) -> Result<PointCloud, ReadError> {
    if !data.len().is_multiple_of(BYTES_PER_POINT) {
        let whole = data.len() - data.len() % BYTES_PER_POINT;
        return Err(ReadError::at_byte(
            source,
            whole as u64,
            format!(
                "truncated scan: {} bytes is not a whole number of {BYTES_PER_POINT}-byte points (x y z reflectance f32)",
                data.len()
            ),
        ));
    }
    let n = data.len() / BYTES_PER_POINT;
    let mut points = Vec::with_capacity(n);
    let mut reflectance = Vec::with_capacity(n);
    for (i, chunk) in data.chunks_exact(BYTES_PER_POINT).enumerate() {
        let mut v = [0.0f64; 4];
        for (slot, bytes) in v.iter_mut().zip(chunk.chunks_exact(4)) {
            let mut b = [0u8; 4];
            b.copy_from_slice(bytes);
            *slot = f64::from(f32::from_le_bytes(b));
        }
        if !v.iter().all(|c| c.is_finite()) {
            return Err(ReadError::at_byte(
                source,
                (i * BYTES_PER_POINT) as u64,
                format!("point {i}: expected finite x y z reflectance, got {v:?}"),
            ));
        }
        let [x, y, z, r] = v;
        points.push(Vector3::new(x, y, z));
        reflectance.push(r);
    }
    Ok(PointCloud {
        width: points.len(),
        height: 1,
        points,
        channels: vec![Channel { name: "reflectance".into(), values: reflectance }],
        stamp: None,
        frame_id: Some("velodyne".into()),
    })
}

/// Reads a KITTI `.bin` scan ([`parse_velodyne`]).
pub fn read_velodyne(path: &Path) -> Result<PointCloud, ReadError> {
    parse_velodyne(&read_bytes(path)?, path)
}

/// Reads an image file (PNG or JPEG) as 8-bit RGB; errors name the file.
pub fn read_rgb_image(path: &Path) -> Result<image::RgbImage, ReadError> {
    let bytes = read_bytes(path)?;
    let decoded = image::load_from_memory(&bytes)
        .map_err(|e| ReadError::in_file(path, format!("cannot decode the image: {e}")))?;
    Ok(decoded.to_rgb8())
}

/// Reads frame `index` of the KITTI object folder `dir`: scan, camera-2 image and calibration,
/// with camera 2's [`CameraModel`] and `T_lidar_camera`.
pub fn read_frame(dir: &Path, index: usize) -> Result<KittiFrame, ReadError> {
    let files = KittiFramePaths::new(dir, index);
    let calibration = KittiCalibration::read(&files.calib)?;
    let camera = calibration.camera_model(2)?;
    let t_lidar_camera = calibration.t_lidar_camera(2)?;
    let cloud = read_velodyne(&files.velodyne)?;
    let image = read_rgb_image(&files.image)?;
    Ok(KittiFrame { index, cloud, image, camera, t_lidar_camera, calibration, files })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod tests {
    use super::*;

    const CALIB: &str = "P0: 7.0e+02 0 6.0e+02 0 0 7.0e+02 1.8e+02 0 0 0 1 0\n\
        P1: 7.0e+02 0 6.0e+02 -3.8e+02 0 7.0e+02 1.8e+02 0 0 0 1 0\n\
        P2: 7.0e+02 0 6.0e+02 4.2e+01 0 7.0e+02 1.8e+02 0.7 0 0 1 0.002\n\
        P3: 7.0e+02 0 6.0e+02 -3.3e+02 0 7.0e+02 1.8e+02 2.3 0 0 1 0.003\n\
        R0_rect: 1 0 0 0 1 0 0 0 1\n\
        Tr_velo_to_cam: 0 -1 0 0.1 0 0 -1 0.2 1 0 0 0.3\n";

    #[test]
    fn baseline_term_becomes_a_translation_that_reproduces_p2() {
        let c = KittiCalibration::parse(CALIB, Path::new("c.txt")).unwrap();
        let t = c.t_camera_lidar(2).unwrap();
        let cam = c.camera_model(2).unwrap();
        let p_l = Vector3::new(12.0, -3.0, 0.5);
        let uv = cam.project_point(&t.act(&p_l)).unwrap();
        // The devkit's projection: P2 · R0 · Tr · x.
        let x = c.tr_velo_to_cam * p_l.push(1.0);
        let y = c.p[2] * (c.r0_rect * x).push(1.0);
        assert!((uv.x - y.x / y.z).abs() < 1e-9 && (uv.y - y.y / y.z).abs() < 1e-9);
        let back = c.t_lidar_camera(2).unwrap().act(&t.act(&p_l));
        assert!((back - p_l).norm() < 1e-12);
    }

    #[test]
    fn malformed_lines_name_the_line_and_field() {
        let bad = CALIB.replace("R0_rect: 1 0 0", "R0_rect: 1 0 x");
        let e = KittiCalibration::parse(&bad, Path::new("c.txt")).unwrap_err().to_string();
        assert!(e.contains("c.txt:5") && e.contains("R0_rect"), "{e}");
        let short = CALIB.replace("Tr_velo_to_cam: 0 -1 0 0.1", "Tr_velo_to_cam: 0 -1 0");
        let e = KittiCalibration::parse(&short, Path::new("c.txt")).unwrap_err().to_string();
        assert!(e.contains("c.txt:6") && e.contains("expected 12 numbers, found 11"), "{e}");
        let skew = CALIB.replace("P2: 7.0e+02 0 6.0e+02", "P2: 7.0e+02 1 6.0e+02");
        let e = KittiCalibration::parse(&skew, Path::new("c.txt")).unwrap_err().to_string();
        assert!(e.contains("c.txt:3") && e.contains("skew"), "{e}");
        let not_rotation = CALIB.replace("R0_rect: 1 0 0 0 1 0", "R0_rect: 1 0 0 0 2 0");
        let e = KittiCalibration::parse(&not_rotation, Path::new("c.txt")).unwrap_err().to_string();
        assert!(e.contains("c.txt:5") && e.contains("not a rotation"), "{e}");
        let missing: String = CALIB.lines().filter(|l| !l.starts_with("P3")).map(|l| format!("{l}\n")).collect();
        let e = KittiCalibration::parse(&missing, Path::new("c.txt")).unwrap_err().to_string();
        assert!(e.contains("missing field P3"), "{e}");
    }

    #[test]
    fn velodyne_bytes_round_trip_and_truncation_is_an_error() {
        let mut data = Vec::new();
        for v in [1.0f32, 2.0, 3.0, 0.5, -4.0, 5.5, -6.0, 0.25] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        let cloud = parse_velodyne(&data, Path::new("s.bin")).unwrap();
        assert_eq!(cloud.points, vec![Vector3::new(1.0, 2.0, 3.0), Vector3::new(-4.0, 5.5, -6.0)]);
        assert_eq!(cloud.channel("reflectance").unwrap(), &[0.5, 0.25]);
        let e = parse_velodyne(&data[..30], Path::new("s.bin")).unwrap_err().to_string();
        assert!(e.contains("s.bin: byte 16") && e.contains("truncated"), "{e}");
        data[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
        let e = parse_velodyne(&data, Path::new("s.bin")).unwrap_err().to_string();
        assert!(e.contains("s.bin: byte 0"), "{e}");
    }
}
