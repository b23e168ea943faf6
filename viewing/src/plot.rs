//! The paper's figure panels from a recording, as PNG and SVG (plotters),
//! each with the CSV of exactly what it draws:
//!
//! - (a) `a-top-view`: the robots' paths on the floor (world ground truth),
//!   the initial formation dashed and the final one solid, the camera's path;
//! - (b) `b-image-traces`: the robots' image points over the run;
//! - (c) `c-homography`: the entries h11, h12, h13, h23 of the robots'
//!   homography (thin) and of the target homography (thick);
//! - (d) `d-velocities`: each robot's commanded linear and angular speed;
//! - (e) `e-formation-error`: the formation error over time (log scale; the
//!   controller's image estimate, and the ground truth when the world is
//!   recorded), the switch to step 2 marked;
//! - (f) `f-noise-sweep`: final distance error against pixel noise (from a
//!   sweep table, [`plot_sweep`]);
//! - (g) `g-travel`: a formation that travels, from the world's ground
//!   truth: the robots' centroid's distance from the path's reference
//!   centre (the controller's `motion`, on the landmark frame) and, with a
//!   leader (the robot whose state is `leader`), the followers' spacing
//!   error about it ([`sim_world::leader::spacing_error_m`]); the
//!   motion's start and end marked. Only for a run that travels.
//! - (h) `h-lyapunov`: several cameras (TRO 2015): the Lyapunov function
//!   `V = sum_j V_j` over time (log scale) and each unit's `V_j`, from the
//!   units' views (`unit/<cam>/status`);
//! - (i) `i-camera-graph`: the camera graph over time: how many robots
//!   each pair of cameras shares (a link from two), and when the graph
//!   was not connected or a robot seen by no camera. Rows of both panels:
//!   [`Series::units_timeline`].
//!
//! Times are seconds from the first frame. A robot has the same colour in
//! every panel (by its rank among the ids).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use protocol::{ControllerStatus, ImagePoints, RobotId, UnitStatus, WorldState};

use crate::palette::{colour, PALETTE};
use crate::recording::Recording;

const SIZE: (u32, u32) = (900, 700);

fn font() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        )
        .is_ok()
    });
    if ok {
        Ok(())
    } else {
        bail!("the embedded font did not load")
    }
}

/// What the panels draw, taken from a recording.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Robot ids, sorted (colour rank).
    pub robots: Vec<RobotId>,
    /// World states (ground truth), in order.
    pub world: Vec<WorldState>,
    /// Image points of the first camera (the first message's).
    pub points: Vec<ImagePoints>,
    /// Controller statuses.
    pub status: Vec<ControllerStatus>,
    /// Image size of the camera, pixels.
    pub image_size: (u32, u32),
    /// Ground-truth formation error per world state (percent), when the
    /// target poses are known.
    pub true_error: Vec<(f64, f64)>,
    /// The target poses, when known.
    pub target: Vec<protocol::RobotPose>,
    /// Several cameras: the control units' views, in the recording's
    /// order.
    pub units: Vec<UnitStatus>,
    /// Their cameras: the world's order (its views), else by id.
    pub cameras: Vec<String>,
}

/// One row of panels (h) and (i): the units' latest views after one of
/// them, once every camera has had one.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitsRow {
    /// Seconds from the first frame (the view's stamp).
    pub t_s: f64,
    /// Each camera's `V_j` (in [`Series::cameras`]' order), square metres.
    pub cost_m2: Vec<f64>,
    /// The robots each pair shares (in [`Series::camera_pairs`]' order).
    pub shared: Vec<u32>,
    /// The cameras linked (two shared robots or more) into one graph.
    pub connected: bool,
    /// Every robot of the team seen by some camera.
    pub covered: bool,
}

impl Series {
    /// Extracts the series from a recording; `target` (the target poses)
    /// adds the ground-truth formation error.
    pub fn from_recording(rec: &Recording, target: Option<&[protocol::RobotPose]>) -> Self {
        let world: Vec<WorldState> = rec
            .decoded::<WorldState>("world/state")
            .into_iter()
            .map(|x| x.2)
            .collect();
        let points: Vec<ImagePoints> = rec
            .decoded::<ImagePoints>("camera/")
            .into_iter()
            .map(|x| x.2)
            .collect();
        let status: Vec<ControllerStatus> = rec
            .decoded::<ControllerStatus>("controller/status")
            .into_iter()
            .map(|x| x.2)
            .collect();
        // One camera's points (several cameras' images are not one image).
        let points: Vec<ImagePoints> = match points.first().map(|p| p.camera_id.clone()) {
            Some(first) => points
                .into_iter()
                .filter(|p| p.camera_id == first)
                .collect(),
            None => points,
        };
        let units: Vec<UnitStatus> = rec
            .decoded::<UnitStatus>("unit/")
            .into_iter()
            .map(|x| x.2)
            .collect();
        let mut cameras: Vec<String> = world
            .first()
            .map(|w| w.views.iter().map(|v| v.id.clone()).collect())
            .unwrap_or_default();
        if cameras.is_empty() {
            cameras = units.iter().map(|u| u.camera_id.clone()).collect();
            cameras.sort_unstable();
            cameras.dedup();
        }
        let mut robots: Vec<RobotId> = world
            .first()
            .map(|w| w.robots.iter().map(|r| r.pose.id).collect())
            .unwrap_or_default();
        if robots.is_empty() {
            robots = points
                .iter()
                .flat_map(|p| p.observations.robots.iter().map(|r| r.id))
                .collect();
        }
        robots.sort_unstable();
        robots.dedup();
        let image_size = points
            .first()
            .map(|p| {
                (
                    p.observations.image_size.width,
                    p.observations.image_size.height,
                )
            })
            .or_else(|| {
                world.first().map(|w| {
                    (
                        w.intrinsics.image_size.width,
                        w.intrinsics.image_size.height,
                    )
                })
            })
            .unwrap_or((1280, 960));
        let t0 = world.first().map(|w| w.time_s).unwrap_or(0.0);
        let true_error = match target {
            Some(t) => world
                .iter()
                .map(|w| {
                    let poses: Vec<_> = w.robots.iter().map(|r| r.pose).collect();
                    (
                        w.time_s - t0,
                        sim_world::metrics::rigid_error_percent(&poses, t),
                    )
                })
                .collect(),
            None => Vec::new(),
        };
        Self {
            robots,
            world,
            points,
            status,
            image_size,
            true_error,
            target: target.map(<[_]>::to_vec).unwrap_or_default(),
            units,
            cameras,
        }
    }

