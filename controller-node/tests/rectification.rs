//! Rectification against the ground truth of an independent pinhole camera.

mod common;

use common::{Pinhole, LANDMARKS};
use controller_node::error::LandmarkProblem;
use controller_node::geometry::RectifiedPoint;
use controller_node::rectify::{
    rectify_rectangle, stratified, Orientation, RectangleLayout, RectangleMethod, Rectification,
    Segment, StratifiedInput,
};
use nalgebra::Vector3;
use protocol::{LandmarkObservation, PixelPoint};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const W: f64 = 0.8;
const H: f64 = 0.6;

fn landmarks(cam: &Pinhole, w: f64, h: f64) -> Vec<LandmarkObservation> {
    let corners = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)];
    LANDMARKS
        .iter()
        .zip(corners)
        .map(|(&id, (x, y))| LandmarkObservation {
            id,
            pixel: cam.floor(x, y),
        })
        .collect()
}

/// Largest distance between rectified points and their floor truth, relative
/// to the layout size.
fn worst_error(rect: &Rectification, cam: &Pinhole, rng: &mut ChaCha8Rng, scale: f64) -> f64 {
    (0..50)
        .map(|_| {
            let (x, y) = (
                rng.random_range(-0.2..W + 0.2),
                rng.random_range(-0.2..H + 0.2),
            );
            let r = rect
                .rectify(cam.floor(x, y))
                .expect("floor point rectifies");
            (r.x - x).hypot(r.y - y) / scale
        })
        .fold(0.0, f64::max)
}

/// Both routes give the floor coordinates themselves (the canonical frame)
/// to 1e-9 relative, for random general camera poses, normal and mirrored.
#[test]
fn rectangle_routes_recover_floor_coordinates_in_general_poses() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let layout = RectangleLayout {
        ids: LANDMARKS,
        width: W,
        height: H,
    };
    for trial in 0..300 {
        let mut cam = Pinhole::random(&mut rng, Vector3::new(W / 2.0, H / 2.0, 0.0));
        cam.mirrored = trial % 2 == 1;
        let lms = landmarks(&cam, W, H);
        for method in [RectangleMethod::FourPoint, RectangleMethod::Stratified] {
            let rect = rectify_rectangle(&layout, &lms, method).expect("general pose rectifies");
            let err = worst_error(&rect, &cam, &mut rng, W);
            assert!(
                err < 1e-9,
                "trial {trial} {method:?}: relative error {err:e}"
            );
            let expected = if cam.mirrored {
                Orientation::Mirrored
            } else {
                Orientation::Direct
            };
            assert_eq!(rect.orientation(), expected, "trial {trial}");
        }
    }
}

/// The two routes agree with each other (here exactly, both being the
/// canonical frame), and the aspect ratio alone gives the floor up to scale.
#[test]
fn stratified_and_four_point_agree_with_unknown_size() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let layout = RectangleLayout::with_aspect_ratio(LANDMARKS, W / H);
    for _ in 0..100 {
        let cam = Pinhole::random(&mut rng, Vector3::new(W / 2.0, H / 2.0, 0.0));
        let lms = landmarks(&cam, W, H);
        let a = rectify_rectangle(&layout, &lms, RectangleMethod::FourPoint).expect("rectifies");
        let b = rectify_rectangle(&layout, &lms, RectangleMethod::Stratified).expect("rectifies");
        for _ in 0..20 {
            let (x, y) = (rng.random_range(0.0..W), rng.random_range(0.0..H));
            let p = cam.floor(x, y);
            let (ra, rb) = (
                a.rectify(p).expect("rectifies"),
                b.rectify(p).expect("rectifies"),
            );
            assert!(ra.distance(rb) < 1e-9, "{ra:?} vs {rb:?}");
            // Unit: side c0-c1 has length 1.
            assert!((ra.x - x / W).abs() < 1e-9 && (ra.y - y / W).abs() < 1e-9);
        }
    }
}

/// Round trip floor -> image -> floor, and the image point recovered.
#[test]
fn to_pixel_inverts_rectify() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let layout = RectangleLayout {
        ids: LANDMARKS,
        width: W,
        height: H,
    };
    let cam = Pinhole::random(&mut rng, Vector3::new(0.4, 0.3, 0.0));
    let rect = rectify_rectangle(&layout, &landmarks(&cam, W, H), RectangleMethod::FourPoint)
        .expect("rectifies");
    let px = rect
        .to_pixel(RectifiedPoint::new(0.25, 0.5))
        .expect("finite");
    let truth = cam.floor(0.25, 0.5);
    assert!((px.u - truth.u).abs() < 1e-7 && (px.v - truth.v).abs() < 1e-7);
}

