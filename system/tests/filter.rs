//! The measurement filter against the paper's law on every frame, in the
//! noise sweep's runs (`system::sweep`: fig5 for its whole duration, five
//! seeds per level, the same seeds both ways). Ground truth from the world.

use system::sweep::{sweep_in_process, SweepLevel};

fn fig5() -> String {
    let path = format!("{}/../scenarios/fig5.toml", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(path).expect("fig5")
}

fn pair(levels: &[SweepLevel], sigma: f64) -> (&SweepLevel, &SweepLevel) {
    let find = |f: bool| {
        levels
            .iter()
            .find(|l| l.sigma_px == sigma && l.filtered == f)
            .expect("level")
    };
    (find(false), find(true))
}

#[test]
fn filtering_halves_the_final_distance_error_under_noise() {
    let levels = sweep_in_process(&fig5(), &[3.0, 10.0], 5).expect("sweep");
    for sigma in [3.0, 10.0] {
        let (raw, filtered) = pair(&levels, sigma);
        let (r, f) = (
            SweepLevel::mean(&raw.distance_error_percent),
            SweepLevel::mean(&filtered.distance_error_percent),
        );
        let (jr, jf) = (
            SweepLevel::mean(&raw.heading_jitter_deg),
            SweepLevel::mean(&filtered.heading_jitter_deg),
        );
        eprintln!("sigma {sigma}: raw {r:.3} %, filtered {f:.3} %; jitter {jr:.2} / {jf:.2} deg");
        // Measured: 0.361 -> 0.127 % at 3 px, 1.690 -> 0.405 % at 10 px
        // (0.414 -> 0.131 % and 1.529 -> 0.405 % since the filter's
        // margin and look-ahead were lowered).
        assert!(f <= 0.5 * r, "sigma {sigma}: filtered {f} vs raw {r}");
        // The jitter only at 3 px (measured 72.05 -> 25.48 degrees): from
        // about 4 px on neither run nears step 2, and the jitter is step
        // 1's robots turning toward goals a few millimetres away, tens of
        // degrees either way (docs/SIMULATION.md, the noise sweep: at 10
        // px 76.07 / 72.34 degrees once, 71.19 / 72.28 since).
        if sigma == 3.0 {
            assert!(jf < 0.5 * jr, "sigma {sigma}: jitter {jf} vs {jr}");
        }
    }
}

#[test]
fn without_noise_the_filter_changes_nothing_that_matters() {
    let levels = sweep_in_process(&fig5(), &[0.0], 5).expect("sweep");
    let (raw, filtered) = pair(&levels, 0.0);
    assert_eq!(raw.converged, 5);
    assert_eq!(filtered.converged, 5);
    for (k, (r, f)) in raw
        .formation_error_percent
        .iter()
        .zip(&filtered.formation_error_percent)
        .enumerate()
    {
        eprintln!("seed {k}: formation error raw {r:.4} %, filtered {f:.4} %");
        assert!((r - f).abs() <= 0.02, "seed {k}: {r} vs {f}");
    }
    for (k, (r, f)) in raw
        .distance_error_percent
        .iter()
        .zip(&filtered.distance_error_percent)
        .enumerate()
    {
        assert!((r - f).abs() <= 0.02, "seed {k}: distance {r} vs {f}");
    }
}
