//! # rigcal-solvers
//!
//! The solvers of rigcal that are not factors: algorithms that take measurements (motion pairs,
//! pose graphs, point clouds) and return an estimate, built on the factors of `rigcal-factors`
//! and the engine of `rigcal-engine`.
//!
//! * [`hand_eye_closed_form`]: closed-form hand-eye `A X = X B` with per-segment camera scale
//!   (Park & Martin rotation, Andreff linear translation and scale, planar-motion handling) and
//!   its RANSAC over motion pairs.
//! * `hand_eye_certify` (feature `certify`): the globally optimal hand-eye with scale by an SDP
//!   relaxation, with a duality-gap certificate (clarabel; links the system OpenBLAS).
//! * [`chordal_initialization`]: chordal relaxation of SE(3) pose-graph rotations, then linear
//!   translations, each solved on the engine (its two linear factors live here, used only by
//!   it).
//! * [`icp_registration`]: ICP registration of a scan to a k-d-tree map, alternating association
//!   and engine solves on the ICP factors, with degeneracy reports.
//!
//! Depends on `rigcal-engine` (Lie groups, graphs, optimizer) and `rigcal-factors` (the
//! between, ICP factors and the point-cloud map); the `certify` feature adds clarabel.
//!
//! What it is not for: factors (one residual each, in `rigcal-factors`), graph file formats,
//! sensor recordings (`rigcal-sensors`) or the calibration pipeline (`rigcal`).

pub mod chordal_initialization;
#[cfg(feature = "certify")]
pub mod hand_eye_certify;
pub mod hand_eye_closed_form;
pub mod icp_registration;

pub use hand_eye_closed_form::{solve_hand_eye, solve_hand_eye_ransac, ClosedFormOptions, MotionPair, RansacOptions};
pub use icp_registration::{register_icp, IcpError, IcpMetric, IcpOptions, IcpRegistration, IcpResult};
