//! A checkerboard calibration target in the simulated scene, presented to the still rig at a
//! sequence of poses (the target-based session of Zhang et al.'s Section III).
//!
//! # The plate
//!
//! A rigid flat plate of `squares_x × squares_y` squares of side `s = square_size_m` (default
//! Zhang et al.'s 650 × 500 mm board: 13 × 10 squares of 50 mm) with a white border of
//! `border_m` around them. Its inner corners are the [`BoardTarget`] checkerboard of
//! `rows = squares_y − 1`, `cols = squares_x − 1`: the board frame has its origin at inner corner
//! 0, `x` along the columns, `y` along the rows, `z` the plate normal, so inner corner
//! `k = i·cols + j` is at `(j s, i s, 0)`. The plate spans
//! `x ∈ [−s − b, (squares_x − 1) s + b]`, `y ∈ [−s − b, (squares_y − 1) s + b]` (`b` the
//! border). The square containing `(x, y)` has indices `(⌊x/s⌋ + 1, ⌊y/s⌋ + 1)` and is black
//! when their sum is even (so the square diagonally outside inner corner 0 is black, the one
//! outside the last inner corner white when the corner counts are even × odd, which fixes the
//! board's 180° ambiguity for a detector); black has albedo `black_albedo`, white and the
//! border `white_albedo`. The plate has no thickness and is seen from both sides.
//!
//! [`BoardScene`] combines a scene with the plate at one pose: a ray's hit is the nearer of the
//! scene's and the plate's (ray–plane intersection `s = n·(c − o) / n·d` inside the plate's
//! rectangle), so the plate occludes what is behind it in the camera images and the LiDAR scans.
//!
//! # The poses
//!
//! The rig stands still (in `rigcal simulate`: at its pose at the end of the motion, from
//! [`SESSION_PAUSE_S`] after it), `T_world_camera` fixed. Pose `k`
//! of `n` (`n = poses ≥ 6`) places the plate's centre at distance `d_k` in front of the camera
//! (`d_k` spread evenly over `distance_m = [d_min, d_max]` in a shuffled order, each with a small
//! random jitter) at a small random bearing (the board stays inside both fields of view), and
//! turns it from facing the camera (`R = I`: board x = image right, y = image down) by a tilt of
//! `max_tilt_deg · u_k` (`u_k ∈ [0.5, 1]` random) about the in-plane axis at angle
//! `2πk/n + φ` (`φ` random), then by a roll of ±`max_roll_deg` about its normal. So the normals
//! go round a cone: any three consecutive poses have linearly independent normals. A pose is
//! redrawn (up to 200 times) when the scene hides a part of the plate from the camera or the
//! LiDAR (rays to its corners and centre meet the scene first) or when an inner corner projects
//! closer than 8 pixels to the image border.
//!
//! # The session
//!
//! Pose `k` is held over `[t₀ + k·hold_s, t₀ + (k+1)·hold_s)` on the LiDAR clock (`t₀` the
//! session's start). The camera takes one image at the middle of the hold, rendered by the
//! [`CameraRenderer`] (distortion, noise, low light as configured); the LiDAR records
//! `lidar_frames_per_pose` consecutive frames centred on the hold's middle (they must fit in
//! the hold; range noise and dropouts as configured), kept as frames and accumulated in the
//! LiDAR frame (exact: the rig is still). The camera stamp is on
//! the camera clock, `t_camera = t_lidar − time_offset_s`.
//!
//! # Determinism
//!
//! The poses are drawn from `ChaCha8Rng::seed_from_u64(seed)` on stream 11, the images' noise
//! on stream 12 and the scans' on stream 13, so the session depends only on the config and the
//! seed.

use super::camera::{CameraRenderer, RenderedImage};
use super::lidar::LidarModel;
use super::{RayCaster, SimulationError, SurfaceHit};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rigcal_engine::{SE3, SO3};
use rigcal_factors::board_pnp::BoardTarget;
use rigcal_factors::camera_model::CameraModel;
use rigcal_io::scan::LidarFrame;
use serde::{Deserialize, Serialize};