    /// Every pair of cameras, `(i, j)` with `i < j` in [`Series::cameras`].
    pub fn camera_pairs(&self) -> Vec<(usize, usize)> {
        let n = self.cameras.len();
        (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .collect()
    }

    /// Panels (h) and (i)'s rows: after each unit's view (of a camera of
    /// [`Series::cameras`]), once every camera has had one, the latest
    /// view of each. Two cameras are linked when they see two robots or
    /// more in common (TRO 2015's `G_c`); covered is every robot of
    /// [`Series::robots`] in some camera's view.
    pub fn units_timeline(&self) -> Vec<UnitsRow> {
        let n = self.cameras.len();
        let pairs = self.camera_pairs();
        let t0 = self.t0();
        let mut last: Vec<Option<&UnitStatus>> = vec![None; n];
        let mut out = Vec::new();
        for u in &self.units {
            let Some(k) = self.cameras.iter().position(|c| *c == u.camera_id) else {
                continue;
            };
            last[k] = Some(u);
            let Some(views) = last.iter().copied().collect::<Option<Vec<_>>>() else {
                continue;
            };
            let shared: Vec<u32> = pairs
                .iter()
                .map(|&(i, j)| {
                    views[i]
                        .seen
                        .iter()
                        .filter(|r| views[j].seen.contains(r))
                        .count() as u32
                })
                .collect();
            // Union-find over the links.
            let mut root: Vec<usize> = (0..n).collect();
            fn find(root: &mut [usize], mut i: usize) -> usize {
                while root[i] != i {
                    root[i] = root[root[i]];
                    i = root[i];
                }
                i
            }
            for (&(i, j), &c) in pairs.iter().zip(&shared) {
                if c >= 2 {
                    let (a, b) = (find(&mut root, i), find(&mut root, j));
                    root[a] = b;
                }
            }
            let r0 = find(&mut root, 0);
            let connected = (0..n).all(|i| find(&mut root, i) == r0);
            let covered = self
                .robots
                .iter()
                .all(|r| views.iter().any(|v| v.seen.contains(r)));
            out.push(UnitsRow {
                t_s: u.stamp_s - t0,
                cost_m2: views.iter().map(|v| v.cost_m2).collect(),
                shared,
                connected,
                covered,
            });
        }
        out
    }

    /// Panel (g)'s rows, `(t_s, centre off the path m, spacing error m)`:
    /// one per controller status with a motion or a leader, against the
    /// world state of its capture time (the nearest within half a frame
    /// of 10 Hz).
    pub fn travel(&self) -> Vec<(f64, Option<f64>, Option<f64>)> {
        let t0 = self.t0();
        let mut out = Vec::new();
        for st in &self.status {
            let leader = st
                .robots
                .iter()
                .find(|r| r.status == protocol::CommandState::Leader)
                .map(|r| r.id);
            if st.motion.is_none() && leader.is_none() {
                continue;
            }
            let i = self
                .world
                .partition_point(|w| w.time_s < st.capture_time_s - 1e-9);
            let Some(w) = [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|k| self.world.get(k))
                .min_by(|a, b| {
                    let d = |w: &WorldState| (w.time_s - st.capture_time_s).abs();
                    d(a).total_cmp(&d(b))
                })
                .filter(|w| (w.time_s - st.capture_time_s).abs() <= 0.05)
            else {
                continue;
            };
            let poses: Vec<protocol::RobotPose> = w.robots.iter().map(|r| r.pose).collect();
            let off_path = st
                .motion
                .filter(|m| m.phase == protocol::MotionPhase::Moving)
                .and_then(|m| {
                    let c = landmark_to_floor(w, m.centre_m)?;
                    let (x, y) = sim_world::metrics::centroid(&poses);
                    Some((x - c[0]).hypot(y - c[1]))
                });
            let spacing = leader.and_then(|id| {
                let k = poses.iter().position(|p| p.id == id)?;
                let target = self.target_in_order(&poses)?;
                Some(sim_world::leader::spacing_error_m(&poses, &target, k))
            });
            out.push((st.capture_time_s - t0, off_path, spacing));
        }
        out
    }

    /// The target poses in the order of `poses` (by id), if every robot
    /// has one.
    fn target_in_order(&self, poses: &[protocol::RobotPose]) -> Option<Vec<protocol::RobotPose>> {
        poses
            .iter()
            .map(|p| self.target.iter().find(|t| t.id == p.id).copied())
            .collect()
    }

    fn rank(&self, id: RobotId) -> usize {
        self.robots.iter().position(|r| *r == id).unwrap_or(0)
    }

    fn t0(&self) -> f64 {
        self.points
            .first()
            .map(|p| p.capture_time_s)
            .or_else(|| self.status.first().map(|s| s.capture_time_s))
            .or_else(|| self.units.first().map(|u| u.stamp_s))
            .unwrap_or(0.0)
    }
}

type Drawn = std::result::Result<(), String>;

macro_rules! t {
    ($e:expr) => {
        $e.map_err(|e| format!("{e:?}"))?
    };
}

/// The legend box every panel uses: translucent white, black border.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    font_size: u32,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", font_size))
        .draw()
}

fn span(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let d = (hi - lo).max(1e-9) * pad;
    (lo - d, hi + d)
}

