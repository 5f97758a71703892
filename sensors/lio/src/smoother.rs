//! The sliding-window smoother of the LIO (the odometry's back end): the states of the last `N`
//! LiDAR frames on the engine, solved by its Levenberg–Marquardt, the oldest frame marginalized
//! into a [`MarginalPrior`] (Schur complement) when it leaves the window.
//!
//! # Variables (per frame `k`, at its reference time `t_e`)
//!
//! * `x_k = T_world_imu` ([`SE3`], right perturbation `T ← T Exp([ω; ρ])`, so the world position
//!   error is `R ρ`),
//! * `v_k`: world velocity of the IMU origin (`VectorVariable(3)`, m/s),
//! * `b_k = [b_a; b_g]` (`VectorVariable(6)`, m/s², rad/s).
//!
//! # Factors in the window
//!
//! * between consecutive frames `i = k − 1`, `j = k`: the preintegrated IMU factor
//!   ([`ImuFactor`] on `(x_i, v_i, x_j, v_j, b_i)`, residual `[r_ΔR; r_Δv; r_Δp]`, see
//!   [`rigcal_factors::imu_factor`]), integrated with the same midpoint measurements as the
//!   filter's propagation ([`super::imu_propagation`]) from the bias estimate of `b_i` when
//!   frame `j` arrives, and the bias random walk `b_j − b_i` ([`ImuBiasRandomWalk`], covariance
//!   `diag(σ_ba² Δt I, σ_bg² Δt I)`);
//! * per frame: point-to-plane scan-to-map registration ([`IcpPointToPlaneFactor`] on `x_k`):
//!   the deskewed, downsampled points `p_i` (m, IMU frame at `t_e`), each paired with the local
//!   plane `(n_i, c_i)` of the front end's map at `w_i = x_k p_i`,
//!   `e_i = n_iᵀ(x_k p_i − c_i)` (m, noise `σ` = [`super::LioOptions::point_sigma`], Huber
//!   kernel `k σ` per row, residuals above `max_residual` at association time dropped);
//! * on the very first frame, a Gaussian prior from the front end's initial state covariance
//!   (pose, velocity and bias blocks; their cross-covariances are dropped);
//! * once a frame has been marginalized, the [`MarginalPrior`] on the Markov blanket of the
//!   eliminated frame (the next frame's `x, v, b`).
//!
//! # Per frame
//!
//! 1. The new frame enters at the filter's posterior (the initial guess), with its IMU factor
//!    and bias random walk to the previous frame.
//! 2. Up to `max_associations` times: associate the **newest** frame's points against the
//!    current map at its current estimate, build the window's graph and run LM
//!    (`max_solver_iterations`); stop when the newest pose moved by less than `2 cm` (rotation
//!    counted at a 10 m lever arm, as the filter) since the association. Older frames keep the
//!    correspondences of their last association: their own points are in the map by then (the
//!    map is built at the smoothed newest pose), and associating them again would match each
//!    frame with itself and pull it back to where it was inserted.
//! 3. If the window holds more than `N` frames, the joint marginal covariance of the oldest
//!    frame's `(x, v, b)` is taken from the solved window (the per-pose covariance of the output
//!    trajectory), then the frame is eliminated with
//!    [`rigcal_engine::marginalization::marginalize`] (all factors touching it — its ICP factor,
//!    its IMU and bias factors to the next frame, the previous marginal prior or the first-frame
//!    prior — become one prior on the next frame's `(x, v, b)`).
//!
//! # First-estimate Jacobians
//!
//! The marginal prior is linearized exactly once, at the estimates `x̄` of the blanket variables
//! at marginalization: `e(x) = S Δ(x) + e₀` with `Δ(x) = x̄ ⊟ x` (local coordinates about `x̄`)
//! and `S`, `e₀`, `x̄` stored in the prior and never recomputed, however far the later solves
//! move those variables. So the information the eliminated frames contributed keeps the
//! linearization point of its first estimate (`H* = SᵀS` in the tangent space at `x̄`); the
//! prior's Jacobian `S Jr⁻¹(Δ)` is the exact derivative of that fixed residual. Not done: the
//! other factors on a blanket variable (its IMU, bias and ICP factors) are re-linearized at the
//! current estimate by every LM iteration, not held at `x̄` as full FEJ (Huang et al.) would; so
//! the unobservable directions (global position, yaw) can gain a little spurious information
//! when the blanket variables move after marginalization. With the window's first-frame prior
//! and the map anchoring position and yaw, this did not show in the tests.
//!
//! # Output
//!
//! [`SmootherStep`]: the current estimates of every frame in the window (so the caller can move
//! the map and the filter to the newest one) and, for the frame that left the window, its final
//! state with the joint `(x, v, b)` marginal covariance, converted to the filter's error state
//! `[δθ; δp; δv; δb_a; δb_g]` (`δp = R ρ`). Frames still in the window at the end of a run have
//! smoothed states but no smoother covariance ([`Smoother::window_covariances`] computes it).

