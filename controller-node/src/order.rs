//! An order of arrival for enclosed places: a place its neighbours would
//! wall in is reached first, its walls waiting a little outside.
//!
//! In a dense formation some places cannot be reached once their
//! neighbours stand at theirs: the star's centre inside its first ring, a
//! grid's inner places. [`crate::spread`] opens such formations by a
//! common factor, but only as far as the arena lets it; in a full arena it
//! can hardly spread at all. So, once per target, the places are peeled
//! from the outside: a place is *open* when a robot's centre could reach
//! it from far away while every other place is taken, keeping `2 r +
//! clearance / 2` from each (the distance the filter keeps between two
//! centres); the open places form layer 0 and leave, the places then open
//! layer 1, and so on. A place of a layer above 0 is *enclosed*, and its
//! *walls* are the places whose discs bound the pocket it sits in or meet
//! its own disc (under `2 w` away).
//!
//! While the robots reach the formation (step 1), a robot whose place is a
//! wall of an enclosed place of a higher layer has its desired point kept
//! outside a circle about that place, wide enough that the walls standing
//! on it leave a robot's width between any two (`max(rho + w, w /
//! sin(pi / m))`, `rho` the farthest wall, `m` the walls, `w = 2 r +
//! clearance / 2`). The hold ends for good once the enclosed place's robot
//! is within [`SafetyConfig::order_there_m`] of it, or when that robot has
//! not come a centimetre closer for [`SafetyConfig::spread_stall_s`]: the
//! order only reorders, it never waits for ever. The safety filter still
//! keeps every pair apart; this only saves it the deadlocks it would have
//! to break.
//!
//! No I/O, no clock: the time is the frame's.

use crate::geometry::RectifiedPoint;
use crate::safety::SafetyConfig;
use crate::spread::Progress;

/// Places above this many are not ordered (the peeling's grid grows with
/// the formation's area; a formation that large is left to the filter).
pub const MAX_PLACES: usize = 400;

/// One enclosed place's wait.
#[derive(Debug, Clone, PartialEq)]
struct Wait {
    place: usize,
    layer: u32,
    // The circle about the place its walls stay outside, metres.
    radius_m: f64,
    walls: Vec<usize>,
    open: bool,
    progress: Progress,
}

/// The order of arrival of one target's places (module docs).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Order {
    // Per place: its layer (0: open with every other place taken).
    layers: Vec<u32>,
    waits: Vec<Wait>,
}

impl Order {
    /// No order: every place open.
    pub fn none() -> Order {
        Order::default()
    }

    /// The order of `places` (metres, on the target's floor frame) under
    /// `config` (`order` off, or more than [`MAX_PLACES`] places: none).
    pub fn new(config: &SafetyConfig, places: &[RectifiedPoint]) -> Order {
        if !config.order || places.len() < 3 || places.len() > MAX_PLACES {
            return Order::none();
        }
        let w = 2.0 * config.robot_radius_m + config.clearance_m / 2.0;
        if !(w > 0.0) {
            return Order::none();
        }
        let grid = Grid::around(places, w);
        let n = places.len();
        let mut layers = vec![u32::MAX; n];
        let mut present = vec![true; n];
        let mut waits = Vec::new();
        let mut layer = 0u32;
        let mut marks = Marks {
            seen: vec![0u32; grid.nx * grid.ny],
            stamp: 0,
        };
        while present.iter().any(|&p| p) {
            let cover = grid.cover(places, &present, w);
            let outside = grid.outside(&cover);
            let mut opened = Vec::new();
            for q in (0..n).filter(|&q| present[q]) {
                marks.stamp += 1;
                let (open, pocket) = grid.reach(places, &cover, &outside, q, w, &mut marks);
                if open {
                    opened.push(q);
                } else if layer == 0 {
                    waits.push(Wait {
                        place: q,
                        layer: 0,
                        radius_m: 0.0,
                        walls: grid.walls(places, &pocket, q, w),
                        open: true,
                        progress: Progress::NONE,
                    });
                }
            }
            if opened.is_empty() {
                // Cannot happen (the outermost place is always open); all
                // that is left shares the layer.
                opened = (0..n).filter(|&q| present[q]).collect();
            }
            for q in opened {
                layers[q] = layer;
                present[q] = false;
            }
            layer += 1;
        }
        for wait in &mut waits {
            wait.layer = layers[wait.place];
            let q = places[wait.place];
            // Only walls that arrive later hold back.
            wait.walls.retain(|&p| layers[p] < wait.layer);
            let m = wait.walls.len();
            let rho = wait
                .walls
                .iter()
                .fold(0.0f64, |r, &p| r.max(places[p].distance(q)));
            let spaced = match m {
                0..=1 => 0.0,
                _ => w / (std::f64::consts::PI / m as f64).sin(),
            };
            wait.radius_m = (rho + w).max(spaced);
        }
        waits.retain(|w| !w.walls.is_empty());
        // A pocket of its own only: where two waits share a wall, or a
        // wall waits itself (a grid's inner places), the walls' circles
        // would push them against each other.
        let lone: Vec<bool> = waits
            .iter()
            .enumerate()
            .map(|(i, a)| {
                waits.iter().enumerate().all(|(j, b)| {
                    i == j
                        || (!b.walls.contains(&a.place)
                            && !a.walls.contains(&b.place)
                            && a.walls.iter().all(|p| !b.walls.contains(p)))
                })
            })
            .collect();
        let mut lone = lone.into_iter();
        waits.retain(|_| lone.next().unwrap_or(false));
        Order { layers, waits }
    }

