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
//!
//! Times are seconds from the first frame. A robot has the same colour in
//! every panel (by its rank among the ids).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use protocol::{ControllerStatus, ImagePoints, RobotId, WorldState};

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
    /// Image points of the first camera.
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
        }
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
            .chain([w.camera.position_m[0]])
    });
    let ys = s.world.iter().flat_map(|w| {
        w.robots
            .iter()
            .map(|r| r.pose.y_m)
            .chain([w.camera.position_m[1]])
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
            "(a) Top view: robots' paths and the camera's path",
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
    // The camera's path, grey.
    t!(chart
        .draw_series(LineSeries::new(
            s.world
                .iter()
                .map(|w| (w.camera.position_m[0], w.camera.position_m[1])),
            RGBColor(150, 150, 150).stroke_width(1),
        ))
        .map(|a| a.label("camera").legend(|(x, y)| PathElement::new(
            vec![(x, y), (x + 20, y)],
            RGBColor(150, 150, 150)
        ))));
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

/// Writes panels (a)-(e), and (g) for a run that travels, of a recording
/// into `dir`; returns the files.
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
}