/// The `primitive` index of a [`SurfaceHit`] on the plate.
pub const BOARD_PRIMITIVE: usize = usize::MAX;

/// Margin (pixels) between every projected inner corner and the image border.
pub const IMAGE_MARGIN_PX: f64 = 8.0;

/// Redraws of a pose before the session gives up.
const MAX_POSE_TRIES: usize = 200;

/// The `[board]` table of a simulation config. Errors name fields `board.<field>`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoardConfig {
    /// Squares along the board's x axis (default 13).
    pub squares_x: usize,
    /// Squares along the board's y axis (default 10).
    pub squares_y: usize,
    /// Side of a square, metres (default 0.05).
    pub square_size_m: f64,
    /// White border around the squares, metres (default 0.03).
    pub border_m: f64,
    /// Number of board poses (at least 6; default 8).
    pub poses: usize,
    /// Range of the plate centre's distance from the camera, metres (default `[2.5, 4.5]`;
    /// within `[0.5, 20]`).
    pub distance_m: [f64; 2],
    /// Largest tilt of the plate away from facing the camera, degrees (default 35).
    pub max_tilt_deg: f64,
    /// Largest roll of the plate about its normal, degrees (default 10).
    pub max_roll_deg: f64,
    /// Time each pose is held, seconds (default 1).
    pub hold_s: f64,
    /// LiDAR frames accumulated per pose (default 5).
    pub lidar_frames_per_pose: u32,
    /// Albedo of the black squares (default 0.05).
    pub black_albedo: f64,
    /// Albedo of the white squares and the border (default 0.85).
    pub white_albedo: f64,
    /// Topic of the session's images in `rigcal simulate`'s recording (default
    /// `/board/image_raw`; the recording's own image topic puts them on it, after the motion).
    pub image_topic: String,
    /// Topic of the session's `CameraInfo` (default `/board/camera_info`).
    pub camera_info_topic: String,
    /// Topic of the session's LiDAR frames (default `/board/lidar`).
    pub lidar_topic: String,
}

impl Default for BoardConfig {
    fn default() -> Self {
        Self {
            squares_x: 13,
            squares_y: 10,
            square_size_m: 0.05,
            border_m: 0.03,
            poses: 8,
            distance_m: [2.5, 4.5],
            max_tilt_deg: 35.0,
            max_roll_deg: 10.0,
            hold_s: 1.0,
            lidar_frames_per_pose: 5,
            black_albedo: 0.05,
            white_albedo: 0.85,
            image_topic: "/board/image_raw".into(),
            camera_info_topic: "/board/camera_info".into(),
            lidar_topic: "/board/lidar".into(),
        }
    }
}

fn bad(field: &str, expected: &str, got: impl std::fmt::Display) -> SimulationError {
    SimulationError::config(format!("board.{field}"), expected, got)
}

