//! The robots' colours, by rank among the ids: the same in every figure
//! panel and in the live view.

use plotters::style::RGBColor;

/// Robots' colours, by rank.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of the robot of this rank.
pub fn colour(rank: usize) -> RGBColor {
    PALETTE[rank % PALETTE.len()]
}