fn top_view<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Series) -> Drawn {
    t!(root.fill(&WHITE));
    let xs = s.world.iter().flat_map(|w| {
        w.robots
            .iter()
            .map(|r| r.pose.x_m)
            .chain(camera_paths(w).map(|p| p[0]))
    });
    let ys = s.world.iter().flat_map(|w| {
        w.robots
            .iter()
            .map(|r| r.pose.y_m)
            .chain(camera_paths(w).map(|p| p[1]))
    });
    let landmark_x = s
        .world
        .first()
        .into_iter()
        .flat_map(|w| w.landmarks.iter().map(|l| l.1[0]));
    let landmark_y = s
        .world
        .first()
        .into_iter()
        .flat_map(|w| w.landmarks.iter().map(|l| l.1[1]));
    let (x0, x1) = span(xs.chain(landmark_x), 0.05);
    let (y0, y1) = span(ys.chain(landmark_y), 0.05);
    let mut chart = t!(ChartBuilder::on(root)
        .caption(
            "(a) Top view: robots' paths and the cameras' paths",
            ("sans-serif", 22)
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(x0..x1, y0..y1));
    t!(chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw());
    let (Some(first), Some(last)) = (s.world.first(), s.world.last()) else {
        return Ok(());
    };
    // The camera's path, grey; several cameras' each in a grey of its own.
    let ids: Vec<Option<String>> = if first.views.is_empty() {
        vec![None]
    } else {
        first.views.iter().map(|v| Some(v.id.clone())).collect()
    };
    for (k, id) in ids.iter().enumerate() {
        let grey = 100 + (100 * k / ids.len().max(1)) as u8;
        let c = RGBColor(grey, grey, grey);
        let path: Vec<(f64, f64)> = s
            .world
            .iter()
            .filter_map(|w| match id {
                None => Some(w.camera.position_m),
                Some(id) => w
                    .views
                    .iter()
                    .find(|v| v.id == *id)
                    .map(|v| v.camera.position_m),
            })
            .map(|p| (p[0], p[1]))
            .collect();
        let label = id
            .as_ref()
            .map_or("camera".to_string(), |id| format!("camera {id}"));
        // Where it started (a camera that stays put is this cross only).
        if let Some(&p) = path.first() {
            t!(chart.draw_series([Cross::new(p, 6, c.stroke_width(2))]));
        }
        t!(chart
            .draw_series(LineSeries::new(path, c.stroke_width(1)))
            .map(|a| a
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c))));
    }
    // Landmarks.
    t!(
        chart.draw_series(first.landmarks.iter().map(|(_, p)| Rectangle::new(
            [(p[0] - 0.015, p[1] - 0.015), (p[0] + 0.015, p[1] + 0.015)],
            BLACK.filled()
        )))
    );
    for &id in &s.robots {
        let c = colour(s.rank(id));
        let path: Vec<(f64, f64)> = s
            .world
            .iter()
            .filter_map(|w| w.robots.iter().find(|r| r.pose.id == id))
            .map(|r| (r.pose.x_m, r.pose.y_m))
            .collect();
        t!(chart
            .draw_series(LineSeries::new(path.clone(), c.stroke_width(2)))
            .map(|a| a
                .label(format!("robot {id}"))
                .legend(move |(x, y)| PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    c.stroke_width(2)
                ))));
        if let Some(p) = path.first() {
            t!(chart.draw_series([Circle::new(*p, 4, c.filled())]));
        }
        if let Some(p) = path.last() {
            t!(chart.draw_series([TriangleMarker::new(*p, 6, c.filled())]));
        }
    }
    // Formations: initial dashed, final solid, closed polygons with the
    // robots in the order of their final bearings around the final centroid
    // (the final one does not cross itself; the initial one joins the same
    // robots).
    let order = formation_order(last, &s.robots);
    let polygon = |w: &WorldState| -> Vec<(f64, f64)> {
        let mut p: Vec<(f64, f64)> = order
            .iter()
            .filter_map(|id| w.robots.iter().find(|r| r.pose.id == *id))
            .map(|r| (r.pose.x_m, r.pose.y_m))
            .collect();
        if let Some(f) = p.first().copied() {
            p.push(f);
        }
        p
    };
    t!(chart.draw_series(DashedLineSeries::new(
        polygon(first),
        8,
        6,
        BLACK.stroke_width(1)
    )));
    t!(chart.draw_series(LineSeries::new(polygon(last), BLACK.stroke_width(2))));
    t!(legend(&mut chart, SeriesLabelPosition::UpperRight, 15));
    t!(root.present());
    Ok(())
}

/// The floor positions of `w`'s cameras: each view's, or the one camera's.
fn camera_paths(w: &WorldState) -> impl Iterator<Item = [f64; 3]> + '_ {
    let one = w.views.is_empty().then_some(w.camera.position_m);
    one.into_iter()
        .chain(w.views.iter().map(|v| v.camera.position_m))
}

/// The robots of `robots` found in `w`, counter-clockwise by their bearing
/// from the centroid of those robots (ties by id).
fn formation_order(w: &WorldState, robots: &[RobotId]) -> Vec<RobotId> {
    let found: Vec<(RobotId, f64, f64)> = robots
        .iter()
        .filter_map(|id| w.robots.iter().find(|r| r.pose.id == *id))
        .map(|r| (r.pose.id, r.pose.x_m, r.pose.y_m))
        .collect();
    if found.is_empty() {
        return Vec::new();
    }
    let n = found.len() as f64;
    let cx = found.iter().map(|r| r.1).sum::<f64>() / n;
    let cy = found.iter().map(|r| r.2).sum::<f64>() / n;
    let mut by_bearing: Vec<(f64, RobotId)> = found
        .iter()
        .map(|&(id, x, y)| ((y - cy).atan2(x - cx), id))
        .collect();
    by_bearing.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    by_bearing.into_iter().map(|(_, id)| id).collect()
}

fn image_traces<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Series) -> Drawn {
    t!(root.fill(&WHITE));
    let (w, h) = (f64::from(s.image_size.0), f64::from(s.image_size.1));
    let mut chart = t!(ChartBuilder::on(root)
        .caption("(b) Robots in the image", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..w, h..0.0));
    t!(chart
        .configure_mesh()
        .x_desc("u (px)")
        .y_desc("v (px)")
        .draw());
    for &id in &s.robots {
        let c = colour(s.rank(id));
        let trace: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter_map(|p| p.observations.robot(id))
            .map(|r| (r.pixel.u, r.pixel.v))
            .collect();
        t!(chart
            .draw_series(trace.iter().map(|p| Circle::new(*p, 1, c.filled())))
            .map(|a| a
                .label(format!("robot {id}"))
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()))));
        if let Some(p) = trace.first() {
            t!(chart.draw_series([Circle::new(*p, 5, c.stroke_width(2))]));
        }
    }
    t!(legend(&mut chart, SeriesLabelPosition::MiddleRight, 15));
    t!(root.present());
    Ok(())
}