impl BoardConfig {
    /// Checks every setting; the error names the first bad one (`board.poses`).
    pub fn validate(&self) -> Result<(), SimulationError> {
        for (name, v) in [("squares_x", self.squares_x), ("squares_y", self.squares_y)] {
            if !(3..=100).contains(&v) {
                return Err(bad(name, "3 to 100 squares", v));
            }
        }
        if !(self.square_size_m.is_finite() && self.square_size_m > 0.001 && self.square_size_m <= 1.0) {
            return Err(bad("square_size_m", "metres in (0.001, 1]", self.square_size_m));
        }
        if !(self.border_m.is_finite() && (0.0..=1.0).contains(&self.border_m)) {
            return Err(bad("border_m", "metres in [0, 1]", self.border_m));
        }
        if !(6..=1000).contains(&self.poses) {
            return Err(bad("poses", "6 to 1000 poses (at least 6 normals)", self.poses));
        }
        let [lo, hi] = self.distance_m;
        if !(lo.is_finite() && hi.is_finite() && 0.5 <= lo && lo <= hi && hi <= 20.0) {
            return Err(bad(
                "distance_m",
                "[min, max] metres with 0.5 ≤ min ≤ max ≤ 20",
                format!("{:?}", self.distance_m),
            ));
        }
        if !(self.max_tilt_deg.is_finite() && (5.0..=70.0).contains(&self.max_tilt_deg)) {
            return Err(bad("max_tilt_deg", "degrees in [5, 70] (the normals must differ)", self.max_tilt_deg));
        }
        if !(self.max_roll_deg.is_finite() && (0.0..=45.0).contains(&self.max_roll_deg)) {
            return Err(bad("max_roll_deg", "degrees in [0, 45]", self.max_roll_deg));
        }
        if !(self.hold_s.is_finite() && self.hold_s > 0.0 && self.hold_s <= 60.0) {
            return Err(bad("hold_s", "seconds in (0, 60]", self.hold_s));
        }
        if !(1..=100).contains(&self.lidar_frames_per_pose) {
            return Err(bad("lidar_frames_per_pose", "1 to 100 frames", self.lidar_frames_per_pose));
        }
        for (name, v) in [("black_albedo", self.black_albedo), ("white_albedo", self.white_albedo)] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(bad(name, "an albedo in [0, 1]", v));
            }
        }
        if self.white_albedo <= self.black_albedo + 0.1 {
            return Err(bad("white_albedo", "at least black_albedo + 0.1 (a visible pattern)", self.white_albedo));
        }
        for (name, t) in [
            ("image_topic", &self.image_topic),
            ("camera_info_topic", &self.camera_info_topic),
            ("lidar_topic", &self.lidar_topic),
        ] {
            if !t.starts_with('/') || t.len() < 2 || t.chars().any(char::is_whitespace) {
                return Err(bad(name, "a ROS topic name such as `/board/lidar`", format!("`{t}`")));
            }
        }
        if self.image_topic == self.lidar_topic || self.camera_info_topic == self.lidar_topic {
            return Err(bad("lidar_topic", "a topic other than the images' and camera infos'", &self.lidar_topic));
        }
        if self.image_topic == self.camera_info_topic {
            return Err(bad("camera_info_topic", "a topic other than the images'", &self.camera_info_topic));
        }
        Ok(())
    }

    /// The inner corners as a [`BoardTarget`] (`squares_y − 1` rows × `squares_x − 1` columns).
    pub fn target(&self) -> Result<BoardTarget, SimulationError> {
        BoardTarget::checkerboard(self.squares_y - 1, self.squares_x - 1, self.square_size_m)
            .map_err(|e| bad("squares_x", "a valid checkerboard", e))
    }

    /// The plate's outline `[x_min, x_max] × [y_min, y_max]` in the board frame (metres).
    pub fn extent(&self) -> ([f64; 2], [f64; 2]) {
        let (s, b) = (self.square_size_m, self.border_m);
        ([-s - b, (self.squares_x - 1) as f64 * s + b], [-s - b, (self.squares_y - 1) as f64 * s + b])
    }

    /// Centre of the inner-corner grid in the board frame.
    pub fn centre(&self) -> Vector3<f64> {
        let s = self.square_size_m;
        Vector3::new((self.squares_x - 2) as f64 * s / 2.0, (self.squares_y - 2) as f64 * s / 2.0, 0.0)
    }

    /// Albedo of the plate at board-frame `(x, y)` (inside the outline).
    pub fn albedo(&self, x: f64, y: f64) -> f64 {
        let s = self.square_size_m;
        let a = (x / s).floor() + 1.0;
        let b = (y / s).floor() + 1.0;
        let inside = a >= 0.0 && b >= 0.0 && a < self.squares_x as f64 && b < self.squares_y as f64;
        if inside && (a + b).rem_euclid(2.0) == 0.0 {
            self.black_albedo
        } else {
            self.white_albedo
        }
    }
}

