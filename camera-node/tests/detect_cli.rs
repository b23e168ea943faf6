//! `camera-node detect` on the committed sample images (rendered from the
//! fig5 and hand-held scenarios, the latter blurred, noisy and 8 mm vs
//! 4.8 mm): the ids and positions it prints against the true projections
//! saved beside them, and clear errors for unusable files.
#![cfg(feature = "opencv")]

use std::path::PathBuf;
use std::process::Command;

use protocol::ImageObservations;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn detect(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_camera-node"))
        .arg("detect")
        .args(args)
        .output()
        .expect("camera-node runs")
}

#[test]
fn samples_give_the_true_ids_and_positions() {
    for sample in [
        "fig5-start",
        "fig5-target",
        "hand-held-start",
        "hand-held-target",
    ] {
        let image = data(&format!("{sample}.png"));
        let config = data("camera.toml");
        let out = detect(&[
            image.to_str().unwrap(),
            "--camera-config",
            config.to_str().unwrap(),
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{sample}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let seen: ImageObservations =
            serde_json::from_slice(&out.stdout).expect("observation JSON");
        let truth: ImageObservations = serde_json::from_str(
            &std::fs::read_to_string(data(&format!("{sample}.truth.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(seen.image_size, truth.image_size);
        let ids = |o: &ImageObservations| o.robots.iter().map(|r| r.id).collect::<Vec<_>>();
        assert_eq!(ids(&seen), ids(&truth), "{sample}: robot ids");
        let lids = |o: &ImageObservations| o.landmarks.iter().map(|r| r.id).collect::<Vec<_>>();
        assert_eq!(lids(&seen), lids(&truth), "{sample}: landmark ids");
        for (s, t) in seen.robots.iter().zip(&truth.robots) {
            let d = (s.pixel.u - t.pixel.u).hypot(s.pixel.v - t.pixel.v);
            assert!(d < 0.5, "{sample}: robot {} is {d} px off", s.id);
            let (sf, tf) = (s.front.unwrap(), t.front.unwrap());
            let a = (sf.v - s.pixel.v).atan2(sf.u - s.pixel.u);
            let b = (tf.v - t.pixel.v).atan2(tf.u - t.pixel.u);
            let e = ((a - b + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI)
                .abs()
                .to_degrees();
            assert!(e < 2.0, "{sample}: robot {} heading {e} deg off", s.id);
        }
        for (s, t) in seen.landmarks.iter().zip(&truth.landmarks) {
            let d = (s.pixel.u - t.pixel.u).hypot(s.pixel.v - t.pixel.v);
            assert!(d < 0.5, "{sample}: landmark {} is {d} px off", s.id);
        }
    }
}

#[test]
fn unusable_files_and_configs_fail_with_the_reason() {
    let dir = std::env::temp_dir().join(format!("rdv-detect-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let empty = dir.join("empty.jpg");
    std::fs::write(&empty, b"").unwrap();
    let text = dir.join("readme.png");
    std::fs::write(&text, b"hello").unwrap();
    let truncated = dir.join("truncated.png");
    let png = std::fs::read(data("fig5-start.png")).unwrap();
    std::fs::write(&truncated, &png[..200]).unwrap();
    let bad_config = dir.join("camera.toml");
    std::fs::write(&bad_config, "[markers]\nrobot_size_m = -1\n").unwrap();
    let missing = dir.join("nothing-here.png");
    let sample = data("fig5-start.png");
    let cases: [(&[&str], &str); 5] = [
        (&[missing.to_str().unwrap()], "No such file"),
        (&[empty.to_str().unwrap()], "empty"),
        (&[text.to_str().unwrap()], "not an image"),
        (&[truncated.to_str().unwrap()], "not an image"),
        (
            &[
                sample.to_str().unwrap(),
                "--camera-config",
                bad_config.to_str().unwrap(),
            ],
            "markers.robot_size_m",
        ),
    ];
    for (args, words) in cases {
        let out = detect(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(words), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(dir);
}