    /// Whether some place still waits for its robot.
    pub fn active(&self) -> bool {
        self.waits.iter().any(|w| w.open)
    }

    /// The places' layers (0: open with every other place taken; empty
    /// without an order).
    pub fn layers(&self) -> &[u32] {
        &self.layers
    }

    /// The enclosed places still waiting for their robots.
    pub fn waiting(&self) -> impl Iterator<Item = usize> + '_ {
        self.waits.iter().filter(|w| w.open).map(|w| w.place)
    }

    /// One frame at time `now_s`: `places[j]` is place `j` as the law puts
    /// it this frame; the robot seen `c`-th stands at `current[c]`, goes
    /// to place `place[c]` and is driven to `desired[c]`, which is moved
    /// out of the circle of each enclosed place it walls while that place
    /// waits (module docs). The waits end first where their robots have
    /// arrived or stalled.
    pub fn hold(
        &mut self,
        config: &SafetyConfig,
        places: &[RectifiedPoint],
        place: &[usize],
        current: &[RectifiedPoint],
        desired: &mut [RectifiedPoint],
        now_s: f64,
    ) {
        for wait in self.waits.iter_mut().filter(|w| w.open) {
            let Some(c) = place.iter().position(|&p| p == wait.place) else {
                continue;
            };
            let far = current[c].distance(places[wait.place]);
            let since = wait.progress.update(far, now_s);
            if !(far >= config.order_there_m) || since > config.spread_stall_s {
                wait.open = false;
            }
        }
        for wait in self.waits.iter().filter(|w| w.open) {
            let Some(&q) = places.get(wait.place) else {
                continue;
            };
            for (c, &p) in place.iter().enumerate() {
                if !wait.walls.contains(&p) {
                    continue;
                }
                let d = desired[c];
                let (dx, dy) = (d.x - q.x, d.y - q.y);
                let r = dx.hypot(dy);
                if r >= wait.radius_m {
                    continue;
                }
                desired[c] = match r > 1e-9 {
                    true => RectifiedPoint::new(
                        q.x + dx * wait.radius_m / r,
                        q.y + dy * wait.radius_m / r,
                    ),
                    // On the place itself: out along the robot's side.
                    false => {
                        let (ex, ey) = (current[c].x - q.x, current[c].y - q.y);
                        let e = ex.hypot(ey).max(1e-9);
                        RectifiedPoint::new(
                            q.x + ex * wait.radius_m / e,
                            q.y + ey * wait.radius_m / e,
                        )
                    }
                };
            }
        }
    }
}

/// The grid the places are peeled on: cells of a quarter of the
/// clearance, over the places' bounding box and a border.
struct Grid {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
}