use super::error::LioError;
use super::imu_propagation::{block, measurement_at, ImuNoise, LioState, Matrix15};
use super::local_map::LocalMap;
use nalgebra::{DMatrix, Matrix3, Matrix6, Vector3, Vector6};
use rigcal_engine::marginalization::marginalize;
use rigcal_engine::{
    EngineError, FactorGraph, Key, MarginalPrior, NoiseModel, Optimizer, RobustKernel, SolverOptions, Values,
    VariablePrior, VectorVariable, SE3, SO3,
};
use rigcal_factors::icp_point_to_plane::{IcpPointToPlaneFactor, PlaneCorrespondence};
use rigcal_factors::{ImuBiasRandomWalk, ImuFactor, ImuParams, PreintegratedImu};
use rigcal_io::ImuSample;

/// An association moving the newest pose by more than this (m) is followed by another one.
const REASSOCIATE_STEP_M: f64 = 0.02;
/// Lever arm (m) that turns a rotation step into a point displacement for that test.
const REASSOCIATE_LEVER_M: f64 = 10.0;

/// Options of the [`Smoother`] (`smoother = { window = N, … }` of the LIO settings).
#[derive(Clone, Debug, PartialEq)]
pub struct SmootherOptions {
    /// Frames in the window `N` (≥ 2).
    pub window: usize,
    /// Most associations (of the newest frame) per frame (≥ 1).
    pub max_associations: usize,
    /// Most LM iterations per association (≥ 1).
    pub max_solver_iterations: usize,
    /// Integration noise of the preintegration (GTSAM's `integrationCovariance = σ² I`),
    /// m/s/√Hz.
    pub integration_sigma: f64,
    /// Keep every frame's factor data and final state ([`Smoother::batch_problem`]); memory
    /// grows with the run, for tests and comparisons only.
    pub keep_history: bool,
}

impl Default for SmootherOptions {
    fn default() -> Self {
        Self {
            window: 10,
            max_associations: 3,
            max_solver_iterations: 10,
            integration_sigma: 1e-4,
            keep_history: false,
        }
    }
}

impl SmootherOptions {
    /// Checks the ranges of the options.
    pub fn validate(&self) -> Result<(), LioError> {
        let at_least = |name: &'static str, v: usize, min: usize| {
            if v >= min {
                Ok(())
            } else {
                Err(LioError::InvalidOption {
                    name,
                    expected: if min == 2 { "≥ 2" } else { "≥ 1" },
                    value: v.to_string(),
                })
            }
        };
        at_least("smoother.window", self.window, 2)?;
        at_least("smoother.max_associations", self.max_associations, 1)?;
        at_least("smoother.max_solver_iterations", self.max_solver_iterations, 1)?;
        if !(self.integration_sigma.is_finite() && self.integration_sigma >= 0.0) {
            return Err(LioError::InvalidOption {
                name: "smoother.integration_sigma",
                expected: "finite and ≥ 0",
                value: self.integration_sigma.to_string(),
            });
        }
        Ok(())
    }
}

