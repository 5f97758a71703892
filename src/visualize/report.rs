//! The calibration report: `report.html` (self-contained: the figures are inlined as SVG, no
//! external link, script or style sheet) and `report.md` (the same content, the figures linked
//! as the PNG files beside it).
//!
//! Per calibrated pair: the extrinsic in every form rigcal writes (4×4 matrix, `q_xyzw` + `t`,
//! URDF roll-pitch-yaw `R = Rz(yaw) Ry(pitch) Rx(roll)`) with 3σ per axis, scale and time
//! offset, the evidence (motion pairs, RANSAC and χ² inliers, VO steps), the warnings
//! (degeneracy, low excitation, outliers, gaps), the error against the truth when the config
//! names one, the plots ([`super::plots`]) and the validation frame (projection overlay and
//! coloured cloud) when the recording has images and scans; then the `method = "target"` pairs
//! and the trajectory-vs-target comparisons ([`super::target_report`]); then the run's settings
//! (the config as rigcal read it).

use super::plots::Figure;
use super::recording::RecordingError;
use crate::calibrate::pipeline::PipelineResult;
use crate::calibrate::truth_check::TruthComparison;
use nalgebra::Rotation3;
use std::fmt::Write as _;
use std::sync::Arc;

/// The validation frame's numbers and file names, as the report shows them.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidationSummary {
    /// Image index, images in the recording.
    pub frame: (usize, usize),
    /// Image stamp (camera clock) and scan stamp (LiDAR clock), seconds.
    pub stamps: (f64, f64),
    /// Points projected into the image / visible after the z-buffer.
    pub overlay_points: (usize, usize),
    /// Points in the coloured cloud.
    pub cloud_points: usize,
    /// Edge-alignment score with the estimate.
    pub edge_score: f64,
    /// Edge-alignment score with the truth, when known.
    pub edge_score_truth: Option<f64>,
    /// Edge-alignment score with the estimate rotated by 2° (a miscalibration for comparison).
    pub edge_score_perturbed: f64,
    /// The overlay PNG's file name.
    pub overlay_file: String,
    /// The PLY's file name.
    pub cloud_file: String,
    /// The overlay PNG (inlined in the HTML as a data URI).
    pub overlay_png: Vec<u8>,
}

/// Why a pair's report has no validation frame.
#[derive(Clone, Debug, thiserror::Error)]
pub enum NoValidationFrame {
    /// The pair's sensors read no recording.
    #[error("the sensors are not read from a recording (bag) with images and scans")]
    NoRecording,
    /// No recording has a usable frame: why, per recording.
    #[error("{}", join(.0))]
    Unusable(Vec<Arc<RecordingError>>),
    /// The frame could not be drawn or scored.
    #[error(transparent)]
    Frame(Arc<RecordingError>),
}

fn join(errors: &[Arc<RecordingError>]) -> String {
    errors.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("; ")
}

/// One pair's section of the report.
#[derive(Clone, Debug)]
pub struct ReportSection<'a> {
    /// Parent (reference) sensor.
    pub reference: &'a str,
    /// Child (target) sensor.
    pub target: &'a str,
    /// The estimate.
    pub result: &'a PipelineResult,
    /// Its error against the truth.
    pub truth: Option<&'a TruthComparison>,
    /// The plots, with the file stem of their PNG / SVG files.
    pub figures: Vec<(String, Figure)>,
    /// The validation frame, or why there is none.
    pub validation: Result<ValidationSummary, NoValidationFrame>,
    /// Problems drawing the section (a plot that failed).
    pub notes: Vec<String>,
}

/// The whole report.
#[derive(Clone, Debug)]
pub struct Report<'a> {
    /// The config file.
    pub config_path: String,
    /// Its description.
    pub description: Option<String>,
    /// The settings as read (TOML).
    pub settings: String,
    /// The sections.
    pub sections: Vec<ReportSection<'a>>,
    /// The `method = "target"` pairs' sections.
    pub targets: Vec<super::target_report::TargetSection<'a>>,
    /// Trajectory vs target comparisons of the same sensors.
    pub comparisons: Vec<super::target_report::Comparison>,
}