// The cells one flood has been to: those marked with the flood's stamp.
struct Marks {
    seen: Vec<u32>,
    stamp: u32,
}

impl Grid {
    fn around(places: &[RectifiedPoint], w: f64) -> Grid {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in places {
            lo = [lo[0].min(p.x), lo[1].min(p.y)];
            hi = [hi[0].max(p.x), hi[1].max(p.y)];
        }
        // Fine enough that a gap of a clearance between two discs shows;
        // never more than about 600 cells a side.
        let span = (hi[0] - lo[0]).max(hi[1] - lo[1]) + 2.0 * w;
        let cell = (w / 20.0).max(span / 600.0);
        let border = w + 3.0 * cell;
        let nx = ((hi[0] - lo[0] + 2.0 * border) / cell).ceil() as usize + 1;
        let ny = ((hi[1] - lo[1] + 2.0 * border) / cell).ceil() as usize + 1;
        Grid {
            x0: lo[0] - border,
            y0: lo[1] - border,
            cell,
            nx,
            ny,
        }
    }

    fn centre(&self, i: usize) -> (f64, f64) {
        let (ix, iy) = (i % self.nx, i / self.nx);
        (
            self.x0 + (ix as f64 + 0.5) * self.cell,
            self.y0 + (iy as f64 + 0.5) * self.cell,
        )
    }

    fn index(&self, p: RectifiedPoint) -> usize {
        let ix = (((p.x - self.x0) / self.cell) as usize).min(self.nx - 1);
        let iy = (((p.y - self.y0) / self.cell) as usize).min(self.ny - 1);
        iy * self.nx + ix
    }

    fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> {
        let (nx, ny) = (self.nx, self.ny);
        let (ix, iy) = (i % nx, i / nx);
        [
            (ix > 0).then(|| i - 1),
            (ix + 1 < nx).then(|| i + 1),
            (iy > 0).then(|| i - nx),
            (iy + 1 < ny).then(|| i + nx),
        ]
        .into_iter()
        .flatten()
    }

    // Per cell: how many present places' discs of radius w cover its
    // centre.
    fn cover(&self, places: &[RectifiedPoint], present: &[bool], w: f64) -> Vec<u16> {
        let mut cover = vec![0u16; self.nx * self.ny];
        let reach = (w / self.cell).ceil() as isize + 1;
        for (p, _) in places.iter().zip(present).filter(|(_, &on)| on) {
            let c = self.index(*p) as isize;
            let (cx, cy) = (c % self.nx as isize, c / self.nx as isize);
            for iy in (cy - reach).max(0)..(cy + reach + 1).min(self.ny as isize) {
                for ix in (cx - reach).max(0)..(cx + reach + 1).min(self.nx as isize) {
                    let i = iy as usize * self.nx + ix as usize;
                    let (x, y) = self.centre(i);
                    if (x - p.x).hypot(y - p.y) < w {
                        cover[i] = cover[i].saturating_add(1);
                    }
                }
            }
        }
        cover
    }

    // The free cells joined to the grid's edge.
    fn outside(&self, cover: &[u16]) -> Vec<bool> {
        let mut seen = vec![false; cover.len()];
        let mut stack = Vec::new();
        for i in 0..cover.len() {
            let (ix, iy) = (i % self.nx, i / self.nx);
            let edge = ix == 0 || iy == 0 || ix + 1 == self.nx || iy + 1 == self.ny;
            if edge && cover[i] == 0 {
                seen[i] = true;
                stack.push(i);
            }
        }
        while let Some(i) = stack.pop() {
            for k in self.neighbours(i) {
                if !seen[k] && cover[k] == 0 {
                    seen[k] = true;
                    stack.push(k);
                }
            }
        }
        seen
    }