/// The general stratified method on arbitrary floor lines (not a rectangle):
/// rectified points equal the floor up to the similarity fixed by the
/// reference segment, to 1e-9 relative.
#[test]
fn stratified_on_arbitrary_lines_is_a_similarity_of_the_floor() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for trial in 0..200 {
        let mut cam = Pinhole::random(&mut rng, Vector3::new(0.4, 0.4, 0.0));
        cam.mirrored = trial % 3 == 0;
        let mut pt = || (rng.random_range(0.0..0.8), rng.random_range(0.0..0.8));
        let seg = |cam: &Pinhole, a: (f64, f64), b: (f64, f64)| {
            Segment::new(cam.floor(a.0, a.1), cam.floor(b.0, b.1))
        };
        // Parallel pairs: a segment and its translate, in two directions.
        let mut parallel = Vec::new();
        for k in 0..3 {
            let (a, d) = (
                pt(),
                (0.3 * (k as f64 + 0.4).cos(), 0.3 * (k as f64 + 0.4).sin()),
            );
            let off = pt();
            parallel.push([
                seg(&cam, a, (a.0 + d.0, a.1 + d.1)),
                seg(&cam, off, (off.0 + 0.5 * d.0, off.1 + 0.5 * d.1)),
            ]);
        }
        // Orthogonal pairs at random angles.
        let mut orthogonal = Vec::new();
        for k in 0..2 {
            let ang = 0.3 + 1.1 * k as f64;
            let (a, b) = (pt(), pt());
            let d = (0.2 * f64::cos(ang), 0.2 * f64::sin(ang));
            orthogonal.push([
                seg(&cam, a, (a.0 + d.0, a.1 + d.1)),
                seg(&cam, b, (b.0 - d.1, b.1 + d.0)),
            ]);
        }
        let (ra, rb) = ((0.1, 0.2), (0.6, 0.5));
        let length = 2.0;
        let ccw = [
            cam.floor(0.0, 0.0),
            cam.floor(0.5, 0.0),
            cam.floor(0.0, 0.5),
        ];
        let rect = stratified(&StratifiedInput {
            parallel_pairs: &parallel,
            orthogonal_pairs: &orthogonal,
            reference: seg(&cam, ra, rb),
            reference_length: length,
            counter_clockwise: ccw,
        })
        .expect("general pose rectifies");
        // Expected canonical frame: ra at the origin, ra->rb along +x, length 2.
        let (dx, dy) = (rb.0 - ra.0, rb.1 - ra.1);
        let len = dx.hypot(dy);
        let (c, s, k) = (dx / len, dy / len, length / len);
        for _ in 0..20 {
            let (x, y) = pt();
            let got = rect.rectify(cam.floor(x, y)).expect("rectifies");
            let (qx, qy) = (x - ra.0, y - ra.1);
            let want = RectifiedPoint::new(k * (c * qx + s * qy), k * (-s * qx + c * qy));
            assert!(
                got.distance(want) < 1e-9 * length,
                "trial {trial}: {got:?} vs {want:?}"
            );
        }
    }
}

#[test]
fn mirrored_and_direct_images_rectify_to_the_same_frame() {
    let layout = RectangleLayout {
        ids: LANDMARKS,
        width: W,
        height: H,
    };
    let mut cam = Pinhole::looking_at(Vector3::new(0.4, 0.3, 0.0), 2.0, 0.5, 0.3, 0.2, 6.0);
    let direct = rectify_rectangle(&layout, &landmarks(&cam, W, H), RectangleMethod::Stratified)
        .expect("ok");
    cam.mirrored = true;
    let mirrored = rectify_rectangle(&layout, &landmarks(&cam, W, H), RectangleMethod::Stratified)
        .expect("ok");
    assert_eq!(direct.orientation().sigma(), 1.0);
    assert_eq!(mirrored.orientation().sigma(), -1.0);
    let p = mirrored.rectify(cam.floor(0.7, 0.1)).expect("rectifies");
    assert!((p.x - 0.7).abs() < 1e-9 && (p.y - 0.1).abs() < 1e-9);
}

#[test]
fn degenerate_landmarks_are_named() {
    let layout = RectangleLayout::with_aspect_ratio(LANDMARKS, 1.0);
    let lm = |id, u, v| LandmarkObservation {
        id,
        pixel: PixelPoint::new(u, v),
    };
    let square = vec![
        lm(100, 100.0, 500.0),
        lm(101, 500.0, 500.0),
        lm(102, 500.0, 100.0),
        lm(103, 100.0, 100.0),
    ];
    for method in [RectangleMethod::FourPoint, RectangleMethod::Stratified] {
        assert!(rectify_rectangle(&layout, &square, method).is_ok());
        let missing: Vec<_> = square[..3].to_vec();
        assert_eq!(
            rectify_rectangle(&layout, &missing, method),
            Err(LandmarkProblem::Missing(103))
        );
        let mut swapped = square.clone();
        swapped.swap(1, 2);
        swapped[1].id = 101;
        swapped[2].id = 102;
        assert_eq!(
            rectify_rectangle(&layout, &swapped, method),
            Err(LandmarkProblem::NotConvex)
        );
        let mut collinear = square.clone();
        collinear[2].pixel = PixelPoint::new(900.0, 500.0);
        assert_eq!(
            rectify_rectangle(&layout, &collinear, method),
            Err(LandmarkProblem::Collinear)
        );
    }
    let bad = RectangleLayout {
        ids: LANDMARKS,
        width: 0.0,
        height: 1.0,
    };
    assert_eq!(
        rectify_rectangle(&bad, &square, RectangleMethod::FourPoint),
        Err(LandmarkProblem::BadReferenceLength)
    );
}

#[test]
fn stratified_needs_two_directions() {
    let s = Segment::new(PixelPoint::new(0.0, 0.0), PixelPoint::new(10.0, 0.0));
    let t = Segment::new(PixelPoint::new(0.0, 5.0), PixelPoint::new(10.0, 5.0));
    let o = Segment::new(PixelPoint::new(0.0, 0.0), PixelPoint::new(0.0, 10.0));
    let input = |pp: &[[Segment; 2]]| {
        stratified(&StratifiedInput {
            parallel_pairs: pp,
            orthogonal_pairs: &[[s, o], [t, o]],
            reference: s,
            reference_length: 1.0,
            counter_clockwise: [s.a, s.b, o.b],
        })
        .map(|_| ())
    };
    assert_eq!(
        input(&[[s, t]]),
        Err(LandmarkProblem::TooFewLinePairs {
            what: "parallel",
            needed: 2,
            given: 1
        })
    );
    assert_eq!(
        input(&[[s, t], [t, s]]),
        Err(LandmarkProblem::NoVanishingLine)
    );
}
