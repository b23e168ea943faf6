//! The hot path allocates nothing per robot: after the first update has
//! grown the buffers, an update with the 4-point route allocates nothing at
//! all, and the stratified route a constant number of times whatever N.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use controller_node::control::{ControlConfig, FormationController, Target};
use controller_node::rectify::{RectangleLayout, RectangleMethod, RectificationMode};
use protocol::{ImageObservations, ImageSize, LandmarkObservation, PixelPoint, RobotObservation};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn obs(n: usize, shift: f64) -> ImageObservations {
    let robots = (0..n as u32)
        .map(|id| {
            let (x, y) = (
                100.0 + (id % 100) as f64 * 9.0 + shift,
                100.0 + (id / 100) as f64 * 3.0,
            );
            RobotObservation {
                id,
                pixel: PixelPoint::new(x, y),
                front: Some(PixelPoint::new(x + 1.0, y - 2.0)),
            }
        })
        .collect();
    let corners = [(50.0, 900.0), (1200.0, 880.0), (1100.0, 40.0), (80.0, 60.0)];
    let landmarks = corners
        .iter()
        .enumerate()
        .map(|(i, &(u, v))| LandmarkObservation {
            id: 100 + i as u32,
            pixel: PixelPoint::new(u, v),
        })
        .collect();
    ImageObservations {
        image_size: ImageSize::new(1280, 960),
        robots,
        landmarks,
    }
}

fn allocations_per_update(n: usize, method: RectangleMethod) -> usize {
    let mode = RectificationMode::Rectangle {
        layout: RectangleLayout {
            ids: [100, 101, 102, 103],
            width: 1.0,
            height: 1.0,
        },
        method,
    };
    let target = Target::new(&obs(n, 0.0), &mode).expect("target");
    let mut ctl = FormationController::new(ControlConfig::default(), mode, target);
    let current = obs(n, 37.0);
    ctl.update(&current).expect("usable");
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..5 {
        ctl.update(&current).expect("usable");
    }
    (ALLOCATIONS.load(Ordering::Relaxed) - before) / 5
}

#[test]
fn update_allocation_does_not_grow_with_robots() {
    assert_eq!(allocations_per_update(4, RectangleMethod::FourPoint), 0);
    assert_eq!(allocations_per_update(4000, RectangleMethod::FourPoint), 0);
    let small = allocations_per_update(4, RectangleMethod::Stratified);
    let large = allocations_per_update(4000, RectangleMethod::Stratified);
    assert_eq!(small, large);
    assert!(small <= 8, "{small}");
}
