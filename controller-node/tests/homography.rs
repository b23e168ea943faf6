//! The robots' homography and the desired points against independent references.

use controller_node::error::GeometryError;
use controller_node::formation::{
    distance_error_percent, fit_robot_homography, formation_error_percent,
};
use controller_node::geometry::RectifiedPoint;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn similarity(p: RectifiedPoint, s: f64, th: f64, tx: f64, ty: f64) -> RectifiedPoint {
    // The constrained form: [s cos, s sin; -s sin, s cos] p + t.
    let (c, sn) = (s * th.cos(), s * th.sin());
    RectifiedPoint::new(c * p.x + sn * p.y + tx, -sn * p.x + c * p.y + ty)
}

fn random_points(rng: &mut ChaCha8Rng, n: usize) -> Vec<RectifiedPoint> {
    (0..n)
        .map(|_| RectifiedPoint::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)))
        .collect()
}

/// The generic least-squares solve of eq. (9), the 2N x 4 system, by SVD.
fn svd_solve(current: &[RectifiedPoint], target: &[RectifiedPoint]) -> [f64; 4] {
    let n = current.len();
    let mut a = DMatrix::zeros(2 * n, 4);
    let mut b = DVector::zeros(2 * n);
    for (i, (p, t)) in current.iter().zip(target).enumerate() {
        a.row_mut(2 * i).copy_from_slice(&[p.x, p.y, 1.0, 0.0]);
        a.row_mut(2 * i + 1).copy_from_slice(&[p.y, -p.x, 0.0, 1.0]);
        b[2 * i] = t.x;
        b[2 * i + 1] = t.y;
    }
    let x = a.svd(true, true).solve(&b, 1e-14).expect("full rank");
    [x[0], x[1], x[2], x[3]]
}

#[test]
fn recovers_a_known_similarity_from_2_and_100_points() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for n in [2, 100] {
        let current = random_points(&mut rng, n);
        let (s, th, tx, ty) = (1.7, -2.4, 0.3, -1.2);
        let target: Vec<_> = current
            .iter()
            .map(|&p| similarity(p, s, th, tx, ty))
            .collect();
        let fit = fit_robot_homography(&current, &target).expect("fits");
        assert!((fit.scale - s).abs() < 1e-12, "n={n} s={}", fit.scale);
        assert!((fit.rotation - th).abs() < 1e-12);
        assert!((fit.h.h13 - tx).abs() < 1e-12 && (fit.h.h23 - ty).abs() < 1e-12);
        assert!(fit.residual_rms < 1e-9);
    }
}

#[test]
fn equals_the_generic_least_squares_solution() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for n in [2, 3, 5, 17, 400] {
        let current = random_points(&mut rng, n);
        let target = random_points(&mut rng, n);
        let fit = fit_robot_homography(&current, &target).expect("fits");
        let x = svd_solve(&current, &target);
        let got = [fit.h.h11, fit.h.h12, fit.h.h13, fit.h.h23];
        for k in 0..4 {
            assert!(
                (got[k] - x[k]).abs() < 1e-9 * (1.0 + x[k].abs()),
                "n={n} k={k}: {got:?} vs {x:?}"
            );
        }
        // The residual equals the generic solution's.
        let r: f64 = current
            .iter()
            .zip(&target)
            .map(|(p, t)| {
                let q = fit.h.apply(*p);
                (q.x - t.x).powi(2) + (q.y - t.y).powi(2)
            })
            .sum::<f64>();
        assert!(((r / n as f64).sqrt() - fit.residual_rms).abs() < 1e-9);
    }
}

#[test]
fn degenerate_inputs_are_named_errors() {
    let p = RectifiedPoint::new(1.0, 2.0);
    let q = RectifiedPoint::new(3.0, -1.0);
    assert_eq!(
        fit_robot_homography(&[p], &[q]),
        Err(GeometryError::TooFewCommonRobots { found: 1 })
    );
    assert_eq!(
        fit_robot_homography(&[], &[]),
        Err(GeometryError::TooFewCommonRobots { found: 0 })
    );
    assert_eq!(
        fit_robot_homography(&[p, p, p], &[p, q, q]),
        Err(GeometryError::DegenerateRobotSet)
    );
    assert_eq!(
        fit_robot_homography(&[p, q], &[q, q]),
        Err(GeometryError::DegenerateTarget)
    );
    let nan = RectifiedPoint::new(f64::NAN, 0.0);
    assert!(matches!(
        fit_robot_homography(&[p, nan], &[p, q]),
        Err(GeometryError::NonFinite(_))
    ));
}

