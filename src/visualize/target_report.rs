//! The report's parts for `method = "target"` pairs: a section per pair (extrinsic with 3σ per
//! axis, one row per board view with its detection, PnP reprojection RMS and plane residual,
//! the error against the truth, the projection overlay of a board view through the estimate),
//! and the side-by-side comparison of a target pair with the trajectory pair of the same sensors.
//!
//! # Numbers
//!
//! * PnP RMS: the reprojection RMS (pixels) of the board pose fitted to the corners alone;
//!   final RMS: the corners' reprojection RMS at the joint solution.
//! * Plane residual: the RMS of the signed distances `q_z` (metres, shown in mm) of the view's
//!   board returns to the board plane at the joint solution (`q = T_camera_board⁻¹ X⁻¹ p`).
//! * Comparison: the difference `X_traj⁻¹ X_target = Exp([ω; v])` (camera axes, right
//!   perturbation as the covariances) per axis beside the combined 3σ `3 √(σ_traj² + σ_target²)`,
//!   and its norms `|ω|` (degrees), `|v|` (mm).

use super::report::{base64, escape};
use crate::calibrate::config_run::PairResult;
use crate::calibrate::target_run::TargetPairResult;
use crate::evaluation::CalibrationError;
use std::fmt::Write as _;

/// One target pair's section.
#[derive(Clone, Debug)]
pub struct TargetSection<'a> {
    /// The pair.
    pub pair: &'a TargetPairResult,
    /// File name of its overlay PNG.
    pub overlay_file: String,
}

fn rms(v: &[f64]) -> f64 {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        f64::NAN
    } else {
        (f.iter().map(|x| x * x).sum::<f64>() / f.len() as f64).sqrt()
    }
}

fn v3(v: [f64; 3], scale: f64, digits: usize) -> String {
    format!("[{:.d$}, {:.d$}, {:.d$}]", v[0] * scale, v[1] * scale, v[2] * scale, d = digits)
}

impl TargetSection<'_> {
    /// The extrinsic rows.
    pub fn extrinsic_rows(&self) -> Vec<(String, String)> {
        let r = &self.pair.result;
        let x = r.lidar_camera;
        let q = x.rotation.quaternion();
        let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
        let (sr, st) = self.pair.three_sigma();
        let t = x.translation;
        vec![
            ("method".into(), "target (checkerboard at still poses)".into()),
            ("q_xyzw".into(), format!("[{:.6}, {:.6}, {:.6}, {:.6}]", sign * q.i, sign * q.j, sign * q.k, sign * q.w)),
            ("t_xyz_m".into(), format!("[{:.4}, {:.4}, {:.4}]", t.x, t.y, t.z)),
            ("3σ rotation (deg, ω_x ω_y ω_z)".into(), v3(sr, 1.0, 4)),
            ("3σ translation (m, v_x v_y v_z)".into(), v3(st, 1.0, 4)),
            ("views used".into(), format!("{} of {}", r.used_views, r.views.len())),
            ("normal spread λ_min/λ_max".into(), format!("{:.4}", r.normal_spread)),
            (
                "noise from the residuals".into(),
                format!("{:.3} px corners, {:.1} mm range", r.pixel_sigma, r.range_sigma_m * 1e3),
            ),
            ("recording".into(), self.pair.recording.display().to_string()),
        ]
    }

    /// One row per view: index, image stamp, frames, corners, board returns, PnP RMS, final
    /// RMS, plane RMS, status.
    pub fn view_rows(&self) -> Vec<[String; 9]> {
        self.pair
            .result
            .views
            .iter()
            .map(|o| {
                let (stamp, frames) = self.pair.view_stamps.get(o.index).copied().unwrap_or((f64::NAN, 0));
                [
                    o.index.to_string(),
                    format!("{stamp:.3}"),
                    frames.to_string(),
                    o.corners.len().to_string(),
                    o.board_points.to_string(),
                    format!("{:.3}", o.pnp_rms_px),
                    format!("{:.3}", rms(&o.reprojection_px)),
                    format!("{:.2}", rms(&o.plane_distance_m) * 1e3),
                    o.skipped.clone().unwrap_or_else(|| "used".into()),
                ]
            })
            .collect()
    }

    /// The truth rows, when a truth file is named.
    pub fn truth_rows(&self) -> Option<Vec<(String, String)>> {
        let (path, x, e) = self.pair.truth.as_ref()?;
        let d = x.between(&self.pair.result.lidar_camera);
        let w = d.rotation.log();
        Some(vec![
            ("truth file".into(), path.display().to_string()),
            ("rotation error".into(), format!("{:.4}°", e.rotation_deg)),
            ("translation error".into(), format!("{:.2} mm", e.translation_m * 1e3)),
            ("rotation error per axis (deg, camera)".into(), v3([w.x, w.y, w.z], 180.0 / std::f64::consts::PI, 4)),
            (
                "translation error per axis (mm, camera)".into(),
                v3([d.translation.x, d.translation.y, d.translation.z], 1e3, 2),
            ),
        ])
    }
}

