//! Several cameras' run, as the launcher watches it: each control unit's
//! view of each frame ([`UnitStatus`]: the robots it saw, its cost `V_j`)
//! in, the camera graph `G_c` and the paper's conditions out
//! ([`CamerasSummary`], the summary's `cameras`). After each view the
//! graph of the latest view of every unit is checked: a run where it came
//! apart, or left a robot uncovered, says how often and who.

use std::collections::BTreeMap;

use controller_node::multicam::{CameraGraph, GraphConditions};
use protocol::{RobotId, UnitStatus};
use serde::{Deserialize, Serialize};

/// What the summary says of the cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CamerasSummary {
    /// Each unit's last view: the robots its camera saw.
    pub seen: BTreeMap<String, Vec<RobotId>>,
    /// The graph's links: two cameras and the robots they share (two or
    /// more).
    pub links: Vec<(String, String, Vec<RobotId>)>,
    /// Every camera linked to every other (Proposition 1).
    pub connected: bool,
    /// Every robot seen by some camera (Proposition 1).
    pub covered: bool,
    /// The robots no camera saw at the end.
    pub uncovered: Vec<RobotId>,
    /// A tree (Corollary 1).
    pub tree: bool,
    /// Linked cameras share exactly two robots, others none (Corollary 1).
    pub exactly_two_shared: bool,
    /// No robot in three views (Corollary 1).
    pub no_triple_overlap: bool,
    /// `V = sum_j V_j` of the units' last views, square metres.
    pub cost_m2: f64,
    /// Views received.
    pub views: u64,
    /// Of them, how many left the graph not connected ...
    pub disconnected: u64,
    /// ... or a robot uncovered.
    pub uncovered_views: u64,
    /// Each robot uncovered at some point, with how many views.
    pub ever_uncovered: BTreeMap<RobotId, u64>,
    /// How many times a unit's set of driven robots changed (the
    /// topology's switches; with a dwell time, `[controller.unit]
    /// dwell_s`, at most one per unit per dwell).
    #[serde(default)]
    pub switches: u64,
    /// The run over time: `V(t)` and the graph's state, at most one
    /// sample a second, and one more whenever the graph's state changed
    /// (the figure panels `V(t)` and the graph over time).
    #[serde(default)]
    pub timeline: Vec<CamerasSample>,
}

/// One moment of [`CamerasSummary::timeline`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CamerasSample {
    /// Seconds since the first complete view (the units' stamps).
    pub t_s: f64,
    /// `V = sum_j V_j`, square metres.
    pub cost_m2: f64,
    /// The graph was connected.
    pub connected: bool,
    /// Every robot was seen.
    pub covered: bool,
    /// Its links: two cameras' indices in the run's order and how many
    /// robots they share.
    pub links: Vec<(u32, u32, u32)>,
}

/// The cameras' run so far.
#[derive(Debug, Clone, Default)]
pub struct CamerasWatch {
    team: Vec<RobotId>,
    cameras: Vec<String>,
    last: BTreeMap<String, UnitStatus>,
    views: u64,
    disconnected: u64,
    uncovered_views: u64,
    ever_uncovered: BTreeMap<RobotId, u64>,
    first_stamp_s: Option<f64>,
    timeline: Vec<CamerasSample>,
    switches: u64,
}

/// The timeline's spacing, seconds.
const TIMELINE_EVERY_S: f64 = 1.0;

impl CamerasWatch {
    /// A run of `team` under `cameras` (the scenario's, by id).
    pub fn new(team: &[RobotId], cameras: &[String]) -> Self {
        Self {
            team: team.to_vec(),
            cameras: cameras.to_vec(),
            ..Self::default()
        }
    }

    /// One unit's view of a frame; a camera not of the run is ignored.
    pub fn on_view(&mut self, v: UnitStatus) {
        if !self.cameras.contains(&v.camera_id) {
            return;
        }
        let stamp_s = v.stamp_s;
        if self
            .last
            .get(&v.camera_id)
            .is_some_and(|l| l.driven != v.driven)
        {
            self.switches += 1;
        }
        self.last.insert(v.camera_id.clone(), v);
        // Counted once every unit has said something.
        if self.last.len() < self.cameras.len() {
            return;
        }
        self.views += 1;
        let c = self.conditions();
        if !c.connected() {
            self.disconnected += 1;
        }
        if !c.covered() {
            self.uncovered_views += 1;
        }
        for r in &c.uncovered {
            *self.ever_uncovered.entry(*r).or_default() += 1;
        }
        let t0 = *self.first_stamp_s.get_or_insert(stamp_s);
        let sample = CamerasSample {
            t_s: stamp_s - t0,
            cost_m2: self.last.values().map(|v| v.cost_m2).sum(),
            connected: c.connected(),
            covered: c.covered(),
            links: c
                .links
                .iter()
                .map(|(a, b, shared)| (*a, *b, shared.len() as u32))
                .collect(),
        };
        let due = self.timeline.last().is_none_or(|l| {
            sample.t_s - l.t_s >= TIMELINE_EVERY_S - 1e-9
                || (l.connected, l.covered, &l.links)
                    != (sample.connected, sample.covered, &sample.links)
        });
        if due {
            self.timeline.push(sample);
        }
    }

    fn conditions(&self) -> GraphConditions {
        let graph = CameraGraph::new(self.cameras.iter().enumerate().map(|(i, id)| {
            let seen = self
                .last
                .get(id)
                .map(|v| v.seen.clone())
                .unwrap_or_default();
            (i as u32, seen)
        }));
        graph.conditions(&self.team)
    }