/// Desired points equal the target shape moved by the least-squares rotation
/// onto the current centroid, computed independently (Procrustes by angle
/// search on the floor coordinates).
#[test]
fn desired_points_are_the_target_shape_rotated_onto_the_current_centroid() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // A square of side 0.4 as the target, robots anywhere.
    let target = [(0.0, 0.0), (0.4, 0.0), (0.4, 0.4), (0.0, 0.4)]
        .map(|(x, y)| RectifiedPoint::new(x + 2.0, y - 1.0));
    for _ in 0..50 {
        let current = random_points(&mut rng, 4);
        let fit = fit_robot_homography(&current, &target).expect("fits");
        let c = centroid(&current);
        let ct = centroid(&target);
        // Independent: the rotation phi minimising sum |R(phi)(t - ct) - (p - c)|^2,
        // by a fine search refined by golden section.
        let cost = |phi: f64| -> f64 {
            current
                .iter()
                .zip(&target)
                .map(|(p, t)| {
                    let (dx, dy) = (t.x - ct.x, t.y - ct.y);
                    let (rx, ry) = (
                        phi.cos() * dx - phi.sin() * dy,
                        phi.sin() * dx + phi.cos() * dy,
                    );
                    (rx - (p.x - c.x)).powi(2) + (ry - (p.y - c.y)).powi(2)
                })
                .sum()
        };
        let best = (0..3600)
            .map(|k| k as f64 * std::f64::consts::TAU / 3600.0)
            .fold((0.0, f64::MAX), |b, phi| {
                let v = cost(phi);
                if v < b.1 {
                    (phi, v)
                } else {
                    b
                }
            });
        let (mut lo, mut hi) = (best.0 - 0.002, best.0 + 0.002);
        for _ in 0..100 {
            let m1 = lo + (hi - lo) / 3.0;
            let m2 = hi - (hi - lo) / 3.0;
            if cost(m1) < cost(m2) {
                hi = m2
            } else {
                lo = m1
            }
        }
        let phi = (lo + hi) / 2.0;
        for t in &target {
            let d = fit.desired_point(*t);
            let (dx, dy) = (t.x - ct.x, t.y - ct.y);
            let want = RectifiedPoint::new(
                c.x + phi.cos() * dx - phi.sin() * dy,
                c.y + phi.sin() * dx + phi.cos() * dy,
            );
            assert!(d.distance(want) < 1e-6, "{d:?} vs {want:?}");
        }
        // H^d maps the desired points onto the target points exactly.
        let hd = fit.target_homography();
        for t in &target {
            let back = hd.apply(fit.desired_point(*t));
            assert!(back.distance(*t) < 1e-12);
        }
        assert!((hd.scale() - 1.0).abs() < 1e-12);
    }
}

fn centroid(p: &[RectifiedPoint]) -> RectifiedPoint {
    let n = p.len() as f64;
    RectifiedPoint::new(
        p.iter().map(|q| q.x).sum::<f64>() / n,
        p.iter().map(|q| q.y).sum::<f64>() / n,
    )
}

#[test]
fn formation_metrics_by_hand() {
    // Desired: unit square. Current: one corner 0.1 off.
    let d =
        [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(x, y)| RectifiedPoint::new(x, y));
    let mut c = d;
    c[1].x = 1.1;
    // RMS error = sqrt(0.01 / 4) = 0.05; RMS radius of the square = sqrt(0.5).
    let e = formation_error_percent(&c, &d, 0.5f64.sqrt());
    assert!((e - 100.0 * 0.05 / 0.5f64.sqrt()).abs() < 1e-12);
    // Distances changed: 0-1: 1.1 (10%), 1-2: sqrt(1.01) vs 1, 1-3: sqrt(1.21+1) vs sqrt(2).
    let want = 100.0
        * (0.1 + (1.01f64.sqrt() - 1.0) + ((2.21f64.sqrt() - 2f64.sqrt()) / 2f64.sqrt()))
        / 6.0;
    assert!((distance_error_percent(&c, &d) - want).abs() < 1e-12);
}

proptest! {
    #[test]
    fn maps_centroid_to_centroid(pts in prop::collection::vec((-10.0..10.0f64, -10.0..10.0f64, -10.0..10.0f64, -10.0..10.0f64), 2..40)) {
        let current: Vec<_> = pts.iter().map(|p| RectifiedPoint::new(p.0, p.1)).collect();
        let target: Vec<_> = pts.iter().map(|p| RectifiedPoint::new(p.2, p.3)).collect();
        if let Ok(fit) = fit_robot_homography(&current, &target) {
            let m = fit.h.apply(centroid(&current));
            let ct = centroid(&target);
            prop_assert!(m.distance(ct) < 1e-9 * (1.0 + ct.x.abs() + ct.y.abs()));
        }
    }

    #[test]
    fn identity_when_current_equals_target(pts in prop::collection::vec((-10.0..10.0f64, -10.0..10.0f64), 2..40)) {
        let current: Vec<_> = pts.iter().map(|p| RectifiedPoint::new(p.0, p.1)).collect();
        if let Ok(fit) = fit_robot_homography(&current, &current) {
            prop_assert!((fit.scale - 1.0).abs() < 1e-9);
            prop_assert!(fit.rotation.abs() < 1e-9);
            for p in &current {
                prop_assert!(fit.desired_point(*p).distance(*p) < 1e-9);
            }
        }
    }
}