/// The comparison of a trajectory pair and a target pair of the same sensors.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// Parent sensor.
    pub reference: String,
    /// Child sensor.
    pub target: String,
    /// The trajectory pair's mode.
    pub mode: String,
    /// `|ω|` (degrees) and `|v|` (metres) of `X_traj⁻¹ X_target`.
    pub difference: CalibrationError,
    /// `ω` (degrees) and `v` (metres) per camera axis.
    pub difference_axes: ([f64; 3], [f64; 3]),
    /// 3σ per axis (degrees, metres) of the trajectory estimate.
    pub trajectory_3sigma: ([f64; 3], [f64; 3]),
    /// 3σ per axis of the target estimate.
    pub target_3sigma: ([f64; 3], [f64; 3]),
    /// Error against the truth of the trajectory estimate.
    pub trajectory_truth: Option<CalibrationError>,
    /// Error against the truth of the target estimate.
    pub target_truth: Option<CalibrationError>,
}

impl Comparison {
    /// Compares `trajectory` with `target`.
    pub fn new(trajectory: &PairResult, target: &TargetPairResult) -> Self {
        let a = trajectory.result.extrinsic;
        let b = target.result.lidar_camera;
        let d = a.between(&b);
        let w = d.rotation.log();
        Self {
            reference: target.reference.clone(),
            target: target.target.clone(),
            mode: trajectory.result.mode.to_string(),
            difference: CalibrationError::between(&a, &b),
            difference_axes: (
                [w.x.to_degrees(), w.y.to_degrees(), w.z.to_degrees()],
                [d.translation.x, d.translation.y, d.translation.z],
            ),
            trajectory_3sigma: trajectory.result.three_sigma(),
            target_3sigma: target.three_sigma(),
            trajectory_truth: trajectory.truth.as_ref().map(|t| t.extrinsic),
            target_truth: target.truth.as_ref().map(|t| t.2),
        }
    }

    /// The combined 3σ per axis, `√(a² + b²)` of the two 3σ.
    pub fn combined_3sigma(&self) -> ([f64; 3], [f64; 3]) {
        let c = |a: [f64; 3], b: [f64; 3]| [0, 1, 2].map(|i| a[i].hypot(b[i]));
        (c(self.trajectory_3sigma.0, self.target_3sigma.0), c(self.trajectory_3sigma.1, self.target_3sigma.1))
    }

    /// Rows `(quantity, trajectory, target)`.
    pub fn rows(&self) -> Vec<[String; 3]> {
        let truth = |e: &Option<CalibrationError>, rot: bool| match e {
            Some(e) if rot => format!("{:.4}°", e.rotation_deg),
            Some(e) => format!("{:.2} mm", e.translation_m * 1e3),
            None => "no truth".into(),
        };
        let (cr, ct) = self.combined_3sigma();
        vec![
            ["estimate".into(), format!("trajectory ({})", self.mode), "target".into()],
            [
                "3σ rotation (deg, camera x y z)".into(),
                v3(self.trajectory_3sigma.0, 1.0, 4),
                v3(self.target_3sigma.0, 1.0, 4),
            ],
            [
                "3σ translation (mm, camera x y z)".into(),
                v3(self.trajectory_3sigma.1, 1e3, 2),
                v3(self.target_3sigma.1, 1e3, 2),
            ],
            [
                "rotation error against truth".into(),
                truth(&self.trajectory_truth, true),
                truth(&self.target_truth, true),
            ],
            [
                "translation error against truth".into(),
                truth(&self.trajectory_truth, false),
                truth(&self.target_truth, false),
            ],
            [
                "difference target vs trajectory".into(),
                format!("rotation {:.4}°", self.difference.rotation_deg),
                format!("translation {:.2} mm", self.difference.translation_m * 1e3),
            ],
            [
                "difference per axis (deg / mm, camera x y z)".into(),
                v3(self.difference_axes.0, 1.0, 4),
                v3(self.difference_axes.1, 1e3, 2),
            ],
            ["combined 3σ per axis (deg / mm)".into(), v3(cr, 1.0, 4), v3(ct, 1e3, 2)],
        ]
    }

    /// The comparison as plain text (`report.txt`).
    pub fn text(&self) -> String {
        let mut s = format!("T_{}_{}: trajectory vs target method\n", self.reference, self.target);
        for [k, a, b] in self.rows() {
            let _ = writeln!(s, "  {k:<46} {a:<36} {b}");
        }
        s
    }
}

const VIEW_HEADER: [&str; 9] = [
    "view",
    "image stamp (s)",
    "LiDAR frames",
    "corners",
    "board returns",
    "PnP RMS (px)",
    "final RMS (px)",
    "plane RMS (mm)",
    "status",
];

fn html_kv(s: &mut String, rows: &[(String, String)]) {
    s.push_str("<table>\n");
    for (k, v) in rows {
        let _ = writeln!(s, "<tr><th>{}</th><td><code>{}</code></td></tr>", escape(k), escape(v));
    }
    s.push_str("</table>\n");
}