fn homography<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Series) -> Drawn {
    t!(root.fill(&WHITE));
    let (title, rest) = root.split_vertically(36);
    t!(title.titled(
        "(c) Homography entries: current (thin), desired (thick)",
        ("sans-serif", 22)
    ));
    let t0 = s.t0();
    let names = ["h11", "h12", "h13", "h23"];
    let colours = [PALETTE[0], PALETTE[1], PALETTE[2], PALETTE[3]];
    for (k, area) in rest.split_evenly((2, 2)).iter().enumerate() {
        let cur: Vec<(f64, f64)> = s
            .status
            .iter()
            .filter_map(|st| st.homography.map(|h| (st.capture_time_s - t0, h[k])))
            .collect();
        let des: Vec<(f64, f64)> = s
            .status
            .iter()
            .filter_map(|st| st.target_homography.map(|h| (st.capture_time_s - t0, h[k])))
            .collect();
        let (x0, x1) = span(cur.iter().chain(&des).map(|p| p.0), 0.0);
        let (y0, y1) = span(cur.iter().chain(&des).map(|p| p.1), 0.1);
        let mut chart = t!(ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(65)
            .build_cartesian_2d(x0..x1, y0..y1));
        t!(chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(names[k])
            .draw());
        t!(chart.draw_series(LineSeries::new(des, colours[k].stroke_width(4))));
        t!(chart.draw_series(LineSeries::new(cur, BLACK.stroke_width(1))));
    }
    t!(root.present());
    Ok(())
}

fn velocities<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Series) -> Drawn {
    t!(root.fill(&WHITE));
    let (title, rest) = root.split_vertically(36);
    t!(title.titled("(d) Commanded velocities", ("sans-serif", 22)));
    let (top, bottom) = rest.split_vertically(rest.dim_in_pixel().1 / 2);
    let t0 = s.t0();
    for (area, linear) in [(top, true), (bottom, false)] {
        let series = |id: RobotId| -> Vec<(f64, f64)> {
            s.status
                .iter()
                .filter_map(|st| {
                    st.robots.iter().find(|r| r.id == id).map(|r| {
                        (
                            st.capture_time_s - t0,
                            if linear {
                                r.linear_mps * 100.0
                            } else {
                                r.angular_radps
                            },
                        )
                    })
                })
                .collect()
        };
        let all: Vec<(f64, f64)> = s.robots.iter().flat_map(|id| series(*id)).collect();
        let (x0, x1) = span(all.iter().map(|p| p.0), 0.0);
        let (y0, y1) = span(all.iter().map(|p| p.1), 0.1);
        let mut chart = t!(ChartBuilder::on(&area)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(65)
            .build_cartesian_2d(x0..x1, y0..y1));
        t!(chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(if linear { "v (cm/s)" } else { "omega (rad/s)" })
            .draw());
        for &id in &s.robots {
            let c = colour(s.rank(id));
            t!(chart
                .draw_series(LineSeries::new(series(id), c.stroke_width(1)))
                .map(|a| a
                    .label(format!("robot {id}"))
                    .legend(move |(x, y)| PathElement::new(
                        vec![(x, y), (x + 20, y)],
                        c.stroke_width(2)
                    ))));
        }
        if linear {
            t!(legend(&mut chart, SeriesLabelPosition::MiddleRight, 14));
        }
    }
    t!(root.present());
    Ok(())
}

fn formation_error<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Series) -> Drawn {
    t!(root.fill(&WHITE));
    let t0 = s.t0();
    let est: Vec<(f64, f64)> = s
        .status
        .iter()
        .filter_map(|st| {
            st.formation_error_percent
                .map(|e| (st.capture_time_s - t0, e.max(1e-3)))
        })
        .collect();
    let truth: Vec<(f64, f64)> = s
        .true_error
        .iter()
        .map(|(t, e)| (*t, e.max(1e-3)))
        .collect();
    let (x0, x1) = span(est.iter().chain(&truth).map(|p| p.0), 0.0);
    let (lo, hi) = span(est.iter().chain(&truth).map(|p| p.1), 0.0);
    let (y0, y1) = ((lo * 0.5).max(1e-3), hi * 2.0);
    let mut chart = t!(ChartBuilder::on(root)
        .caption("(e) Formation error", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x0..x1, (y0..y1).log_scale()));
    t!(chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("formation error (% of RMS radius)")
        .draw());
    t!(chart
        .draw_series(LineSeries::new(est, PALETTE[0].stroke_width(2)))
        .map(|a| a
            .label("controller (image)")
            .legend(|(x, y)| PathElement::new(
                vec![(x, y), (x + 20, y)],
                PALETTE[0].stroke_width(2)
            ))));
    if !truth.is_empty() {
        t!(chart
            .draw_series(LineSeries::new(truth, PALETTE[3].stroke_width(1)))
            .map(|a| a
                .label("ground truth")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[3]))));
    }
    if let Some(sw) = s.status.iter().find(|st| st.step == 2) {
        let t = sw.capture_time_s - t0;
        t!(chart
            .draw_series(DashedLineSeries::new(
                [(t, y0), (t, y1)],
                6,
                4,
                BLACK.stroke_width(1)
            ))
            .map(|a| a
                .label(format!("step 2 from {t:.1} s"))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK))));
    }
    t!(legend(&mut chart, SeriesLabelPosition::MiddleRight, 15));
    t!(root.present());
    Ok(())
}

