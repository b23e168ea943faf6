//! Every way the geometry and the control law can refuse their input.

use protocol::{LandmarkId, ObservationError, RobotId};
use thiserror::Error;

/// Why landmarks cannot rectify an image.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LandmarkProblem {
    /// A landmark of the layout is not in the image.
    #[error("landmark {0} is not seen")]
    Missing(LandmarkId),
    /// Three of the four landmarks are (nearly) on one line.
    #[error("three landmarks are nearly collinear")]
    Collinear,
    /// The landmarks, in their declared order, do not form a convex
    /// quadrilateral: the order is wrong or a detection is off.
    #[error("the landmarks in their declared order do not form a convex quadrilateral (check the counter-clockwise order of the ids)")]
    NotConvex,
    /// The imaged line at infinity of the floor passes between the landmarks:
    /// they cannot all be on the floor (wrong ids or a false detection).
    #[error(
        "the floor's vanishing line passes between the landmarks (wrong ids or a false detection)"
    )]
    HorizonThroughLandmarks,
    /// Too few line pairs were given to the stratified method.
    #[error("{needed} {what} line pairs are needed, {given} given")]
    TooFewLinePairs {
        /// Which kind of pairs.
        what: &'static str,
        /// How many are needed.
        needed: usize,
        /// How many were given.
        given: usize,
    },
    /// The imaged parallel lines do not determine a vanishing line.
    #[error("the parallel line pairs do not determine a vanishing line")]
    NoVanishingLine,
    /// The orthogonality constraints give no positive-definite conic.
    #[error("the orthogonal line pairs are inconsistent (no real metric upgrade)")]
    InconsistentOrthogonality,
    /// The reference length is zero, negative or not finite.
    #[error("the reference length must be positive and finite")]
    BadReferenceLength,
}

/// Why the geometry or the control law cannot produce a result.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeometryError {
    /// Fewer than two robots are seen in both the current and the target image.
    #[error("{found} robot(s) common to the current and target images; at least 2 are needed")]
    TooFewCommonRobots {
        /// How many were common.
        found: usize,
    },
    /// The common robots of the current image are all at one point.
    #[error("the robots of the current image are all at one point")]
    DegenerateRobotSet,
    /// The target robots are all at one point: no formation to reach.
    #[error("the robots of the target image are all at one point")]
    DegenerateTarget,
    /// The landmarks cannot rectify the image.
    #[error("degenerate landmarks: {0}")]
    DegenerateLandmarks(#[from] LandmarkProblem),
    /// A robot's point lies on the image's vanishing line (it cannot be on the floor).
    #[error("robot {0} is not on the floor seen by the camera (beyond the vanishing line)")]
    RobotOffFloor(RobotId),
    /// A number in the input is NaN or infinite, or the observations are malformed.
    #[error("invalid input: {0}")]
    InvalidObservation(#[from] ObservationError),
    /// A non-finite number appeared where the input was finite.
    #[error("non-finite input: {0}")]
    NonFinite(&'static str),
}