/// The plate at one world pose (see the module documentation).
#[derive(Clone, Debug)]
pub struct BoardPlate {
    config: BoardConfig,
    /// `T_world_board`.
    pub world_board: SE3,
}

impl BoardPlate {
    /// The plate of `config` at `world_board`.
    pub fn new(config: &BoardConfig, world_board: SE3) -> Self {
        Self { config: config.clone(), world_board }
    }

    /// The plate's hit along `origin + s·direction`, `0 < s ≤ max_range`.
    pub fn cast(&self, origin: &Vector3<f64>, direction: &Vector3<f64>, max_range: f64) -> Option<SurfaceHit> {
        let inv = self.world_board.inverse();
        let o = inv.act(origin);
        let d = inv.rotation.act(direction);
        if d.z.abs() < 1e-12 {
            return None;
        }
        let s = -o.z / d.z;
        if !(s > 1e-9 && s <= max_range) {
            return None;
        }
        let q = o + d * s;
        let ([x0, x1], [y0, y1]) = self.config.extent();
        if q.x < x0 || q.x > x1 || q.y < y0 || q.y > y1 {
            return None;
        }
        let mut normal = self.world_board.rotation.act(&Vector3::z());
        if normal.dot(direction) > 0.0 {
            normal = -normal;
        }
        Some(SurfaceHit {
            distance: s,
            point: origin + direction * s,
            normal,
            albedo: self.config.albedo(q.x, q.y),
            primitive: BOARD_PRIMITIVE,
        })
    }

    /// The plate's four outline corners and centre, world frame.
    pub fn outline_world(&self) -> [Vector3<f64>; 5] {
        let ([x0, x1], [y0, y1]) = self.config.extent();
        let c = Vector3::new((x0 + x1) / 2.0, (y0 + y1) / 2.0, 0.0);
        [Vector3::new(x0, y0, 0.0), Vector3::new(x1, y0, 0.0), Vector3::new(x1, y1, 0.0), Vector3::new(x0, y1, 0.0), c]
            .map(|p| self.world_board.act(&p))
    }
}

/// A scene with the plate in it (the nearer hit wins).
pub struct BoardScene<'a> {
    /// The scene.
    pub scene: &'a dyn RayCaster,
    /// The plate.
    pub plate: &'a BoardPlate,
}

impl RayCaster for BoardScene<'_> {
    fn cast(&self, origin: &Vector3<f64>, direction: &Vector3<f64>, max_range: f64) -> Option<SurfaceHit> {
        let board = self.plate.cast(origin, direction, max_range);
        let range = board.map_or(max_range, |h| h.distance);
        match self.scene.cast(origin, direction, range) {
            Some(h) if board.is_none_or(|b| h.distance < b.distance) => Some(h),
            _ => board,
        }
    }
}

/// One board pose of the session.
#[derive(Clone, Debug)]
pub struct BoardView {
    /// Start of the hold, LiDAR clock (s).
    pub start_s: f64,
    /// True `T_camera_board`.
    pub camera_board: SE3,
    /// True `T_lidar_board`.
    pub lidar_board: SE3,
    /// The camera image (stamp on the camera clock).
    pub image: RenderedImage,
    /// The accumulated LiDAR points (LiDAR frame, metres).
    pub points: Vec<Vector3<f64>>,
    /// Whether each point is a return from the plate (truth, for tests).
    pub on_board: Vec<bool>,
    /// The LiDAR frames accumulated into `points`, in order (stamps on the LiDAR clock).
    pub frames: Vec<LidarFrame>,
}

/// The whole target-based session.
#[derive(Clone, Debug)]
pub struct BoardSession {
    /// The board.
    pub config: BoardConfig,
    /// Its inner corners.
    pub target: BoardTarget,
    /// `T_world_camera` of the still rig.
    pub world_camera: SE3,
    /// The views, one per pose.
    pub views: Vec<BoardView>,
}