fn lyapunov<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Series) -> Drawn {
    t!(root.fill(&WHITE));
    let rows = s.units_timeline();
    let (x0, x1) = span(rows.iter().map(|r| r.t_s), 0.0);
    // The log scale spans the positive values; a view that placed nobody
    // (V_j = 0) is drawn at its floor.
    let (lo, hi) = span(
        rows.iter()
            .flat_map(|r| r.cost_m2.iter().copied().chain([r.cost_m2.iter().sum()]))
            .filter(|v| *v > 0.0),
        0.0,
    );
    let (y0, y1) = if lo > 0.0 {
        (lo * 0.5, hi * 2.0)
    } else {
        (1e-12, 1.0)
    };
    let floor = |v: f64| v.max(y0);
    let total: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.t_s, floor(r.cost_m2.iter().sum::<f64>())))
        .collect();
    let mut chart = t!(ChartBuilder::on(root)
        .caption(
            "(h) Lyapunov function V = sum of the units' V_j",
            ("sans-serif", 22)
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(x0..x1, (y0..y1).log_scale()));
    t!(chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("V (m^2)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw());
    for (k, id) in s.cameras.iter().enumerate() {
        let c = colour(k);
        let line: Vec<(f64, f64)> = rows.iter().map(|r| (r.t_s, floor(r.cost_m2[k]))).collect();
        t!(chart
            .draw_series(LineSeries::new(line, c.stroke_width(1)))
            .map(|a| a
                .label(format!("V_j, camera {id}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c))));
    }
    t!(chart
        .draw_series(LineSeries::new(total, BLACK.stroke_width(3)))
        .map(|a| a
            .label("V")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(3)))));
    t!(legend(&mut chart, SeriesLabelPosition::UpperRight, 15));
    t!(root.present());
    Ok(())
}

fn camera_graph<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Series) -> Drawn {
    t!(root.fill(&WHITE));
    let rows = s.units_timeline();
    let pairs = s.camera_pairs();
    // The pairs that ever share a robot.
    let drawn: Vec<usize> = (0..pairs.len())
        .filter(|&p| rows.iter().any(|r| r.shared[p] > 0))
        .collect();
    let (x0, x1) = span(rows.iter().map(|r| r.t_s), 0.0);
    let top = rows
        .iter()
        .flat_map(|r| r.shared.iter().copied())
        .max()
        .unwrap_or(0)
        .max(3) as f64
        + 1.0;
    let mut chart = t!(ChartBuilder::on(root)
        .caption(
            "(i) Camera graph: robots each pair of cameras shares",
            ("sans-serif", 22)
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(x0..x1, -0.2..top));
    t!(chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("shared robots")
        .draw());
    // The views where the graph came apart (red) or left a robot unseen
    // (orange), as bands from the view to the next.
    let mut bands = |bad: &dyn Fn(&UnitsRow) -> bool, colour: RGBColor, label: &str| -> Drawn {
        let mut rects = Vec::new();
        for (k, r) in rows.iter().enumerate() {
            if bad(r) {
                let end = rows.get(k + 1).map_or(r.t_s, |n| n.t_s);
                rects.push(Rectangle::new(
                    [(r.t_s, -0.2), (end, top)],
                    colour.mix(0.25).filled(),
                ));
            }
        }
        if !rects.is_empty() {
            let label = label.to_string();
            t!(chart
                .draw_series(rects)
                .map(|a| a.label(label).legend(move |(x, y)| Rectangle::new(
                    [(x, y - 5), (x + 20, y + 5)],
                    colour.mix(0.25).filled()
                ))));
        }
        Ok(())
    };
    bands(&|r| !r.connected, RGBColor(220, 40, 40), "not connected")?;
    bands(&|r| !r.covered, RGBColor(240, 150, 20), "a robot unseen")?;
    t!(chart
        .draw_series(DashedLineSeries::new(
            [(x0, 2.0), (x1, 2.0)],
            6,
            4,
            BLACK.stroke_width(1)
        ))
        .map(|a| a
            .label("a link: 2 shared")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK))));
    for (n, &p) in drawn.iter().enumerate() {
        let (i, j) = pairs[p];
        let c = colour(n);
        // A step line, each count held until the next view.
        let mut line: Vec<(f64, f64)> = Vec::new();
        for r in &rows {
            let v = f64::from(r.shared[p]);
            if let Some(&(_, prev)) = line.last() {
                line.push((r.t_s, prev));
            }
            line.push((r.t_s, v));
        }
        t!(chart
            .draw_series(LineSeries::new(line, c.stroke_width(2)))
            .map(|a| a
                .label(format!("{} - {}", s.cameras[i], s.cameras[j]))
                .legend(move |(x, y)| PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    c.stroke_width(2)
                ))));
    }
    t!(legend(&mut chart, SeriesLabelPosition::UpperRight, 15));
    t!(root.present());
    Ok(())
}

fn csv_h(s: &Series) -> String {
    let mut out = String::from("t_s,V_m2");
    for id in &s.cameras {
        let _ = write!(out, ",V_{id}_m2");
    }
    out.push('\n');
    for r in s.units_timeline() {
        let _ = write!(out, "{},{}", r.t_s, r.cost_m2.iter().sum::<f64>());
        for v in &r.cost_m2 {
            let _ = write!(out, ",{v}");
        }
        out.push('\n');
    }
    out
}

fn csv_i(s: &Series) -> String {
    let pairs = s.camera_pairs();
    let mut out = String::from("t_s,connected,covered");
    for &(i, j) in &pairs {
        let _ = write!(out, ",shared_{}_{}", s.cameras[i], s.cameras[j]);
    }
    out.push('\n');
    for r in s.units_timeline() {
        let _ = write!(out, "{},{},{}", r.t_s, r.connected, r.covered);
        for v in &r.shared {
            let _ = write!(out, ",{v}");
        }
        out.push('\n');
    }
    out
}

/// A point `q` of the landmark frame (`c0` at the origin, `x` toward
/// `c1`) on the floor of `w`, from its first two landmarks.
fn landmark_to_floor(w: &WorldState, q: [f64; 2]) -> Option<[f64; 2]> {
    let (c0, c1) = (w.landmarks.first()?.1, w.landmarks.get(1)?.1);
    let (dx, dy) = (c1[0] - c0[0], c1[1] - c0[1]);
    let l = dx.hypot(dy);
    if !(l > 0.0) {
        return None;
    }
    let (c, s) = (dx / l, dy / l);
    Some([c0[0] + c * q[0] - s * q[1], c0[1] + s * q[0] + c * q[1]])
}

fn travel<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Series) -> Drawn {
    t!(root.fill(&WHITE));
    let rows = s.travel();
    let cm = |v: Option<f64>| v.map(|x| 100.0 * x);
    let off: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|(t, o, _)| cm(*o).map(|v| (*t, v)))
        .collect();
    let spacing: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|(t, _, e)| cm(*e).map(|v| (*t, v)))
        .collect();
    let (x0, x1) = span(rows.iter().map(|r| r.0), 0.0);
    let (_, y1) = span(off.iter().chain(&spacing).map(|p| p.1).chain([0.0]), 0.1);
    let mut chart = t!(ChartBuilder::on(root)
        .caption("(g) A formation that travels", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x0..x1, 0.0..y1.max(0.1)));
    t!(chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("ground truth (cm)")
        .draw());
    for (series, colour, label) in [
        (off, PALETTE[0], "centroid off the path"),
        (
            spacing,
            PALETTE[3],
            "followers' spacing error about the leader",
        ),
    ] {
        if series.is_empty() {
            continue;
        }
        t!(chart
            .draw_series(LineSeries::new(series, colour.stroke_width(2)))
            .map(|a| a.label(label).legend(move |(x, y)| PathElement::new(
                vec![(x, y), (x + 20, y)],
                colour.stroke_width(2)
            ))));
    }
    let t0 = s.t0();
    let moving = || {
        s.status
            .iter()
            .filter(|st| {
                st.motion
                    .is_some_and(|m| m.phase == protocol::MotionPhase::Moving)
            })
            .map(|st| st.capture_time_s - t0)
    };
    for (t, what) in [
        (moving().next(), "moving from"),
        (moving().next_back(), "moving until"),
    ] {
        if let Some(t) = t {
            t!(chart
                .draw_series(DashedLineSeries::new(
                    [(t, 0.0), (t, y1.max(0.1))],
                    6,
                    4,
                    BLACK.stroke_width(1)
                ))
                .map(|a| a
                    .label(format!("{what} {t:.1} s"))
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK))));
        }
    }
    t!(legend(&mut chart, SeriesLabelPosition::UpperRight, 15));
    t!(root.present());
    Ok(())
}

