//! Cameras that keep their robots in view (Aranda et al., IEEE T-RO
//! 31(4), 2015, Algorithm 1), as the simulated world flies them
//! (`motion = { kind = "keep-shared", ... }`). Pure functions of what the
//! cameras see; no I/O.
//!
//! - [`kept_sets`]: from the first frame, each camera keeps, for each
//!   camera it shares two or more robots with, two of those (the two
//!   nearest the midpoint of the two cameras, so that both keep the same
//!   pair and their link holds), and every robot only it sees.
//! - [`keep_step`]: one step of a camera toward the centroid of its kept
//!   robots, at the height at which the farthest of them is
//!   `image_radius_px` from the image's centre (a camera looking straight
//!   down sees a floor point `d` metres off its axis `f d / h` pixels from
//!   the centre), never under `min_height_m`.
//!
//! The world decides from the ground truth projected through each
//! camera (the drone's own image, without its noise), on the floor. A
//! camera also keeps its own four landmarks in view (our addition: its
//! unit rectifies its image by them, so a drone that lost them could not
//! place anyone): they count as kept points in [`keep_step`].

/// A keep-shared camera's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keeping {
    /// The lowest it flies, metres.
    pub min_height_m: f64,
    /// Where the farthest kept robot stays, pixels from the image centre.
    pub image_radius_px: f64,
    /// How fast it closes on its place, 1/s.
    pub gain_per_s: f64,
}

/// Each camera's kept robots (indices into `robots`, ascending), from
/// what each camera sees (`seen[c]`, indices) and where each camera is
/// over the floor (`ground[c]`).
pub fn kept_sets(seen: &[Vec<usize>], ground: &[[f64; 2]], robots: &[[f64; 2]]) -> Vec<Vec<usize>> {
    let n = seen.len();
    (0..n)
        .map(|c| {
            let mut kept: Vec<usize> = seen[c]
                .iter()
                .copied()
                .filter(|r| (0..n).all(|l| l == c || !seen[l].contains(r)))
                .collect();
            for l in (0..n).filter(|&l| l != c) {
                let mut shared: Vec<usize> = seen[c]
                    .iter()
                    .copied()
                    .filter(|r| seen[l].contains(r))
                    .collect();
                if shared.len() < 2 {
                    continue;
                }
                let mid = [
                    (ground[c][0] + ground[l][0]) / 2.0,
                    (ground[c][1] + ground[l][1]) / 2.0,
                ];
                let d = |r: usize| (robots[r][0] - mid[0]).hypot(robots[r][1] - mid[1]);
                shared.sort_by(|&a, &b| d(a).total_cmp(&d(b)).then(a.cmp(&b)));
                kept.extend(&shared[..2]);
            }
            kept.sort_unstable();
            kept.dedup();
            kept
        })
        .collect()
}

/// A camera at `p` (`[x, y, height]`) after `dt_s` of keeping `kept`
/// (their floor points) in view with focal length `focal_px`; unmoved
/// when it keeps nobody.
pub fn keep_step(
    p: [f64; 3],
    kept: &[[f64; 2]],
    k: &Keeping,
    focal_px: f64,
    dt_s: f64,
) -> [f64; 3] {
    if kept.is_empty() {
        return p;
    }
    let n = kept.len() as f64;
    let c = kept
        .iter()
        .fold([0.0, 0.0], |a, q| [a[0] + q[0] / n, a[1] + q[1] / n]);
    let reach = kept
        .iter()
        .fold(0.0f64, |m, q| m.max((q[0] - c[0]).hypot(q[1] - c[1])));
    let height = (focal_px * reach / k.image_radius_px).max(k.min_height_m);
    let a = (k.gain_per_s * dt_s).min(1.0);
    [
        p[0] + a * (c[0] - p[0]),
        p[1] + a * (c[1] - p[1]),
        p[2] + a * (height - p[2]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three cameras in a row over eight robots, by hand: a sees robots
    /// 0-3, b 2-6, c 5-7. a and b share 2 and 3 (both kept by both); b
    /// and c share 5 and 6. a keeps 0, 1 (only it) and 2, 3; b keeps 4
    /// (only it) and 2, 3, 5, 6; c keeps 7 and 5, 6. With a third shared
    /// robot, the two nearest the cameras' midpoint are kept.
    #[test]
    fn each_camera_keeps_two_shared_robots_per_neighbour_and_its_own() {
        let robots: Vec<[f64; 2]> = (0..8).map(|i| [i as f64 * 0.5, 0.0]).collect();
        let seen = vec![vec![0, 1, 2, 3], vec![2, 3, 4, 5, 6], vec![5, 6, 7]];
        let ground = [[0.75, 0.0], [2.0, 0.0], [3.25, 0.0]];
        let k = kept_sets(&seen, &ground, &robots);
        assert_eq!(
            k,
            vec![vec![0, 1, 2, 3], vec![2, 3, 4, 5, 6], vec![5, 6, 7]]
        );
        // a and b share 1, 2 and 3; their midpoint is x = 1.375: 2 (x = 1)
        // and 3 (x = 1.5) are nearest, 1 (x = 0.5) is not kept by b.
        let seen = vec![vec![0, 1, 2, 3], vec![1, 2, 3, 4]];
        let k = kept_sets(&seen, &ground[..2], &robots);
        assert_eq!(k, vec![vec![0, 2, 3], vec![2, 3, 4]]);
    }

    /// One step by hand: kept robots at (0, 0) and (1, 0): centroid
    /// (0.5, 0), reach 0.5 m; f = 800 px, radius 400 px: height 1 m; a
    /// camera at (1.5, 1, 3) with gain 0.5/s over 0.1 s closes 5 % of the
    /// way: (1.45, 0.95, 2.9). Under the minimum height it holds 2 m.
    #[test]
    fn a_step_closes_on_the_centroid_at_the_height_of_the_farthest() {
        let k = Keeping {
            min_height_m: 0.5,
            image_radius_px: 400.0,
            gain_per_s: 0.5,
        };
        let p = keep_step([1.5, 1.0, 3.0], &[[0.0, 0.0], [1.0, 0.0]], &k, 800.0, 0.1);
        for (got, want) in p.iter().zip([1.45, 0.95, 2.9]) {
            assert!((got - want).abs() < 1e-12, "{p:?}");
        }
        let high = Keeping {
            min_height_m: 2.0,
            ..k
        };
        let p = keep_step(
            [0.5, 0.0, 2.0],
            &[[0.0, 0.0], [1.0, 0.0]],
            &high,
            800.0,
            0.1,
        );
        assert_eq!(p, [0.5, 0.0, 2.0]);
        assert_eq!(
            keep_step([1.0, 2.0, 3.0], &[], &k, 800.0, 0.1),
            [1.0, 2.0, 3.0]
        );
    }
}