/// Registration settings the smoother shares with the filter (see [`super::LioOptions`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegistrationSettings {
    /// Noise `σ` of one point-to-plane residual, m.
    pub point_sigma: f64,
    /// Huber threshold, in units of `σ`.
    pub huber_k: f64,
    /// Residuals above this at association time are not used, m.
    pub max_residual: f64,
    /// Fewer correspondences than this: the frame gets no registration factor.
    pub min_correspondences: usize,
}

/// The fixed data of one frame's factors (everything but its correspondences is set when the
/// frame enters; the correspondences are final once a newer frame arrived).
#[derive(Clone, Debug)]
pub struct FrameRecord {
    /// Index of the frame (0, 1, …, in order of arrival).
    pub index: u64,
    /// Reference time `t_e`, s.
    pub stamp_s: f64,
    /// IMU preintegration from the previous frame (`None` for the first frame).
    pub preintegrated: Option<PreintegratedImu>,
    /// The point-to-plane correspondences (IMU frame points, world planes).
    pub correspondences: Vec<PlaneCorrespondence>,
}

#[derive(Clone, Debug)]
struct WindowFrame {
    record: FrameRecord,
    state: LioState,
    /// Deskewed, downsampled points (IMU frame at `t_e`), kept while the frame is the newest.
    scan: Vec<Vector3<f64>>,
}

/// A frame that left the window, with its final (smoothed) state.
#[derive(Clone, Debug, PartialEq)]
pub struct FinalizedFrame {
    /// Index of the frame.
    pub index: u64,
    /// Its state.
    pub state: LioState,
    /// Joint marginal covariance of `(x, v, b)` in the window when it left, in the filter's
    /// error state `[δθ; δp; δv; δb_a; δb_g]`.
    pub state_covariance: Matrix15,
    /// Covariance of `T_world_imu`, `[ω; ρ]` right perturbation (rad², m²).
    pub pose_covariance: Matrix6<f64>,
}

/// What one [`Smoother::add_frame`] produced.
#[derive(Clone, Debug)]
pub struct SmootherStep {
    /// `(index, state)` of every frame in the window after the solve, oldest first.
    pub window: Vec<(u64, LioState)>,
    /// The frame that left the window, if any.
    pub finalized: Option<FinalizedFrame>,
    /// Correspondences of the newest frame's last association.
    pub correspondences: usize,
    /// LM iterations over all associations.
    pub solver_iterations: usize,
}

/// The first frame's Gaussian prior (pose `[ω; ρ]`, velocity, bias covariances).
#[derive(Clone, Debug)]
struct FirstPrior {
    index: u64,
    state: LioState,
    pose: Matrix6<f64>,
    velocity: Matrix3<f64>,
    bias: Matrix6<f64>,
}

/// The sliding-window smoother (see the module documentation).
#[derive(Clone, Debug)]
pub struct Smoother {
    options: SmootherOptions,
    registration: RegistrationSettings,
    noise: ImuNoise,
    max_imu_gap_s: f64,
    window: Vec<WindowFrame>,
    prior: Option<MarginalPrior>,
    first_prior: Option<FirstPrior>,
    /// The first-frame prior, kept for [`Smoother::batch_problem`].
    first_prior_spec: Option<FirstPrior>,
    next_index: u64,
    marginalized: usize,
    /// Factor data and final state of the frames that left the window (`keep_history`).
    history: Vec<(FrameRecord, LioState)>,
}

/// Key of the pose of frame `k`.
pub fn pose_key(k: u64) -> Key {
    Key::symbol('x', k)
}
/// Key of the velocity of frame `k`.
pub fn velocity_key(k: u64) -> Key {
    Key::symbol('v', k)
}
/// Key of the bias of frame `k`.
pub fn bias_key(k: u64) -> Key {
    Key::symbol('b', k)
}