/// The camera-frame board poses of the session (see the module documentation); `world_camera`
/// and `world_lidar` are the still rig's sensor poses, used for the visibility test.
pub fn board_poses(
    config: &BoardConfig,
    scene: &dyn RayCaster,
    camera: &CameraModel,
    image_size: (u32, u32),
    world_camera: &SE3,
    world_lidar: &SE3,
    seed: u64,
) -> Result<Vec<SE3>, SimulationError> {
    config.validate()?;
    let target = config.target()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(11);
    let n = config.poses;
    let phase: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    // Distances: evenly spread, visited in a shuffled order.
    let mut slots: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        slots.swap(i, rng.random_range(0..=i));
    }
    let [d_lo, d_hi] = config.distance_m;
    let centre = config.centre();
    let (w, h) = (f64::from(image_size.0), f64::from(image_size.1));
    let mut poses = Vec::with_capacity(n);
    for (k, &slot_k) in slots.iter().enumerate() {
        let mut found = None;
        for _ in 0..MAX_POSE_TRIES {
            let slot = (slot_k as f64 + rng.random_range(0.25..0.75)) / n as f64;
            let d = d_lo + (d_hi - d_lo) * slot;
            let angle = std::f64::consts::TAU * k as f64 / n as f64 + phase;
            let tilt = config.max_tilt_deg.to_radians() * rng.random_range(0.5..1.0);
            let roll = config.max_roll_deg.to_radians() * rng.random_range(-1.0..1.0);
            let axis = Vector3::new(angle.cos(), angle.sin(), 0.0);
            let r = SO3::exp(&(axis * tilt)).compose(&SO3::exp(&Vector3::new(0.0, 0.0, roll)));
            let bearing = Vector3::new(rng.random_range(-0.08..0.08), rng.random_range(-0.03..0.03), 1.0).normalize();
            let pos = bearing * d;
            let pose = SE3::new(r, pos - r.act(&centre));
            if visible(config, &target, scene, camera, (w, h), world_camera, world_lidar, &pose) {
                found = Some(pose);
                break;
            }
        }
        poses.push(found.ok_or_else(|| {
            bad(
                "distance_m",
                "a free view of the board from the rig's start pose (the scene hides it or it leaves the image)",
                format!("pose {k}: no visible placement in {MAX_POSE_TRIES} draws"),
            )
        })?);
    }
    Ok(poses)
}

#[allow(clippy::too_many_arguments)]
fn visible(
    config: &BoardConfig,
    target: &BoardTarget,
    scene: &dyn RayCaster,
    camera: &CameraModel,
    (w, h): (f64, f64),
    world_camera: &SE3,
    world_lidar: &SE3,
    camera_board: &SE3,
) -> bool {
    for p in target.points() {
        match camera.project_point(&camera_board.act(p)) {
            Ok(uv) => {
                let m = IMAGE_MARGIN_PX;
                if uv.x < m || uv.y < m || uv.x > w - 1.0 - m || uv.y > h - 1.0 - m {
                    return false;
                }
            }
            Err(_) => return false,
        }
    }
    let plate = BoardPlate::new(config, world_camera.compose(camera_board));
    for origin in [world_camera.translation, world_lidar.translation] {
        for q in plate.outline_world() {
            let v = q - origin;
            let dist = v.norm();
            if let Some(hit) = scene.cast(&origin, &(v / dist), dist + 0.05) {
                if hit.distance < dist + 0.02 {
                    return false;
                }
            }
        }
    }
    true
}