    // Whether place `q` is joined to the outside with its own disc taken
    // away, and, where it is not, the cells of its pocket.
    fn reach(
        &self,
        places: &[RectifiedPoint],
        cover: &[u16],
        outside: &[bool],
        q: usize,
        w: f64,
        marks: &mut Marks,
    ) -> (bool, Vec<usize>) {
        let stamp = marks.stamp;
        let p = places[q];
        let free = |i: usize| {
            let n = cover[i];
            n == 0
                || (n == 1 && {
                    let (x, y) = self.centre(i);
                    (x - p.x).hypot(y - p.y) < w
                })
        };
        let start = self.index(p);
        if !free(start) {
            // Another disc covers the place itself (an infeasible
            // formation): leave it to the filter.
            return (true, Vec::new());
        }
        let mut pocket = vec![start];
        marks.seen[start] = stamp;
        let mut next = 0;
        while next < pocket.len() {
            let i = pocket[next];
            next += 1;
            if outside[i] {
                return (true, Vec::new());
            }
            for k in self.neighbours(i) {
                if marks.seen[k] != stamp && free(k) {
                    marks.seen[k] = stamp;
                    pocket.push(k);
                }
            }
        }
        (false, pocket)
    }

    // The places other than `q` whose discs bound the pocket.
    fn walls(&self, places: &[RectifiedPoint], pocket: &[usize], q: usize, w: f64) -> Vec<usize> {
        let touch = w + 1.5 * self.cell;
        let mut walls: Vec<usize> = Vec::new();
        for (j, p) in places.iter().enumerate() {
            if j == q {
                continue;
            }
            // Its disc meets the pocket, or meets the disc of the place
            // itself (the ring about it, which the pocket may not touch:
            // a grid's diagonal neighbours).
            let near = p.distance(places[q]) < 2.0 * w
                || pocket.iter().any(|&i| {
                    let (x, y) = self.centre(i);
                    (x - p.x).hypot(y - p.y) < touch
                });
            if near {
                walls.push(j);
            }
        }
        walls
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(x: f64, y: f64) -> RectifiedPoint {
        RectifiedPoint::new(x, y)
    }

    /// The study's star: a centre and five rays, 0.16 m between rings.
    fn star(rings: usize, step: f64) -> Vec<RectifiedPoint> {
        let mut v = vec![pt(0.0, 0.0)];
        for ring in 1..=rings {
            for ray in 0..5 {
                let a = std::f64::consts::FRAC_PI_2 + 2.0 * std::f64::consts::PI * ray as f64 / 5.0;
                v.push(pt(
                    ring as f64 * step * a.cos(),
                    ring as f64 * step * a.sin(),
                ));
            }
        }
        v
    }

    /// The star's centre is walled in by its first ring (neighbours
    /// 2 0.16 sin 36 = 0.188 m apart, under 2 w = 0.27 m); every other
    /// place is open. The circle: the walls on it 0.16 + w = 0.295 m
    /// out, 2 0.295 sin 36 = 0.347 m apart, room for a robot between
    /// any two; sin(pi / 5) w is smaller.
    #[test]
    fn the_stars_centre_is_reached_first() {
        let c = SafetyConfig::default();
        let o = Order::new(&c, &star(3, 0.16));
        assert_eq!(o.layers()[0], 1);
        assert!(o.layers()[1..].iter().all(|&l| l == 0), "{:?}", o.layers());
        assert_eq!(o.waits.len(), 1);
        let wait = &o.waits[0];
        assert_eq!(wait.walls, vec![1, 2, 3, 4, 5]);
        let w = 0.13 + 0.005;
        assert!((wait.radius_m - (0.16 + w)).abs() < 1e-12, "{wait:?}");
        // Rings 0.3 m apart: the first ring's neighbours are 0.353 m
        // apart, a robot passes; no order.
        assert!(!Order::new(&c, &star(3, 0.3)).active());
        let off = SafetyConfig { order: false, ..c };
        assert!(!Order::new(&off, &star(3, 0.16)).active());
    }

    fn grid(side: usize, step: f64) -> Vec<RectifiedPoint> {
        (0..side * side)
            .map(|k| pt((k % side) as f64 * step, (k / side) as f64 * step))
            .collect()
    }

    /// A 5 by 5 grid 0.16 m apart peels in three layers: the rim, the
    /// ring of eight, the centre. Its pockets share walls (the centre's
    /// walls, the ring of eight, are walled in themselves): none is
    /// ordered.
    #[test]
    fn a_grid_peels_from_its_rim() {
        let c = SafetyConfig::default();
        let o = Order::new(&c, &grid(5, 0.16));
        let layer = |x: usize, y: usize| o.layers()[y * 5 + x];
        assert_eq!(layer(2, 2), 2);
        for (x, y) in [
            (1, 1),
            (2, 1),
            (3, 1),
            (1, 2),
            (3, 2),
            (1, 3),
            (2, 3),
            (3, 3),
        ] {
            assert_eq!(layer(x, y), 1, "({x}, {y})");
        }
        for k in [0, 1, 2, 3, 4, 5, 9, 10, 14, 15, 19, 20, 21, 22, 23, 24] {
            assert_eq!(o.layers()[k], 0, "{k}");
        }
        assert!(!o.active(), "{:?}", o.waits);
    }

    /// A 3 by 3 grid 0.16 m apart: the centre's walls are the eight about
    /// it (the farthest 0.226 m off, on the diagonals, whose discs meet
    /// the centre's but not its pocket), and eight walls need w / sin(pi
    /// / 8) = 0.353 m; 0.226 + w = 0.361 m is more.
    #[test]
    fn a_small_grids_centre_waits_for_its_ring() {
        let c = SafetyConfig::default();
        let o = Order::new(&c, &grid(3, 0.16));
        assert_eq!(o.layers(), &[0, 0, 0, 0, 1, 0, 0, 0, 0]);
        assert_eq!(o.waits.len(), 1);
        let centre = &o.waits[0];
        assert_eq!(centre.walls, vec![0, 1, 2, 3, 5, 6, 7, 8]);
        let w = 0.135;
        let rho = 0.16 * 2f64.sqrt();
        assert!(w / (std::f64::consts::PI / 8.0).sin() < rho + w);
        assert!((centre.radius_m - (rho + w)).abs() < 1e-12, "{centre:?}");
    }

    /// A wall's desired point is kept on the circle while the centre's
    /// robot is away, and let go once that robot is within
    /// order_there_m; the centre's own robot is never held.
    #[test]
    fn the_walls_wait_on_the_circle_until_the_centre_is_taken() {
        let c = SafetyConfig::default();
        let places = star(1, 0.16);
        let mut o = Order::new(&c, &places);
        let r = o.waits[0].radius_m;
        let place: Vec<usize> = (0..6).collect();
        let mut current = places.clone();
        current[0] = pt(1.0, 0.0);
        let mut desired = places.clone();
        o.hold(&c, &places, &place, &current, &mut desired, 0.0);
        assert_eq!(desired[0], places[0]);
        for k in 1..6 {
            assert!((desired[k].distance(places[0]) - r).abs() < 1e-12);
            // Out along its own ray.
            let (a, b) = (places[k], desired[k]);
            assert!((a.x * b.y - a.y * b.x).abs() < 1e-12);
        }
        assert!(o.active());
        current[0] = pt(c.order_there_m * 0.9, 0.0);
        let mut desired = places.clone();
        o.hold(&c, &places, &place, &current, &mut desired, 1.0);
        assert_eq!(desired, places);
        assert!(!o.active());
    }

    /// The centre's robot not a centimetre closer for spread_stall_s: the
    /// walls go to their places; progress restarts the wait.
    #[test]
    fn a_stalled_wait_ends() {
        let c = SafetyConfig::default();
        let places = star(1, 0.16);
        let mut o = Order::new(&c, &places);
        let place: Vec<usize> = (0..6).collect();
        let mut current = places.clone();
        let mut desired = places.clone();
        let mut at = |o: &mut Order, x: f64, t: f64| {
            current[0] = pt(x, 0.0);
            desired.copy_from_slice(&places);
            o.hold(&c, &places, &place, &current, &mut desired, t);
        };
        at(&mut o, 0.8, 0.0);
        at(&mut o, 0.795, c.spread_stall_s);
        assert!(o.active());
        at(&mut o, 0.78, c.spread_stall_s + 1.0);
        at(&mut o, 0.78, 2.0 * c.spread_stall_s + 1.0);
        assert!(o.active());
        at(&mut o, 0.78, 2.0 * c.spread_stall_s + 1.1);
        assert!(!o.active());
    }
}