    /// The summary now (the cameras without a view yet see nothing).
    pub fn summary(&self) -> CamerasSummary {
        let c = self.conditions();
        let name = |i: u32| self.cameras[i as usize].clone();
        CamerasSummary {
            seen: self
                .cameras
                .iter()
                .map(|id| {
                    let seen = self
                        .last
                        .get(id)
                        .map(|v| v.seen.clone())
                        .unwrap_or_default();
                    (id.clone(), seen)
                })
                .collect(),
            links: c
                .links
                .iter()
                .map(|(a, b, shared)| (name(*a), name(*b), shared.clone()))
                .collect(),
            connected: c.connected(),
            covered: c.covered(),
            uncovered: c.uncovered.clone(),
            tree: c.tree(),
            exactly_two_shared: c.not_two.is_empty(),
            no_triple_overlap: c.in_three.is_empty(),
            cost_m2: self.last.values().map(|v| v.cost_m2).sum(),
            views: self.views,
            disconnected: self.disconnected,
            uncovered_views: self.uncovered_views,
            ever_uncovered: self.ever_uncovered.clone(),
            switches: self.switches,
            timeline: self.timeline.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A switch is a unit's driven set changing from its last view: two
    /// here (a: {1, 2} to {1, 2, 3}, back to {1, 2}); b's first view and
    /// a's unchanged ones are none.
    #[test]
    fn switches_count_changes_of_a_units_driven_set() {
        let mut w = CamerasWatch::new(&[1, 2, 3], &["a".into(), "b".into()]);
        for (cam, frame, seen) in [
            ("a", 1, &[1, 2][..]),
            ("b", 1, &[2, 3][..]),
            ("a", 2, &[1, 2][..]),
            ("a", 3, &[1, 2, 3][..]),
            ("b", 2, &[2, 3][..]),
            ("a", 4, &[1, 2][..]),
        ] {
            w.on_view(view(cam, frame, seen, 0.0));
        }
        assert_eq!(w.summary().switches, 2);
    }

    fn view(camera: &str, frame: u64, seen: &[RobotId], cost: f64) -> UnitStatus {
        UnitStatus {
            camera_id: camera.into(),
            frame,
            stamp_s: frame as f64 * 0.1,
            seen: seen.to_vec(),
            driven: seen.to_vec(),
            cost_m2: cost,
        }
    }

    /// The paper's first case by hand: S1 = {1, 2, 3}, S2 = {2, 3, 4} is
    /// a tree of one link sharing exactly {2, 3}; then robot 4 leaves
    /// camera b and robots 2 and 3 leave camera a: b sees {2, 3} only,
    /// a sees {1}: not connected, 4 uncovered, counted.
    #[test]
    fn the_graph_of_the_units_last_views_by_hand() {
        let cams = ["a".to_string(), "b".to_string()];
        let mut w = CamerasWatch::new(&[1, 2, 3, 4], &cams);
        w.on_view(view("a", 1, &[1, 2, 3], 0.5));
        assert_eq!(w.summary().views, 0, "not counted before every unit spoke");
        w.on_view(view("b", 1, &[2, 3, 4], 0.25));
        w.on_view(view("z", 1, &[1, 2, 3, 4], 9.0));
        let s = w.summary();
        assert_eq!(s.links, vec![("a".into(), "b".into(), vec![2, 3])]);
        assert!(s.connected && s.covered && s.tree && s.exactly_two_shared && s.no_triple_overlap);
        assert_eq!(s.cost_m2, 0.75);
        assert_eq!((s.views, s.disconnected, s.uncovered_views), (1, 0, 0));
        w.on_view(view("b", 2, &[2, 3], 0.1));
        w.on_view(view("a", 2, &[1], 0.0));
        let s = w.summary();
        assert!(!s.connected && !s.covered && !s.tree);
        assert_eq!(s.uncovered, [4]);
        assert_eq!(s.seen["a"], [1]);
        assert_eq!((s.views, s.disconnected, s.uncovered_views), (3, 1, 2));
        assert_eq!(s.ever_uncovered, BTreeMap::from([(4, 2)]));
        assert!((s.cost_m2 - 0.1).abs() < 1e-15);
        // The timeline: the first complete view, then each change of the
        // graph (4 uncovered, then the link gone), stamps 0.1 s apart.
        type Moment = (f64, f64, bool, bool, Vec<(u32, u32, u32)>);
        let t: Vec<Moment> = s
            .timeline
            .iter()
            .map(|x| {
                let t = (x.t_s * 1e9).round() / 1e9;
                let v = (x.cost_m2 * 1e9).round() / 1e9;
                (t, v, x.connected, x.covered, x.links.clone())
            })
            .collect();
        assert_eq!(
            t,
            vec![
                (0.0, 0.75, true, true, vec![(0, 1, 2)]),
                (0.1, 0.6, true, false, vec![(0, 1, 2)]),
                (0.1, 0.1, false, false, vec![]),
            ]
        );
    }

    /// The timeline keeps one sample a second while nothing changes.
    #[test]
    fn the_timeline_samples_once_a_second() {
        let cams = ["a".to_string(), "b".to_string()];
        let mut w = CamerasWatch::new(&[1, 2, 3, 4], &cams);
        for frame in 0..=25 {
            w.on_view(view("a", frame, &[1, 2, 3], 0.5));
            w.on_view(view("b", frame, &[2, 3, 4], 0.25));
        }
        let t: Vec<f64> = w
            .summary()
            .timeline
            .iter()
            .map(|x| (x.t_s * 1e6).round() / 1e6)
            .collect();
        assert_eq!(t, vec![0.0, 1.0, 2.0]);
    }
}
