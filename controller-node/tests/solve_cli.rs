//! `controller-node solve` on the committed example pair and on bad files.

use std::path::PathBuf;
use std::process::Command;

fn example(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/solve")
        .join(name)
}

fn solve(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_controller-node"))
        .arg("solve")
        .args(args)
        .output()
        .expect("runs")
}

/// The example was generated from floor coordinates (robots at (0.15, 0.6),
/// (0.3, 0.1), (0.7, 0.3), (0.5, 0.7) m; target a 0.3 m square) through two
/// different pinhole cameras; pixels were rounded to 0.01 px.
#[test]
fn example_pair_gives_the_ground_truth_goal() {
    let out = solve(&[
        "--target",
        example("target.json").to_str().expect("utf-8"),
        "--current",
        example("current.json").to_str().expect("utf-8"),
        "--settings",
        example("controller.toml").to_str().expect("utf-8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let desired = v["desired"].as_array().expect("desired");
    assert_eq!(desired.len(), 4);
    let pts: Vec<(f64, f64)> = desired
        .iter()
        .map(|d| {
            (
                d["rectified"][0].as_f64().expect("x"),
                d["rectified"][1].as_f64().expect("y"),
            )
        })
        .collect();
    // Centred on the robots' true centroid, in metres.
    let cx = pts.iter().map(|p| p.0).sum::<f64>() / 4.0;
    let cy = pts.iter().map(|p| p.1).sum::<f64>() / 4.0;
    assert!(
        (cx - 0.4125).abs() < 1e-3 && (cy - 0.425).abs() < 1e-3,
        "{cx} {cy}"
    );
    // A 0.3 m square: sides 0.3, diagonals 0.3 sqrt 2.
    for i in 0..4 {
        let (a, b, c) = (pts[i], pts[(i + 1) % 4], pts[(i + 2) % 4]);
        assert!(((a.0 - b.0).hypot(a.1 - b.1) - 0.3).abs() < 1e-3);
        assert!(((a.0 - c.0).hypot(a.1 - c.1) - 0.3 * 2f64.sqrt()).abs() < 1e-3);
    }
    let commands = v["commands"].as_array().expect("commands");
    assert_eq!(commands.len(), 4);
    for c in commands {
        assert_eq!(c["step"], 1);
        assert!(c["v"].as_f64().expect("v") <= 0.03 + 1e-12);
        assert!(c["omega"].as_f64().expect("omega").abs() <= 1.0 + 1e-12);
    }
    assert!(v["formation_error_percent"].as_f64().expect("e") > 10.0);
    assert_eq!(v["units"], "metres");
    assert_eq!(v["current_sigma"], 1.0);
}

#[test]
fn bad_files_name_the_file_and_field() {
    let dir = std::env::temp_dir().join(format!("rendezvous-solve-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let bad = dir.join("bad.json");
    std::fs::write(
        &bad,
        r#"{"image_size":[1280,960],"robots":[{"id":1}],"landmarks":[]}"#,
    )
    .expect("write");
    let out = solve(&[
        "--target",
        bad.to_str().expect("utf-8"),
        "--current",
        bad.to_str().expect("utf-8"),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.json") && err.contains("robots[0]") && err.contains("pixel"),
        "{err}"
    );

    let out = solve(&[
        "--target",
        "/nonexistent/t.json",
        "--current",
        "/nonexistent/c.json",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/t.json"));

    let cfg = dir.join("c.toml");
    std::fs::write(&cfg, "[gains]\nk_w = 0\n").expect("write");
    let t = example("target.json");
    let out = solve(&[
        "--target",
        t.to_str().expect("utf-8"),
        "--current",
        t.to_str().expect("utf-8"),
        "--settings",
        cfg.to_str().expect("utf-8"),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("gains.k_w"));
    std::fs::remove_dir_all(&dir).ok();
}

/// The current image equal to the target: s = 1, theta = 0, no motion.
#[test]
fn target_against_itself_is_at_rest() {
    let t = example("target.json");
    let t = t.to_str().expect("utf-8");
    let out = solve(&["--target", t, "--current", t, "--kv", "0.2"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert!((v["scale"].as_f64().expect("s") - 1.0).abs() < 1e-12);
    assert!(v["rotation"].as_f64().expect("theta").abs() < 1e-12);
    for c in v["commands"].as_array().expect("commands") {
        assert_eq!(c["step"], 2);
        assert!(
            c["v"].as_f64().expect("v").abs() < 1e-12
                && c["omega"].as_f64().expect("w").abs() < 1e-9
        );
    }
}
