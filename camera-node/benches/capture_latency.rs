//! Capture-to-publication latency of the capture node (a bench binary:
//! `cargo bench -p camera-node --features opencv --bench capture_latency`).
//! The real `run_capture` loop reads a folder holding a 1280x960 frame at
//! 30 fps, detects it and publishes; a subscriber in the same process (same
//! clock) receives each image-points message through a Zenoh router over a
//! unix socket and takes `receive time - capture_time_s` (detection,
//! encoding, two hops through the router).

use protocol::transport::ZenohContext;
use std::time::Duration;

use anyhow::Result;
use camera_node::markers::MarkerConfig;
use camera_node::node::{run_capture, CaptureOptions};
use camera_node::vision::capture::SourceSpec;
use camera_node::vision::detect::Detector;
use protocol::transport::{block_on, decode_sample, unix_time_s, ConnectArgs, Mode};
use protocol::{ImagePoints, Keys};

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() -> Result<()> {
    let dir = std::env::temp_dir().join(format!("rdv-capture-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames)?;
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fig5-start.png");
    for i in 0..10 {
        std::fs::copy(&sample, frames.join(format!("frame-{i:02}.png")))?;
    }
    let endpoint = format!("unixsock-stream/{}", dir.join("router.sock").display());
    let namespace = format!("bench/capture-{}", std::process::id());
    block_on(async move {
        let keys = Keys::new(&namespace)?;
        let _router = ConnectArgs {
            mode: Some(Mode::Router),
            listen: vec![endpoint.clone()],
            ..ConnectArgs::default()
        }
        .open()
        .await?;
        let client = || ConnectArgs {
            mode: Some(Mode::Client),
            connect: vec![endpoint.clone()],
            namespace: namespace.clone(),
            ..ConnectArgs::default()
        };
        let camera_session = client().open().await?;
        let observer = client().open().await?;
        let sub = observer
            .declare_subscriber(keys.camera_points("cam0"))
            .await
            .zenoh_context("zenoh")?;
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let node_keys = keys.clone();
        let node = tokio::spawn(async move {
            let detector = Detector::new(MarkerConfig::default()).expect("detector");
            run_capture(
                &camera_session,
                &node_keys,
                "cam0",
                SourceSpec::Folder(frames),
                detector,
                CaptureOptions {
                    file_fps: Some(30.0),
                    repeat: true,
                    retry: Duration::from_millis(200),
                    images: camera_node::node::ImageOptions::NONE,
                },
                async {
                    let _ = stop_rx.await;
                },
            )
            .await
        });
        let mut latency_ms = Vec::new();
        let warmup = 20;
        while latency_ms.len() < 300 + warmup {
            let sample = tokio::time::timeout(Duration::from_secs(10), sub.recv_async())
                .await?
                .zenoh_context("zenoh")?;
            let now = unix_time_s();
            let msg: ImagePoints = decode_sample(&sample)?;
            assert_eq!(msg.observations.robots.len(), 4);
            latency_ms.push((now - msg.capture_time_s) * 1000.0);
        }
        let _ = stop_tx.send(());
        let counters = node.await??;
        let mut l = latency_ms.split_off(warmup);
        println!(
            "capture -> image points received: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over {} frames ({} published)",
            percentile(&mut l, 0.5),
            percentile(&mut l, 0.99),
            percentile(&mut l, 1.0),
            l.len(),
            counters.sent
        );
        Ok(())
    })?;
    let _ = std::fs::remove_dir_all(dir);
    Ok(())
}