fn csv_g(s: &Series) -> String {
    let mut out = String::from(
        "t_s,centroid_off_path_m,spacing_error_m
",
    );
    let f = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    for (t, o, e) in s.travel() {
        let _ = writeln!(out, "{t},{},{}", f(o), f(e));
    }
    out
}

/// The CSV of each panel.
fn csv_a(s: &Series) -> String {
    let mut out = String::from("t_s,robot,x_m,y_m,heading_rad,camera_x_m,camera_y_m,camera_z_m\n");
    let t0 = s.world.first().map(|w| w.time_s).unwrap_or(0.0);
    for w in &s.world {
        for r in &w.robots {
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{}",
                w.time_s - t0,
                r.pose.id,
                r.pose.x_m,
                r.pose.y_m,
                r.pose.heading_rad,
                w.camera.position_m[0],
                w.camera.position_m[1],
                w.camera.position_m[2]
            );
        }
    }
    out
}

fn csv_b(s: &Series) -> String {
    let mut out = String::from("t_s,frame,robot,u_px,v_px\n");
    let t0 = s.t0();
    for p in &s.points {
        for r in &p.observations.robots {
            let _ = writeln!(
                out,
                "{},{},{},{},{}",
                p.capture_time_s - t0,
                p.frame,
                r.id,
                r.pixel.u,
                r.pixel.v
            );
        }
    }
    out
}

fn csv_c(s: &Series) -> String {
    let mut out = String::from("t_s,frame,h11,h12,h13,h23,hd11,hd12,hd13,hd23\n");
    let t0 = s.t0();
    let f = |o: Option<[f64; 4]>, k: usize| o.map(|h| h[k].to_string()).unwrap_or_default();
    for st in &s.status {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{}",
            st.capture_time_s - t0,
            st.frame,
            f(st.homography, 0),
            f(st.homography, 1),
            f(st.homography, 2),
            f(st.homography, 3),
            f(st.target_homography, 0),
            f(st.target_homography, 1),
            f(st.target_homography, 2),
            f(st.target_homography, 3)
        );
    }
    out
}

fn csv_d(s: &Series) -> String {
    let mut out = String::from("t_s,frame,robot,linear_mps,angular_radps\n");
    let t0 = s.t0();
    for st in &s.status {
        for r in &st.robots {
            let _ = writeln!(
                out,
                "{},{},{},{},{}",
                st.capture_time_s - t0,
                st.frame,
                r.id,
                r.linear_mps,
                r.angular_radps
            );
        }
    }
    out
}

fn csv_e(s: &Series) -> String {
    let mut out = String::from("t_s,frame,step,formation_error_percent\n");
    let t0 = s.t0();
    for st in &s.status {
        let e = st
            .formation_error_percent
            .map(|e| e.to_string())
            .unwrap_or_default();
        let _ = writeln!(
            out,
            "{},{},{},{}",
            st.capture_time_s - t0,
            st.frame,
            st.step,
            e
        );
    }
    if !s.true_error.is_empty() {
        out.push_str("\n# ground truth\nt_s,true_formation_error_percent\n");
        for (t, e) in &s.true_error {
            let _ = writeln!(out, "{t},{e}");
        }
    }
    out
}