/// HTML escaping of text.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Base64 (standard alphabet, padded).
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [chunk[0], chunk.get(1).copied().unwrap_or(0), chunk.get(2).copied().unwrap_or(0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// The numbers of one extrinsic in every output form, as rows `(label, value)`.
pub fn extrinsic_rows(r: &PipelineResult) -> Vec<(String, String)> {
    let x = r.extrinsic;
    let q = x.rotation.quaternion();
    let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
    let t = x.translation;
    let m = x.matrix();
    let (roll, pitch, yaw) = Rotation3::from_matrix_unchecked(x.rotation.matrix()).euler_angles();
    let (sr, st) = r.three_sigma();
    let mut rows = vec![
        ("q_xyzw".to_string(), format!("[{:.6}, {:.6}, {:.6}, {:.6}]", sign * q.i, sign * q.j, sign * q.k, sign * q.w)),
        ("t_xyz_m".to_string(), format!("[{:.4}, {:.4}, {:.4}]", t.x, t.y, t.z)),
        (
            "rpy (URDF, rad)".to_string(),
            format!(
                "[{roll:.6}, {pitch:.6}, {yaw:.6}] = [{:.3}°, {:.3}°, {:.3}°]",
                roll.to_degrees(),
                pitch.to_degrees(),
                yaw.to_degrees()
            ),
        ),
    ];
    for i in 0..4 {
        rows.push((
            if i == 0 { "matrix".to_string() } else { String::new() },
            format!("[{:>10.6}, {:>10.6}, {:>10.6}, {:>10.6}]", m[(i, 0)], m[(i, 1)], m[(i, 2)], m[(i, 3)]),
        ));
    }
    rows.push(("3σ rotation (deg, ω_x ω_y ω_z)".to_string(), format!("[{:.4}, {:.4}, {:.4}]", sr[0], sr[1], sr[2])));
    rows.push(("3σ translation (m, v_x v_y v_z)".to_string(), format!("[{:.4}, {:.4}, {:.4}]", st[0], st[1], st[2])));
    if r.scale_std.is_empty() {
        rows.push(("camera scale".to_string(), "1 (metric camera)".to_string()));
    } else {
        for (k, (s, sd)) in r.scales.iter().zip(&r.scale_std).enumerate() {
            rows.push((
                format!("camera scale (segment {k})"),
                format!("{s:.5} ± {:.5} (3σ) camera units per metre", 3.0 * sd),
            ));
        }
    }
    rows.push((
        "time offset (t_parent = t_child + δ)".to_string(),
        match (r.time_offset_estimated, r.time_offset_std) {
            (true, Some(sd)) => format!("{:.5} s ± {:.5} s (3σ)", r.time_offset, 3.0 * sd),
            (true, None) => format!("{:.5} s", r.time_offset),
            _ => format!("{:.5} s (given)", r.time_offset),
        },
    ));
    rows
}

/// The evidence rows.
pub fn evidence_rows(r: &PipelineResult) -> Vec<(String, String)> {
    let rejected_ransac = r.pair_residuals.iter().filter(|p| !p.ransac_inlier).count();
    let rejected_chi2 = r.pair_residuals.iter().filter(|p| p.ransac_inlier && !p.inlier).count();
    vec![
        ("mode".into(), r.mode.to_string()),
        ("motion pairs".into(), r.pairs.to_string()),
        ("kept by RANSAC".into(), format!("{} ({rejected_ransac} rejected)", r.ransac_inliers)),
        ("inliers at the solution".into(), format!("{} (refinement χ² test rejected {rejected_chi2})", r.inliers)),
        ("VO steps (inconsistent)".into(), format!("{} ({})", r.vo_factors, r.vo_outliers)),
        ("VO segments".into(), r.segments.to_string()),
        ("gaps".into(), r.gaps.len().to_string()),
        (
            "weak directions".into(),
            if r.weak.is_empty() {
                "none: every direction determined".into()
            } else {
                r.weak
                    .iter()
                    .map(|w| {
                        format!(
                            "{} along LiDAR [{:.3}, {:.3}, {:.3}] (relative information {:.1e})",
                            if w.rotation { "rotation" } else { "translation" },
                            w.axis_lidar[0],
                            w.axis_lidar[1],
                            w.axis_lidar[2],
                            w.relative_information
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            },
        ),
    ]
}

fn truth_rows(t: &TruthComparison) -> Vec<(String, String)> {
    let mut rows = vec![
        ("truth file".to_string(), t.path.display().to_string()),
        ("rotation error".to_string(), format!("{:.4}°", t.extrinsic.rotation_deg)),
        ("translation error".to_string(), format!("{:.2} mm", t.extrinsic.translation_m * 1e3)),
        ("time offset error".to_string(), format!("{:+.2} ms", t.time_offset_error_s * 1e3)),
    ];
    for (k, (truth, e)) in t.scale_errors.iter().enumerate() {
        rows.push((format!("scale error (map {k}, true {truth:.5})"), format!("{:+.3} %", e * 100.0)));
    }
    if let Some(n) = &t.scale_note {
        rows.push(("scales".into(), n.clone()));
    }
    rows
}

fn validation_rows(v: &ValidationSummary) -> Vec<(String, String)> {
    let mut rows = vec![
        ("frame".to_string(), format!("image {} of {}", v.frame.0, v.frame.1)),
        (
            "stamps".to_string(),
            format!("image {:.3} s (camera clock), scan {:.3} s (LiDAR clock)", v.stamps.0, v.stamps.1),
        ),
        (
            "points in the image".to_string(),
            format!("{} ({} visible after the z-buffer)", v.overlay_points.0, v.overlay_points.1),
        ),
        ("coloured cloud".to_string(), format!("{} points ({})", v.cloud_points, v.cloud_file)),
        ("edge alignment, estimate".to_string(), format!("{:.5}", v.edge_score)),
    ];
    if let Some(s) = v.edge_score_truth {
        rows.push(("edge alignment, truth".to_string(), format!("{s:.5}")));
    }
    rows.push(("edge alignment, estimate rotated 2°".to_string(), format!("{:.5}", v.edge_score_perturbed)));
    rows
}

fn html_table(s: &mut String, rows: &[(String, String)]) {
    s.push_str("<table>\n");
    for (k, v) in rows {
        let _ = writeln!(s, "<tr><th>{}</th><td><code>{}</code></td></tr>", escape(k), escape(v));
    }
    s.push_str("</table>\n");
}

fn md_table(s: &mut String, rows: &[(String, String)]) {
    s.push_str("| | |\n|---|---|\n");
    for (k, v) in rows {
        let _ = writeln!(s, "| {} | `{}` |", k.replace('|', "\\|"), v.replace('|', "\\|"));
    }
    s.push('\n');
}

/// Strips the XML declaration (if any) so the SVG can be inlined.
fn inline_svg(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1040px;margin:1em auto;padding:0 1em;color:#222}\
table{border-collapse:collapse;margin:0.5em 0}th,td{border:1px solid #ccc;padding:3px 8px;text-align:left;vertical-align:top}\
th{background:#f4f4f4;font-weight:normal}code{font-size:90%;white-space:pre}.warn{background:#fff4e0;border-left:4px solid #e08000;padding:4px 8px;margin:4px 0}\
figure{margin:1em 0}figcaption{font-size:90%;color:#444}svg,img{max-width:100%;height:auto}pre{background:#f7f7f7;padding:8px;overflow-x:auto}";

impl Report<'_> {
    /// The self-contained HTML report.
    pub fn html(&self) -> String {
        let mut s = String::new();
        s.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
        s.push_str("<title>rigcal calibration report</title>\n");
        let _ = writeln!(s, "<style>{STYLE}</style>\n</head>\n<body>");
        let _ = writeln!(s, "<h1>rigcal {} calibration report</h1>", env!("CARGO_PKG_VERSION"));
        let _ = writeln!(s, "<p>config: <code>{}</code></p>", escape(&self.config_path));
        if let Some(d) = &self.description {
            let _ = writeln!(s, "<p>{}</p>", escape(d));
        }
        for sec in &self.sections {
            let r = sec.result;
            let _ = writeln!(s, "<h2>T_{}_{}</h2>", escape(sec.reference), escape(sec.target));
            s.push_str("<h3>Extrinsic</h3>\n");
            html_table(&mut s, &extrinsic_rows(r));
            s.push_str("<h3>Evidence</h3>\n");
            html_table(&mut s, &evidence_rows(r));
            s.push_str("<h3>Warnings</h3>\n");
            if r.warnings.is_empty() {
                s.push_str("<p>none</p>\n");
            }
            for w in &r.warnings {
                let _ = writeln!(s, "<div class=\"warn\">{}</div>", escape(w));
            }
            if let Some(t) = sec.truth {
                s.push_str("<h3>Error against the truth</h3>\n");
                html_table(&mut s, &truth_rows(t));
            }
            s.push_str("<h3>Plots</h3>\n");
            for n in &sec.notes {
                let _ = writeln!(s, "<div class=\"warn\">{}</div>", escape(n));
            }
            for (file, f) in &sec.figures {
                let _ = writeln!(
                    s,
                    "<figure id=\"{}\">\n{}\n<figcaption>{} (<code>{file}.svg</code>, <code>{file}.png</code>)</figcaption>\n</figure>",
                    f.name,
                    inline_svg(&f.svg),
                    escape(&f.caption)
                );
            }
            s.push_str("<h3>Validation frame</h3>\n");
            match &sec.validation {
                Ok(v) => {
                    html_table(&mut s, &validation_rows(v));
                    let _ = writeln!(
                        s,
                        "<figure id=\"overlay\"><img alt=\"projection overlay\" src=\"data:image/png;base64,{}\">\n<figcaption>LiDAR points projected through the estimate onto image {}, coloured by depth, occluded points culled (<code>{}</code>).</figcaption></figure>",
                        base64(&v.overlay_png),
                        v.frame.0,
                        escape(&v.overlay_file)
                    );
                }
                Err(why) => {
                    let _ = writeln!(s, "<p>no validation frame: {}</p>", escape(&why.to_string()));
                }
            }
        }
        super::target_report::html(&mut s, &self.targets, &self.comparisons);
        s.push_str("<h2>Settings</h2>\n<pre>");
        s.push_str(&escape(&self.settings));
        s.push_str("</pre>\n</body>\n</html>\n");
        s
    }

    /// The Markdown report (figures linked as the PNG files beside it).
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# rigcal {} calibration report\n", env!("CARGO_PKG_VERSION"));
        let _ = writeln!(s, "config: `{}`\n", self.config_path);
        if let Some(d) = &self.description {
            let _ = writeln!(s, "{d}\n");
        }
        for sec in &self.sections {
            let r = sec.result;
            let _ = writeln!(s, "## T_{}_{}\n\n### Extrinsic\n", sec.reference, sec.target);
            md_table(&mut s, &extrinsic_rows(r));
            s.push_str("### Evidence\n\n");
            md_table(&mut s, &evidence_rows(r));
            s.push_str("### Warnings\n\n");
            if r.warnings.is_empty() {
                s.push_str("none\n");
            }
            for w in &r.warnings {
                let _ = writeln!(s, "- {w}");
            }
            s.push('\n');
            if let Some(t) = sec.truth {
                s.push_str("### Error against the truth\n\n");
                md_table(&mut s, &truth_rows(t));
            }
            s.push_str("### Plots\n\n");
            for n in &sec.notes {
                let _ = writeln!(s, "- {n}");
            }
            for (file, f) in &sec.figures {
                let _ = writeln!(s, "![{}]({file}.png)\n\n{}\n", f.name, f.caption);
            }
            s.push_str("### Validation frame\n\n");
            match &sec.validation {
                Ok(v) => {
                    md_table(&mut s, &validation_rows(v));
                    let _ = writeln!(s, "![projection overlay]({})\n", v.overlay_file);
                }
                Err(why) => {
                    let _ = writeln!(s, "no validation frame: {why}\n");
                }
            }
        }
        super::target_report::markdown(&mut s, &self.targets, &self.comparisons);
        let _ = writeln!(s, "## Settings\n\n```toml\n{}\n```", self.settings.trim_end());
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_the_rfc_examples() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }
}