fn engine_error(stamp_s: f64, what: &str, e: impl std::fmt::Display) -> LioError {
    LioError::Smoother { stamp_s, reason: format!("{what}: {e}") }
}

/// `diag(I, R, I, I, I)`: engine tangent `[ω; ρ; δv; δb]` → filter error state (`δp = R ρ`).
fn to_filter_frame(rotation: &SO3) -> Matrix15 {
    let mut g = Matrix15::identity();
    g.fixed_view_mut::<3, 3>(block::POS, block::POS).copy_from(&rotation.matrix());
    g
}

/// Inserts frame `k`'s state into `values`.
fn insert_state(values: &mut Values, k: u64, s: &LioState) {
    values.insert_or_assign_boxed(pose_key(k), Box::new(s.pose()));
    values.insert_or_assign_boxed(velocity_key(k), Box::new(VectorVariable::from_slice(s.velocity.as_slice())));
    let b = [s.bias_acc.x, s.bias_acc.y, s.bias_acc.z, s.bias_gyro.x, s.bias_gyro.y, s.bias_gyro.z];
    values.insert_or_assign_boxed(bias_key(k), Box::new(VectorVariable::from_slice(&b)));
}

/// Frame `k`'s state from `values` (`None` if a variable is missing or of the wrong type).
fn read_state(values: &Values, k: u64) -> Option<LioState> {
    let pose = values.get::<SE3>(pose_key(k))?;
    let v = values.get::<VectorVariable>(velocity_key(k))?;
    let b = values.get::<VectorVariable>(bias_key(k))?;
    if v.0.len() != 3 || b.0.len() != 6 {
        return None;
    }
    Some(LioState {
        rotation: pose.rotation,
        position: pose.translation,
        velocity: Vector3::new(v.0[0], v.0[1], v.0[2]),
        bias_acc: Vector3::new(b.0[0], b.0[1], b.0[2]),
        bias_gyro: Vector3::new(b.0[3], b.0[4], b.0[5]),
    })
}

impl Smoother {
    /// A smoother with `options`, the filter's registration settings and IMU noise, and the
    /// longest IMU gap bridged (s).
    pub fn new(
        options: SmootherOptions,
        registration: RegistrationSettings,
        noise: ImuNoise,
        max_imu_gap_s: f64,
    ) -> Result<Self, LioError> {
        options.validate()?;
        Ok(Self {
            options,
            registration,
            noise,
            max_imu_gap_s,
            window: Vec::new(),
            prior: None,
            first_prior: None,
            first_prior_spec: None,
            next_index: 0,
            marginalized: 0,
            history: Vec::new(),
        })
    }

    /// The options.
    pub fn options(&self) -> &SmootherOptions {
        &self.options
    }

    /// Frames marginalized so far.
    pub fn marginalized(&self) -> usize {
        self.marginalized
    }

    /// The current marginal prior (after the first marginalization).
    pub fn marginal_prior(&self) -> Option<&MarginalPrior> {
        self.prior.as_ref()
    }

    /// The full batch problem over the same factors as the smoother used (every frame's IMU,
    /// bias and registration factors and the first-frame prior, no marginalization), with the
    /// smoother's estimates as values (final ones for the frames that left the window). Needs
    /// [`SmootherOptions::keep_history`] (otherwise `None`).
    pub fn batch_problem(&self) -> Option<Result<(FactorGraph, Values), LioError>> {
        if !self.options.keep_history {
            return None;
        }
        let stamp = self.window.last().map_or(0.0, |f| f.record.stamp_s);
        let build = || -> Result<(FactorGraph, Values), LioError> {
            let mut graph = FactorGraph::new();
            let mut values = Values::new();
            let frames =
                self.history.iter().map(|(r, s)| (r, s)).chain(self.window.iter().map(|f| (&f.record, &f.state)));
            for (record, state) in frames {
                insert_state(&mut values, record.index, state);
                add_frame_factors(&mut graph, record, true, &self.registration, &self.noise, stamp)?;
            }
            let first = self
                .history
                .first()
                .map(|(r, s)| (r.index, *s))
                .or(self.window.first().map(|f| (f.record.index, f.state)));
            let fp =
                self.first_prior_spec.as_ref().ok_or_else(|| engine_error(stamp, "batch", "no first-frame prior"))?;
            if first.map(|(k, _)| k) != Some(fp.index) {
                return Err(engine_error(stamp, "batch", "history does not start at the first frame"));
            }
            add_first_prior(&mut graph, fp, stamp)?;
            Ok((graph, values))
        };
        Some(build())
    }