fn md_kv(s: &mut String, rows: &[(String, String)]) {
    s.push_str("| | |\n|---|---|\n");
    for (k, v) in rows {
        let _ = writeln!(s, "| {} | `{}` |", k.replace('|', "\\|"), v.replace('|', "\\|"));
    }
    s.push('\n');
}

fn html_grid<const N: usize>(s: &mut String, header: &[&str; N], rows: &[[String; N]], id: &str) {
    let _ = writeln!(s, "<table id=\"{id}\">\n<tr>");
    for h in header {
        let _ = write!(s, "<th>{}</th>", escape(h));
    }
    s.push_str("</tr>\n");
    for r in rows {
        s.push_str("<tr>");
        for c in r {
            let _ = write!(s, "<td>{}</td>", escape(c));
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</table>\n");
}

fn md_grid<const N: usize>(s: &mut String, header: &[&str; N], rows: &[[String; N]]) {
    let _ = writeln!(s, "| {} |", header.join(" | "));
    let _ = writeln!(s, "|{}", "---|".repeat(N));
    for r in rows {
        let cells: Vec<String> = r.iter().map(|c| c.replace('|', "\\|")).collect();
        let _ = writeln!(s, "| {} |", cells.join(" | "));
    }
    s.push('\n');
}

/// Appends the HTML of the target sections and the comparisons.
pub fn html(s: &mut String, sections: &[TargetSection<'_>], comparisons: &[Comparison]) {
    for sec in sections {
        let p = sec.pair;
        let _ = writeln!(s, "<h2>T_{}_{} (target method)</h2>", escape(&p.reference), escape(&p.target));
        s.push_str("<h3>Extrinsic</h3>\n");
        html_kv(s, &sec.extrinsic_rows());
        s.push_str("<h3>Board views</h3>\n");
        html_grid(s, &VIEW_HEADER, &sec.view_rows(), "board-views");
        s.push_str("<h3>Warnings</h3>\n");
        if p.warnings.is_empty() {
            s.push_str("<p>none</p>\n");
        }
        for w in &p.warnings {
            let _ = writeln!(s, "<div class=\"warn\">{}</div>", escape(w));
        }
        if let Some(rows) = sec.truth_rows() {
            s.push_str("<h3>Error against the truth</h3>\n");
            html_kv(s, &rows);
        }
        s.push_str("<h3>Projection overlay</h3>\n");
        match &p.overlay {
            Ok((view, png, (projected, visible))) => {
                let _ = writeln!(
                    s,
                    "<figure id=\"target-overlay\"><img alt=\"board view overlay\" src=\"data:image/png;base64,{}\">\n<figcaption>Board view {view}: its LiDAR frames projected through the target-based estimate, coloured by depth ({projected} points in the image, {visible} visible; <code>{}</code>).</figcaption></figure>",
                    base64(png),
                    escape(&sec.overlay_file)
                );
            }
            Err(why) => {
                let _ = writeln!(s, "<p>no overlay: {}</p>", escape(&why.to_string()));
            }
        }
    }
    for c in comparisons {
        let _ = writeln!(
            s,
            "<h2>Comparison: T_{}_{} by trajectory and by target</h2>",
            escape(&c.reference),
            escape(&c.target)
        );
        let rows = c.rows();
        let header = [rows[0][0].as_str(), rows[0][1].as_str(), rows[0][2].as_str()];
        html_grid(s, &header, &rows[1..], "method-comparison");
    }
}

/// Appends the Markdown of the target sections and the comparisons.
pub fn markdown(s: &mut String, sections: &[TargetSection<'_>], comparisons: &[Comparison]) {
    for sec in sections {
        let p = sec.pair;
        let _ = writeln!(s, "## T_{}_{} (target method)\n\n### Extrinsic\n", p.reference, p.target);
        md_kv(s, &sec.extrinsic_rows());
        s.push_str("### Board views\n\n");
        md_grid(s, &VIEW_HEADER, &sec.view_rows());
        s.push_str("### Warnings\n\n");
        if p.warnings.is_empty() {
            s.push_str("none\n");
        }
        for w in &p.warnings {
            let _ = writeln!(s, "- {w}");
        }
        s.push('\n');
        if let Some(rows) = sec.truth_rows() {
            s.push_str("### Error against the truth\n\n");
            md_kv(s, &rows);
        }
        s.push_str("### Projection overlay\n\n");
        match &p.overlay {
            Ok((view, _, _)) => {
                let _ = writeln!(s, "![board view {view} overlay]({})\n", sec.overlay_file);
            }
            Err(why) => {
                let _ = writeln!(s, "no overlay: {why}\n");
            }
        }
    }
    for c in comparisons {
        let _ = writeln!(s, "## Comparison: T_{}_{} by trajectory and by target\n", c.reference, c.target);
        let rows = c.rows();
        let header = [rows[0][0].as_str(), rows[0][1].as_str(), rows[0][2].as_str()];
        md_grid(s, &header, &rows[1..]);
    }
}
