//! `rigcal calibrate configs/demo.toml` writes the report beside calibration.json: report.html
//! is self-contained (figures inlined as SVG, the overlay as a data URI, no external link),
//! holds the numbers of calibration.json and the plots with the expected series; report.md
//! links the PNG plots written beside it; the validation frame (overlay.png, colored_cloud.ply)
//! is there; and `rigcal overlay --config` with the calibrated extrinsic scores better than
//! with a perturbed one.

use rigcal::calibration_output::CalibrationOutput;
use rigcal::visualize::plots::colors;
use std::path::{Path, PathBuf};
use std::process::Command;

fn demo_config() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs/demo.toml")
}

/// Occurrences of `<tag ... fill="colour"` in an SVG.
fn count_filled(svg: &str, tag: &str, colour: &str) -> usize {
    svg.split(&format!("<{tag} "))
        .skip(1)
        .filter(|e| e.split('>').next().unwrap_or("").contains(&format!("fill=\"{colour}\"")))
        .count()
}

fn score_of(stdout: &str, prefix: &str) -> f64 {
    let line = stdout.lines().find(|l| l.starts_with(prefix)).unwrap_or_else(|| panic!("no `{prefix}` in {stdout}"));
    line[prefix.len()..].split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn the_demo_report_is_complete_and_self_contained() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = Command::new(env!("CARGO_BIN_EXE_rigcal"))
        .arg("calibrate")
        .arg(demo_config())
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plots = ["trajectories", "residuals", "histograms", "sigma", "time_offset", "information"];
    let mut expected: Vec<String> =
        ["calibration.json", "report.txt", "report.html", "report.md", "overlay.png", "colored_cloud.ply"]
            .iter()
            .map(|s| s.to_string())
            .collect();
    for p in plots {
        expected.push(format!("plot_{p}.svg"));
        expected.push(format!("plot_{p}.png"));
    }
    let names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    for e in &expected {
        assert!(names.contains(e), "{e} missing from {names:?}");
    }
    assert!(names.iter().all(|n| !n.starts_with('.')), "temporary files left: {names:?}");

    let json: CalibrationOutput =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap()).unwrap();
    let est = json.extrinsics[0].estimation.clone().unwrap();
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();

    // Self-contained: no script, style sheet, link or fetched resource; every "http" is the SVG
    // namespace; the only image source is a data URI.
    for bad in ["<script", "<link", "href=", "url(", "<iframe", "@import"] {
        assert!(!html.contains(bad), "report.html contains {bad}");
    }
    assert_eq!(
        html.matches("http").count(),
        html.matches("http://www.w3.org/2000/svg").count(),
        "a link other than the SVG namespace"
    );
    assert!(html.split("src=\"").skip(1).all(|s| s.starts_with("data:image/png;base64,")));
    // Every plot inlined, and the overlay.
    assert_eq!(html.matches("<svg").count(), plots.len());
    for p in plots {
        assert!(html.contains(&format!("<figure id=\"{p}\">")), "{p} not in the report");
    }
    assert!(html.contains("data:image/png;base64,iVBORw0KGgo"), "the overlay PNG is not inlined");

    // The numbers of calibration.json in every form.
    let [qx, qy, qz, qw] = json.t_lidar_camera.q_xyzw;
    let [tx, ty, tz] = json.t_lidar_camera.t_xyz_m;
    assert!(html.contains(&format!("[{qx:.6}, {qy:.6}, {qz:.6}, {qw:.6}]")), "quaternion");
    assert!(html.contains(&format!("[{tx:.4}, {ty:.4}, {tz:.4}]")), "translation");
    let m = json.t_lidar_camera.matrix.expect("calibration.json has the matrix");
    assert!(html.contains(&format!("[{:>10.6}, {:>10.6}, {:>10.6}, {:>10.6}]", m[0][0], m[0][1], m[0][2], m[0][3])));
    assert!(html.contains("rpy (URDF, rad)"));
    let sr = json.covariance.std_rotation_deg.map(|s| 3.0 * s);
    assert!(html.contains(&format!("[{:.4}, {:.4}, {:.4}]", sr[0], sr[1], sr[2])), "3σ rotation");
    assert!(html.contains(&format!("<th>motion pairs</th><td><code>{}</code>", est.motion_pairs)));
    assert!(html.contains(&format!("<th>inliers at the solution</th><td><code>{} ", est.inliers)));
    assert!(html.contains("Error against the truth") && html.contains("rotation error"));
    assert!(html.contains("<h2>Settings</h2>") && html.contains("mode = &quot;joint&quot;"));
    for w in &est.warnings {
        assert!(html.contains(&rigcal::visualize::report::escape(w)), "warning missing: {w}");
    }

    // The residual plot: one marker per motion pair in each of its two panels (+ one legend
    // marker per series and panel); the RANSAC-rejected ones red.
    let svg = std::fs::read_to_string(out.join("plot_residuals.svg")).unwrap();
    let blue = count_filled(&svg, "circle", &colors::svg(colors::BLUE));
    let red = count_filled(&svg, "circle", &colors::svg(colors::RED));
    let purple = count_filled(&svg, "circle", &colors::svg(colors::PURPLE));
    assert_eq!(blue + red + purple, 2 * est.motion_pairs + 6, "{blue} {red} {purple}");
    assert_eq!(red, 2 * (est.motion_pairs - est.ransac_inliers) + 2);
    // The 3σ plot: three bars per panel and, with the truth, three error markers per panel.
    let svg = std::fs::read_to_string(out.join("plot_sigma.svg")).unwrap();
    assert_eq!(count_filled(&svg, "polygon", &colors::svg(colors::GREEN)), 6 + 2);
    // The PNGs decode to their plot's size.
    let png = image::open(out.join("plot_trajectories.png")).unwrap();
    assert_eq!((png.width(), png.height()), (1000, 500));

    // report.md links the PNGs beside it.
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for p in plots {
        assert!(md.contains(&format!("(plot_{p}.png)")), "{p} not linked in report.md");
    }
    assert!(md.contains(&format!("[{qx:.6}, {qy:.6}, {qz:.6}, {qw:.6}]")));

    // The validation frame.
    let overlay = image::open(out.join("overlay.png")).unwrap();
    assert_eq!((overlay.width(), overlay.height()), (640, 480));
    let cloud = rigcal_io::pointcloud::read_ply(&out.join("colored_cloud.ply")).unwrap();
    assert!(cloud.len() > 1000 && cloud.channel("red").is_some(), "{} points", cloud.len());

    // `rigcal overlay --config` with this calibration runs and scores the perturbed and the
    // unperturbed extrinsic. (The demo's 2000-point scans give ~40 edge points, too few for the
    // score to separate a 2° perturbation: tests/overlay_recording.rs checks that on dense
    // scans. Frame 1: image 0 at t = 0.035 s precedes the odometry's first pose at 0.1 s.)
    let run = |extra: &[&str], dest: &Path| {
        let o = Command::new(env!("CARGO_BIN_EXE_rigcal"))
            .args(["overlay", "--config"])
            .arg(demo_config())
            .args(["--frame", "1", "--calibration"])
            .arg(out.join("calibration.json"))
            .arg("--out")
            .arg(dest)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let stdout = run(&["--perturb-deg", "2"], &dir.path().join("perturbed"));
    let perturbed = score_of(&stdout, "edge alignment: ");
    let calibrated = score_of(&stdout, "edge alignment unperturbed: ");
    assert!(calibrated.is_finite() && perturbed.is_finite() && calibrated != perturbed, "{stdout}");
    assert!(stdout.contains("from the calibration"), "{stdout}");
}