    /// `(index, state)` of the frames in the window, oldest first.
    pub fn window_states(&self) -> Vec<(u64, LioState)> {
        self.window.iter().map(|f| (f.record.index, f.state)).collect()
    }

    /// Adds a frame at reference time `stamp_s` with the filter's posterior `state` as initial
    /// guess, its deskewed downsampled `scan` (IMU frame at `stamp_s`), the time-sorted IMU
    /// `samples` covering the interval from the previous frame, and the front end's `map`
    /// (without this frame's points). The first frame also needs the state covariance
    /// `covariance` (filter error state) for its prior. Solves the window and marginalizes the
    /// oldest frame if the window is full. On error the smoother is unchanged.
    pub fn add_frame(
        &mut self,
        stamp_s: f64,
        state: &LioState,
        covariance: &Matrix15,
        scan: Vec<Vector3<f64>>,
        samples: &[ImuSample],
        map: &LocalMap,
    ) -> Result<SmootherStep, LioError> {
        let index = self.next_index;
        let preintegrated = match self.window.last() {
            Some(prev) => {
                if stamp_s <= prev.record.stamp_s {
                    return Err(LioError::NonMonotonicScan { previous_s: prev.record.stamp_s, stamp_s });
                }
                Some(self.preintegrate(&prev.state, (prev.record.stamp_s, stamp_s), samples)?)
            }
            None => None,
        };
        let mut trial = self.clone();
        if preintegrated.is_none() && trial.first_prior.is_none() && trial.prior.is_none() {
            trial.first_prior = Some(first_prior(index, state, covariance));
            trial.first_prior_spec = trial.first_prior.clone();
        }
        // The previous newest frame's correspondences are final now.
        trial.window.push(WindowFrame {
            record: FrameRecord { index, stamp_s, preintegrated, correspondences: Vec::new() },
            state: *state,
            scan,
        });
        if let Some(prev) = trial.window.iter_mut().rev().nth(1) {
            prev.scan = Vec::new();
        }
        let (correspondences, solver_iterations, covariance) = trial.solve(map, stamp_s)?;
        let finalized = match covariance {
            Some(cov) => Some(trial.marginalize_oldest(cov, stamp_s)?),
            None => None,
        };
        trial.next_index += 1;
        *self = trial;
        Ok(SmootherStep { window: self.window_states(), finalized, correspondences, solver_iterations })
    }

    /// Marginal covariances (filter error state) of the frames still in the window.
    pub fn window_covariances(&self) -> Result<Vec<(u64, Matrix15)>, LioError> {
        let stamp = self.window.last().map_or(0.0, |f| f.record.stamp_s);
        let (graph, values) = self.window_graph(stamp)?;
        let mut opt = Optimizer::new(&graph, &values, &[], self.solver_options())
            .map_err(|e| engine_error(stamp, "window problem", e))?;
        let mut out = Vec::with_capacity(self.window.len());
        for f in &self.window {
            let cov = joint_covariance(&mut opt, f.record.index, &f.state, stamp)?;
            out.push((f.record.index, cov));
        }
        Ok(out)
    }

    fn solver_options(&self) -> SolverOptions {
        SolverOptions { max_iterations: self.options.max_solver_iterations, threads: 1, ..Default::default() }
    }