/// Simulates the session (see the module documentation): the rig still at `world_imu`
/// (`T_world_imu`, from the motion's start `t0_s`), `imu_lidar` / `lidar_camera` its
/// extrinsics, `time_offset_s` the camera clock's offset.
#[allow(clippy::too_many_arguments)]
pub fn simulate_board_session(
    config: &BoardConfig,
    scene: &dyn RayCaster,
    camera: &CameraRenderer,
    lidar: &LidarModel,
    world_imu: &SE3,
    imu_lidar: &SE3,
    lidar_camera: &SE3,
    t0_s: f64,
    time_offset_s: f64,
    seed: u64,
) -> Result<BoardSession, SimulationError> {
    let world_lidar = world_imu.compose(imu_lidar);
    let world_camera = world_lidar.compose(lidar_camera);
    let poses = board_poses(
        config,
        scene,
        camera.model(),
        (camera.width(), camera.height()),
        &world_camera,
        &world_lidar,
        seed,
    )?;
    let mut image_rng = ChaCha8Rng::seed_from_u64(seed);
    image_rng.set_stream(12);
    let mut scan_rng = ChaCha8Rng::seed_from_u64(seed);
    scan_rng.set_stream(13);
    let period = lidar.frame_period_s();
    if f64::from(config.lidar_frames_per_pose) * period > config.hold_s + 1e-9 {
        return Err(bad(
            "lidar_frames_per_pose",
            "frames that fit in the hold (lidar_frames_per_pose / rate_hz ≤ hold_s)",
            format!("{} frames of {period} s in {} s", config.lidar_frames_per_pose, config.hold_s),
        ));
    }
    let mut views = Vec::with_capacity(poses.len());
    let mut frame_index = 0u64;
    for (k, camera_board) in poses.into_iter().enumerate() {
        let start_s = t0_s + k as f64 * config.hold_s;
        let plate = BoardPlate::new(config, world_camera.compose(&camera_board));
        let with_board = BoardScene { scene, plate: &plate };
        let stamp_camera = start_s + config.hold_s / 2.0 - time_offset_s;
        let image = camera.render(&with_board, &|_| world_camera, stamp_camera, &mut image_rng);
        let mut points = Vec::new();
        let mut on_board = Vec::new();
        let lidar_board = lidar_camera.compose(&camera_board);
        let normal = lidar_board.rotation.act(&Vector3::z());
        let offset = normal.dot(&lidar_board.translation);
        let mut frames = Vec::with_capacity(config.lidar_frames_per_pose as usize);
        // The frames are centred on the hold's middle (the image's time), so that a window of
        // ±hold/2 round an image holds its pose's frames and no other's.
        let first = start_s + (config.hold_s - f64::from(config.lidar_frames_per_pose) * period).max(0.0) / 2.0;
        for f in 0..config.lidar_frames_per_pose {
            let frame_start = first + f as f64 * period;
            let frame = lidar.scan(&with_board, frame_index, frame_start, &|_| world_lidar, &mut scan_rng);
            frame_index += 1;
            for p in &frame.points {
                let p = p.cast::<f64>();
                // A return on the plate lies on its plane within the range noise, and its
                // ray meets the plate.
                let dir = p.normalize();
                let on = plate.cast(&world_lidar.translation, &world_lidar.rotation.act(&dir), 1e3).is_some()
                    && (normal.dot(&p) - offset).abs() < 0.2;
                points.push(p);
                on_board.push(on);
            }
            frames.push(frame);
        }
        views.push(BoardView { start_s, camera_board, lidar_board, image, points, on_board, frames });
    }
    Ok(BoardSession { config: config.clone(), target: config.target()?, world_camera, views })
}

/// Pause between the end of the motion and the board session's first pose (seconds): the rig
/// comes to rest.
pub const SESSION_PAUSE_S: f64 = 1.0;

impl super::rig::Rig {
    /// The target-based session of the config's `[board]` (`None` without one): the rig still at
    /// its pose at the end of the motion, the poses held from `duration_s + SESSION_PAUSE_S` on.
    pub fn board_session(&self) -> Result<Option<BoardSession>, SimulationError> {
        let Some(board) = &self.config.board else { return Ok(None) };
        let end = self.config.duration_s;
        simulate_board_session(
            board,
            &self.scene,
            &self.camera,
            &self.lidar,
            &self.motion.pose(end),
            &self.imu_lidar,
            &self.lidar_camera,
            end + SESSION_PAUSE_S,
            self.config.visual_odometry.time_offset_s,
            self.config.seed,
        )
        .map(Some)
    }
}