fn write_panel(
    dir: &Path,
    name: &str,
    csv: String,
    png: impl Fn(&DrawingArea<BitMapBackend<'_>, Shift>) -> Drawn,
    svg: impl Fn(&DrawingArea<SVGBackend<'_>, Shift>) -> Drawn,
) -> Result<Vec<PathBuf>> {
    let png_path = dir.join(format!("{name}.png"));
    let svg_path = dir.join(format!("{name}.svg"));
    let csv_path = dir.join(format!("{name}.csv"));
    {
        let root = BitMapBackend::new(&png_path, SIZE).into_drawing_area();
        png(&root).map_err(|e| anyhow!("{name}.png: {e}"))?;
    }
    {
        let root = SVGBackend::new(&svg_path, SIZE).into_drawing_area();
        svg(&root).map_err(|e| anyhow!("{name}.svg: {e}"))?;
    }
    std::fs::write(&csv_path, csv).with_context(|| format!("write {}", csv_path.display()))?;
    Ok(vec![png_path, svg_path, csv_path])
}

/// Writes panels (a)-(e), (g) for a run that travels and (h), (i) for one
/// of several cameras, of a recording into `dir`; returns the files.
pub fn plot_series(s: &Series, dir: &Path) -> Result<Vec<PathBuf>> {
    font()?;
    std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
    let mut files = Vec::new();
    // The same drawing function for both backends.
    macro_rules! panel {
        ($name:expr, $csv:expr, $draw:ident) => {
            files.extend(write_panel(
                dir,
                $name,
                $csv,
                |r| $draw(r, s),
                |r| $draw(r, s),
            )?)
        };
    }
    if !s.world.is_empty() {
        panel!("a-top-view", csv_a(s), top_view);
    }
    if !s.points.is_empty() {
        panel!("b-image-traces", csv_b(s), image_traces);
    }
    if !s.status.is_empty() {
        panel!("c-homography", csv_c(s), homography);
        panel!("d-velocities", csv_d(s), velocities);
        panel!("e-formation-error", csv_e(s), formation_error);
    }
    if !s.world.is_empty() && !s.travel().is_empty() {
        panel!("g-travel", csv_g(s), travel);
    }
    if !s.units_timeline().is_empty() {
        panel!("h-lyapunov", csv_h(s), lyapunov);
        panel!("i-camera-graph", csv_i(s), camera_graph);
    }
    if files.is_empty() {
        bail!("the recording holds no world state, image points or controller status to plot");
    }
    Ok(files)
}

/// One row of a noise sweep: sigma (px) and the final distance errors (%)
/// of its seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRow {
    /// Pixel noise.
    pub sigma_px: f64,
    /// The measurement filter was on.
    pub filtered: bool,
    /// Final distance error of each seed, percent.
    pub distance_error_percent: Vec<f64>,
    /// Heading jitter over the last 10 s of each seed, degrees.
    pub heading_jitter_deg: Vec<f64>,
}

fn sweep_panel<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, rows: &[SweepRow]) -> Drawn {
    t!(root.fill(&WHITE));
    let (x0, x1) = span(rows.iter().map(|r| r.sigma_px), 0.05);
    let (_, y1) = span(
        rows.iter()
            .flat_map(|r| r.distance_error_percent.iter().copied()),
        0.1,
    );
    let mut chart = t!(ChartBuilder::on(root)
        .caption(
            "(f) Final distance error against image noise",
            ("sans-serif", 22)
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x0..x1, 0.0..y1.max(1e-6)));
    t!(chart
        .configure_mesh()
        .x_desc("noise sigma (px)")
        .y_desc("final distance error (%)")
        .draw());
    let mean = |r: &SweepRow| {
        r.distance_error_percent.iter().sum::<f64>() / r.distance_error_percent.len().max(1) as f64
    };
    for (filtered, colour, label) in [
        (false, PALETTE[3], "paper's law, mean over seeds"),
        (true, PALETTE[0], "filtered, mean over seeds"),
    ] {
        let curve = || rows.iter().filter(move |r| r.filtered == filtered);
        t!(chart.draw_series(curve().flat_map(|r| {
            r.distance_error_percent
                .iter()
                .map(move |e| Circle::new((r.sigma_px, *e), 3, colour.mix(0.4).filled()))
        })));
        t!(chart
            .draw_series(LineSeries::new(
                curve().map(|r| (r.sigma_px, mean(r))),
                colour.stroke_width(2)
            ))
            .map(|a| a.label(label).legend(move |(x, y)| PathElement::new(
                vec![(x, y), (x + 20, y)],
                colour.stroke_width(2)
            ))));
    }
    t!(legend(&mut chart, SeriesLabelPosition::UpperLeft, 15));
    t!(root.present());
    Ok(())
}