    /// The preintegration from `from` (state of the previous frame) over `interval`, with the
    /// filter's midpoint measurements (steps end at every sample stamp and at the interval's end).
    fn preintegrate(
        &self,
        from: &LioState,
        interval: (f64, f64),
        samples: &[ImuSample],
    ) -> Result<PreintegratedImu, LioError> {
        let (t0, t1) = interval;
        let params = ImuParams {
            gravity: self.noise.gravity,
            accel_noise_density: self.noise.accel_noise_density,
            gyro_noise_density: self.noise.gyro_noise_density,
            integration_sigma: self.options.integration_sigma,
        };
        let bias = Vector6::new(
            from.bias_acc.x,
            from.bias_acc.y,
            from.bias_acc.z,
            from.bias_gyro.x,
            from.bias_gyro.y,
            from.bias_gyro.z,
        );
        let mut pim = PreintegratedImu::new(params, bias).map_err(|e| engine_error(t1, "preintegration", e))?;
        let first = samples.partition_point(|s| s.stamp < t0 - self.max_imu_gap_s);
        let end = samples.partition_point(|s| s.stamp <= t1);
        if first >= end {
            return Err(LioError::NoImu { from_s: t0, to_s: t1, last_s: samples.last().map(|s| s.stamp) });
        }
        let interp = &samples[first..(end + 1).min(samples.len())];
        let used = &samples[first..end];
        let mut t = t0;
        let mut k = used.partition_point(|s| s.stamp <= t0);
        while t < t1 {
            let next = if k < used.len() { used[k].stamp.min(t1) } else { t1 };
            k += 1;
            let dt = next - t;
            if dt > 1e-12 {
                let (acc, gyro) = measurement_at(interp, t + 0.5 * dt);
                pim.integrate(&acc, &gyro, dt).map_err(|e| engine_error(t1, "preintegration", e))?;
            }
            t = next;
        }
        if pim.samples() == 0 {
            return Err(LioError::NoImu { from_s: t0, to_s: t1, last_s: samples.last().map(|s| s.stamp) });
        }
        Ok(pim)
    }

    /// The newest frame's correspondences at its current estimate.
    fn associate_newest(&mut self, map: &LocalMap) {
        let reg = self.registration;
        let Some(newest) = self.window.last_mut() else { return };
        newest.record.correspondences.clear();
        if map.is_empty() {
            return;
        }
        let r = newest.state.rotation.matrix();
        for p in &newest.scan {
            let w = r * p + newest.state.position;
            let Some(plane) = map.plane(&w) else { continue };
            if plane.normal.dot(&(w - plane.point)).abs() > reg.max_residual {
                continue;
            }
            newest.record.correspondences.push(PlaneCorrespondence {
                point: *p,
                target: plane.point,
                normal: plane.normal,
            });
        }
        if newest.record.correspondences.len() < reg.min_correspondences {
            newest.record.correspondences.clear();
        }
    }

    /// The window's graph and values (see the module documentation).
    fn window_graph(&self, stamp_s: f64) -> Result<(FactorGraph, Values), LioError> {
        let mut graph = FactorGraph::new();
        let mut values = Values::new();
        for f in &self.window {
            insert_state(&mut values, f.record.index, &f.state);
        }
        if let Some(p) = &self.prior {
            graph.add(p.clone());
        }
        if let Some(fp) = &self.first_prior {
            if self.window.first().is_some_and(|f| f.record.index == fp.index) {
                add_first_prior(&mut graph, fp, stamp_s)?;
            }
        }
        // The oldest frame's IMU and bias factors to its predecessor went into the marginal prior.
        for (i, f) in self.window.iter().enumerate() {
            add_frame_factors(&mut graph, &f.record, i > 0, &self.registration, &self.noise, stamp_s)?;
        }
        Ok((graph, values))
    }

    /// Step 2 of the module documentation. Returns the newest frame's correspondences, the LM
    /// iterations and, when the window is over-full, the oldest frame's joint covariance.
    fn solve(&mut self, map: &LocalMap, stamp_s: f64) -> Result<(usize, usize, Option<Matrix15>), LioError> {
        let mut iterations = 0;
        let over_full = self.window.len() > self.options.window;
        for round in 0..self.options.max_associations {
            let before = self.window.last().map(|f| f.state).ok_or_else(|| engine_error(stamp_s, "window", "empty"))?;
            self.associate_newest(map);
            let (graph, values) = self.window_graph(stamp_s)?;
            let mut opt = Optimizer::new(&graph, &values, &[], self.solver_options())
                .map_err(|e| engine_error(stamp_s, "window problem", e))?;
            iterations += opt.run().map_err(|e| engine_error(stamp_s, "window solve", e))?.iterations;
            let solved = opt.values();
            for f in &mut self.window {
                f.state = read_state(&solved, f.record.index)
                    .ok_or_else(|| engine_error(stamp_s, "window solve", "a state is missing"))?;
            }
            let after = self.window.last().map(|f| f.state).ok_or_else(|| engine_error(stamp_s, "window", "empty"))?;
            let rot = (before.rotation.inverse().compose(&after.rotation)).log().norm();
            let pos = (after.position - before.position).norm();
            let last_round = round + 1 == self.options.max_associations
                || pos + rot * REASSOCIATE_LEVER_M <= REASSOCIATE_STEP_M
                || map.is_empty();
            if last_round {
                let covariance = if over_full {
                    let oldest = &self.window[0];
                    Some(joint_covariance(&mut opt, oldest.record.index, &oldest.state, stamp_s)?)
                } else {
                    None
                };
                let n = self.window.last().map_or(0, |f| f.record.correspondences.len());
                return Ok((n, iterations, covariance));
            }
        }
        Err(engine_error(stamp_s, "window solve", "no association round ran (max_associations is 0)"))
    }

    /// Step 3 of the module documentation.
    fn marginalize_oldest(&mut self, state_covariance: Matrix15, stamp_s: f64) -> Result<FinalizedFrame, LioError> {
        let (graph, values) = self.window_graph(stamp_s)?;
        let oldest = self.window[0].clone();
        let k = oldest.record.index;
        let m = marginalize(&graph, &values, &[pose_key(k), velocity_key(k), bias_key(k)], &[])
            .map_err(|e| engine_error(stamp_s, "marginalization", e))?;
        self.prior = m.prior;
        if self.first_prior.as_ref().is_some_and(|p| p.index == k) {
            self.first_prior = None;
        }
        self.window.remove(0);
        self.marginalized += 1;
        if self.options.keep_history {
            self.history.push((oldest.record.clone(), oldest.state));
        }
        let g = to_filter_frame(&oldest.state.rotation);
        let ginv = g.try_inverse().unwrap_or_else(Matrix15::identity);
        let engine_cov = ginv * state_covariance * ginv.transpose();
        Ok(FinalizedFrame {
            index: k,
            state: oldest.state,
            state_covariance,
            pose_covariance: engine_cov.fixed_view::<6, 6>(0, 0).into_owned(),
        })
    }
}

fn first_prior(index: u64, state: &LioState, covariance: &Matrix15) -> FirstPrior {
    // Filter error state → engine tangent: ρ = Rᵀ δp.
    let g = to_filter_frame(&state.rotation);
    let gi = g.transpose(); // orthogonal
    let c = gi * covariance * gi.transpose();
    FirstPrior {
        index,
        state: *state,
        pose: c.fixed_view::<6, 6>(0, 0).into_owned(),
        velocity: c.fixed_view::<3, 3>(block::VEL, block::VEL).into_owned(),
        bias: c.fixed_view::<6, 6>(block::BA, block::BA).into_owned(),
    }
}