/// Writes panel (f) and its CSV.
pub fn plot_sweep(rows: &[SweepRow], dir: &Path) -> Result<Vec<PathBuf>> {
    font()?;
    std::fs::create_dir_all(dir)?;
    let mut csv = String::from(
        "sigma_px,filter,seed_index,final_distance_error_percent,heading_jitter_deg\n",
    );
    for r in rows {
        let filter = if r.filtered { "filtered" } else { "raw" };
        for (k, (e, j)) in r
            .distance_error_percent
            .iter()
            .zip(&r.heading_jitter_deg)
            .enumerate()
        {
            let _ = writeln!(csv, "{},{filter},{k},{e},{j}", r.sigma_px);
        }
    }
    write_panel(
        dir,
        "f-noise-sweep",
        csv,
        |r| sweep_panel(r, rows),
        |r| sweep_panel(r, rows),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{CameraPose, ImageSize, Intrinsics, RobotPose, RobotState};

    fn world(robots: &[(RobotId, f64, f64)]) -> WorldState {
        WorldState {
            tick: 0,
            time_s: 0.0,
            robots: robots
                .iter()
                .map(|&(id, x_m, y_m)| RobotState {
                    pose: RobotPose {
                        id,
                        x_m,
                        y_m,
                        heading_rad: 0.0,
                    },
                    linear_mps: 0.0,
                    angular_radps: 0.0,
                })
                .collect(),
            camera: CameraPose {
                position_m: [0.0, 0.0, 3.0],
                world_to_camera: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
            },
            intrinsics: Intrinsics {
                focal_px: 1000.0,
                principal_point: [640.0, 480.0],
                image_size: ImageSize::new(1280, 960),
                radial_k1: 0.0,
            },
            landmarks: Vec::new(),
            lockstep: true,
            views: vec![],
        }
    }

    /// A unit square whose ids alternate across the diagonals: in id order
    /// the polygon crosses itself; by bearing it goes round.
    #[test]
    fn the_formation_polygon_goes_round_the_centroid() {
        let w = world(&[(1, 0.0, 0.0), (2, 1.0, 1.0), (3, 1.0, 0.0), (4, 0.0, 1.0)]);
        // Bearings from (0.5, 0.5): 1 at -135 deg, 3 at -45, 2 at 45, 4 at 135.
        assert_eq!(formation_order(&w, &[1, 2, 3, 4]), vec![1, 3, 2, 4]);
        // Robots not in the world are left out; an empty set stays empty.
        assert_eq!(formation_order(&w, &[2, 4, 9]), vec![2, 4]);
        assert!(formation_order(&world(&[]), &[1, 2]).is_empty());
    }

    fn status(t: f64, leader: Option<RobotId>, centre: Option<[f64; 2]>) -> ControllerStatus {
        let robot = |id: RobotId| protocol::RobotStatus {
            id,
            status: if Some(id) == leader {
                protocol::CommandState::Leader
            } else {
                protocol::CommandState::Active
            },
            linear_mps: 0.0,
            angular_radps: 0.0,
            rho: None,
            alpha: None,
            desired_px: None,
            desired_floor: None,
            floor: None,
            heading_rad: None,
            held_by: None,
        };
        ControllerStatus {
            frame: 1,
            capture_time_s: t,
            step: 1,
            homography: None,
            target_homography: None,
            scale: None,
            rotation: None,
            formation_error_percent: None,
            distance_error_percent: None,
            robots: vec![robot(1), robot(2), robot(3)],
            missing: vec![],
            unknown: vec![],
            offline: vec![],
            error: None,
            stalled_s: None,
            estopped: false,
            motion: centre.map(|c| protocol::MotionStatus {
                phase: protocol::MotionPhase::Moving,
                path_time_s: t,
                centre_m: c,
                rotation_rad: 0.0,
            }),
            positioning: None,
            counters: protocol::Counters::default(),
        }
    }

    /// Panel (g) by hand: landmarks c0 at (1, 2), c1 straight up (+y), so
    /// the landmark frame's (0.1, 0) is the floor's (1, 2.1); the robots'
    /// centroid 3 cm beside it. A leader 1 with followers 2 and 3 whose
    /// offsets are the target's but one 4 cm long: its spacing error,
    /// the best rotation about the leader being none, is sqrt(0.04^2 / 2).
    #[test]
    fn the_travel_panel_measures_the_path_and_the_spacing() {
        let pose = |id, x_m, y_m| RobotPose {
            id,
            x_m,
            y_m,
            heading_rad: 0.0,
        };
        let mut w = world(&[(1, 0.97, 2.1), (2, 1.17, 2.1), (3, 0.77, 2.1)]);
        // Followers at +0.2 and -0.2 along x: the target's offsets are
        // +0.2 and -0.16 (the second 4 cm longer).
        w.landmarks = vec![(100, [1.0, 2.0]), (101, [1.0, 3.0])];
        w.time_s = 5.0;
        let s = Series {
            robots: vec![1, 2, 3],
            world: vec![w],
            status: vec![
                status(5.0, None, Some([0.1, 0.0])),
                status(5.0, Some(1), None),
                status(5.0, None, None),
            ],
            target: vec![pose(1, 0.0, 0.0), pose(2, 0.2, 0.0), pose(3, -0.16, 0.0)],
            ..Series::default()
        };
        let rows = s.travel();
        assert_eq!(rows.len(), 2, "{rows:?}");
        let off = rows[0].1.expect("off the path");
        assert!((off - 0.03).abs() < 1e-12, "{off}");
        assert_eq!(rows[0].2, None);
        let e = rows[1].2.expect("spacing");
        assert!((e - (0.04f64 * 0.04 / 2.0).sqrt()).abs() < 1e-12, "{e}");
        assert!(csv_g(&s).starts_with("t_s,centroid_off_path_m,spacing_error_m\n"));
    }

    fn view(camera: &str, stamp_s: f64, seen: &[RobotId], cost_m2: f64) -> UnitStatus {
        UnitStatus {
            camera_id: camera.into(),
            frame: 1,
            stamp_s,
            seen: seen.to_vec(),
            driven: seen.to_vec(),
            cost_m2,
        }
    }

    /// Panels (h) and (i) by hand: cameras a, b, c over robots 1-5. No
    /// row before every camera has a view; then a {1, 2, 3}, b {2, 3, 4},
    /// c {4, 5}: a-b linked (2 shared), b-c one robot, so c is apart; b
    /// then sees 5 too and links c; a then sees 1 only and comes apart.
    /// A camera of no run is ignored. V is the sum of the latest V_j.
    #[test]
    fn the_units_panels_follow_v_and_the_camera_graph() {
        let s = Series {
            robots: vec![1, 2, 3, 4, 5],
            cameras: vec!["a".into(), "b".into(), "c".into()],
            units: vec![
                view("a", 10.0, &[1, 2, 3], 0.5),
                view("b", 10.0, &[2, 3, 4], 0.25),
                view("c", 10.0, &[4, 5], 0.125),
                view("b", 10.1, &[2, 3, 4, 5], 0.0625),
                view("z", 10.15, &[1, 2, 3, 4, 5], 9.0),
                view("a", 10.2, &[1], 0.0),
            ],
            ..Series::default()
        };
        assert_eq!(s.camera_pairs(), vec![(0, 1), (0, 2), (1, 2)]);
        let rows = s.units_timeline();
        let got: Vec<_> = rows
            .iter()
            .map(|r| (r.cost_m2.clone(), r.shared.clone(), r.connected, r.covered))
            .collect();
        assert_eq!(
            got,
            vec![
                (vec![0.5, 0.25, 0.125], vec![2, 0, 1], false, true),
                (vec![0.5, 0.0625, 0.125], vec![2, 0, 2], true, true),
                (vec![0.0, 0.0625, 0.125], vec![0, 0, 2], false, true),
            ]
        );
        let t: Vec<f64> = rows.iter().map(|r| r.t_s).collect();
        assert!(
            (t[0] - 0.0).abs() < 1e-12 && (t[2] - 0.2).abs() < 1e-9,
            "{t:?}"
        );
        let h = csv_h(&s);
        let mut lines = h.lines();
        assert_eq!(lines.next(), Some("t_s,V_m2,V_a_m2,V_b_m2,V_c_m2"));
        assert_eq!(lines.next(), Some("0,0.875,0.5,0.25,0.125"));
        let i = csv_i(&s);
        assert_eq!(
            i.lines().next(),
            Some("t_s,connected,covered,shared_a_b,shared_a_c,shared_b_c")
        );
        assert_eq!(i.lines().nth(1), Some("0,false,true,2,0,1"));
        // Robot 4 unseen once b loses it and c never had it.
        let mut s = s;
        s.units.push(view("b", 10.3, &[2, 3], 0.0));
        s.units.push(view("c", 10.3, &[5], 0.0));
        let last = s.units_timeline().pop().expect("a row");
        assert_eq!((last.connected, last.covered), (false, false));
        // And drawn: every panel, with the units' two.
        let dir = std::env::temp_dir().join(format!("plot-units-{}", std::process::id()));
        let files = plot_series(&s, &dir).expect("panels");
        let names: Vec<String> = files
            .iter()
            .filter_map(|f| f.file_name()?.to_str().map(String::from))
            .collect();
        for want in ["h-lyapunov.png", "h-lyapunov.svg", "i-camera-graph.svg"] {
            assert!(names.iter().any(|n| n == want), "{names:?}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