fn noise_of<const D: usize>(c: &nalgebra::SMatrix<f64, D, D>, stamp_s: f64) -> Result<NoiseModel, LioError> {
    let m = DMatrix::from_fn(D, D, |r, k| 0.5 * (c[(r, k)] + c[(k, r)]));
    NoiseModel::from_covariance(&m).map_err(|e| engine_error(stamp_s, "first-frame prior", e))
}

fn add_first_prior(graph: &mut FactorGraph, fp: &FirstPrior, stamp_s: f64) -> Result<(), LioError> {
    let s = &fp.state;
    let bias = [s.bias_acc.x, s.bias_acc.y, s.bias_acc.z, s.bias_gyro.x, s.bias_gyro.y, s.bias_gyro.z];
    let priors = [
        VariablePrior::new(pose_key(fp.index), Box::new(s.pose()), noise_of(&fp.pose, stamp_s)?),
        VariablePrior::new(
            velocity_key(fp.index),
            Box::new(VectorVariable::from_slice(s.velocity.as_slice())),
            noise_of(&fp.velocity, stamp_s)?,
        ),
        VariablePrior::new(
            bias_key(fp.index),
            Box::new(VectorVariable::from_slice(&bias)),
            noise_of(&fp.bias, stamp_s)?,
        ),
    ];
    for p in priors {
        graph.add(p.map_err(|e| engine_error(stamp_s, "first-frame prior", e))?);
    }
    Ok(())
}

/// The factors of one frame: IMU and bias random walk from the previous frame (if any and
/// `with_imu`), and its registration factor (if it has correspondences).
pub fn add_frame_factors(
    graph: &mut FactorGraph,
    record: &FrameRecord,
    with_imu: bool,
    registration: &RegistrationSettings,
    noise: &ImuNoise,
    stamp_s: f64,
) -> Result<(), LioError> {
    let k = record.index;
    if let Some(pim) = record.preintegrated.as_ref().filter(|_| with_imu) {
        let i = k.checked_sub(1).ok_or_else(|| engine_error(stamp_s, "IMU factor", "frame 0 has a predecessor"))?;
        let dt = pim.delta_t();
        graph.add(
            ImuFactor::new(pose_key(i), velocity_key(i), pose_key(k), velocity_key(k), bias_key(i), pim.clone())
                .map_err(|e| engine_error(stamp_s, "IMU factor", e))?,
        );
        graph.add(
            ImuBiasRandomWalk::new(
                bias_key(i),
                bias_key(k),
                noise.accel_bias_random_walk.max(1e-12),
                noise.gyro_bias_random_walk.max(1e-12),
                dt,
            )
            .map_err(|e| engine_error(stamp_s, "bias random walk", e))?,
        );
    }
    if !record.correspondences.is_empty() {
        let f = IcpPointToPlaneFactor::new(pose_key(k), record.correspondences.clone(), registration.point_sigma)
            .map_err(|e| engine_error(stamp_s, "registration factor", e))?
            .with_robust(RobustKernel::Huber(registration.huber_k));
        graph.add(f);
    }
    Ok(())
}

/// The joint marginal covariance of frame `k`'s `(x, v, b)` in the filter's error state.
fn joint_covariance(opt: &mut Optimizer<'_>, k: u64, state: &LioState, stamp_s: f64) -> Result<Matrix15, LioError> {
    let keys = [pose_key(k), velocity_key(k), bias_key(k)];
    let cov =
        opt.marginal_covariance(&keys).map_err(|e: EngineError| engine_error(stamp_s, "marginal covariance", e))?;
    if cov.matrix.nrows() != 15 || cov.matrix.ncols() != 15 {
        return Err(engine_error(stamp_s, "marginal covariance", "expected 15 × 15"));
    }
    let c = Matrix15::from_fn(|r, q| cov.matrix[(r, q)]);
    let g = to_filter_frame(&state.rotation);
    let out = g * c * g.transpose();
    Ok(0.5 * (out + out.transpose()))
}
