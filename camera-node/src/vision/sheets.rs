//! Printable marker sheets: A4 pages of robot and landmark markers at their
//! configured physical size, each with its id labelled, as SVG (exact
//! vector size: print at 100 %) and PNG (300 dpi).
//!
//! Each marker is drawn as its black square (the size the configuration
//! names) inside a thin grey cut line one cell outside it: the white quiet
//! zone the detector needs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use opencv::core::{self, Mat, Point, Rect, Scalar, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgcodecs, imgproc};

use super::detect::opencv_dictionary;
use super::VisionError;
use crate::markers::{MarkerConfig, MarkerRole};

/// A4 portrait, millimetres.
const PAGE_MM: (f64, f64) = (210.0, 297.0);
/// Page margin, millimetres.
const MARGIN_MM: f64 = 12.0;
/// Space for a label under each marker, millimetres.
const LABEL_MM: f64 = 7.0;
/// PNG resolution.
const DPI: f64 = 300.0;

/// One marker to print.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetMarker {
    /// Dictionary id.
    pub marker_id: u32,
    /// Label printed under it.
    pub label: String,
    /// Side of the black square, millimetres.
    pub size_mm: f64,
}

/// The markers for these robots and the four landmarks of `config`.
pub fn markers_for(config: &MarkerConfig, robots: &[u32]) -> Vec<SheetMarker> {
    let mut out = Vec::new();
    for &r in robots {
        if let Some(m) = config.robot_marker(r) {
            out.push(SheetMarker {
                marker_id: m,
                label: format!("robot {r}  (marker {m}, {})", config.dictionary.name()),
                size_mm: config.robot_size_m * 1000.0,
            });
        }
    }
    for m in 0..config.dictionary.count() {
        if let Some(MarkerRole::Landmark(id)) = config.role(m) {
            out.push(SheetMarker {
                marker_id: m,
                label: format!("landmark {id}  (marker {m}): centre on the corner"),
                size_mm: config.landmark_size_m * 1000.0,
            });
        }
    }
    out
}

/// A placed marker: top-left of its black square, millimetres.
#[derive(Debug, Clone, PartialEq)]
struct Placed {
    marker: SheetMarker,
    x_mm: f64,
    y_mm: f64,
}

/// Packs markers row by row onto as many A4 pages as needed.
fn layout(
    markers: &[SheetMarker],
    cell_mm: impl Fn(&SheetMarker) -> f64,
) -> Result<Vec<Vec<Placed>>, VisionError> {
    let mut pages: Vec<Vec<Placed>> = vec![Vec::new()];
    let (mut x, mut y, mut row_h) = (MARGIN_MM, MARGIN_MM, 0.0f64);
    for m in markers {
        let quiet = cell_mm(m);
        let w = m.size_mm + 2.0 * quiet;
        let h = w + LABEL_MM;
        if w > PAGE_MM.0 - 2.0 * MARGIN_MM || h > PAGE_MM.1 - 2.0 * MARGIN_MM {
            return Err(VisionError::Render(format!(
                "a {:.0} mm marker does not fit on an A4 page; choose a smaller size",
                m.size_mm
            )));
        }
        if x + w > PAGE_MM.0 - MARGIN_MM {
            x = MARGIN_MM;
            y += row_h + 4.0;
            row_h = 0.0;
        }
        if y + h > PAGE_MM.1 - MARGIN_MM {
            pages.push(Vec::new());
            x = MARGIN_MM;
            y = MARGIN_MM;
            row_h = 0.0;
        }
        pages.last_mut().expect("one page").push(Placed {
            marker: m.clone(),
            x_mm: x + quiet,
            y_mm: y + quiet,
        });
        x += w + 4.0;
        row_h = row_h.max(h);
    }
    Ok(pages)
}

/// The marker's cells (true: black), `bits + 2` per side.
fn cells(
    dict: &core::Ptr<aruco::Dictionary>,
    marker: u32,
    n: i32,
) -> Result<Vec<bool>, VisionError> {
    let mut img = Mat::default();
    aruco::draw_marker(dict, marker as i32, n, &mut img, 1)?;
    let mut out = Vec::with_capacity((n * n) as usize);
    for r in 0..n {
        for c in 0..n {
            out.push(*img.at_2d::<u8>(r, c)? < 128);
        }
    }
    Ok(out)
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Writes `<prefix>-<page>.svg` and `.png` into `dir`; returns the files.
pub fn write_sheets(
    config: &MarkerConfig,
    markers: &[SheetMarker],
    dir: &Path,
    prefix: &str,
) -> Result<Vec<PathBuf>, VisionError> {
    let dict = opencv_dictionary(config.dictionary)?;
    let n = config.dictionary.bits() as i32 + 2;
    let cell_mm = |m: &SheetMarker| m.size_mm / f64::from(n);
    let pages = layout(markers, cell_mm)?;
    std::fs::create_dir_all(dir).map_err(|e| VisionError::File {
        path: dir.display().to_string(),
        problem: e.to_string(),
    })?;
    let mut files = Vec::new();
    let px = |mm: f64| (mm / 25.4 * DPI).round() as i32;
    for (k, page) in pages.iter().enumerate() {
        let mut svg = String::new();
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}mm" height="{h}mm" viewBox="0 0 {w} {h}">"#,
            w = PAGE_MM.0,
            h = PAGE_MM.1
        );
        let _ = writeln!(
            svg,
            r#"<rect width="{}" height="{}" fill="white"/>"#,
            PAGE_MM.0, PAGE_MM.1
        );
        let mut png = Mat::new_rows_cols_with_default(
            px(PAGE_MM.1),
            px(PAGE_MM.0),
            core::CV_8UC1,
            Scalar::all(255.0),
        )?;
        for p in page {
            let bits = cells(&dict, p.marker.marker_id, n)?;
            let c = cell_mm(&p.marker);
            let q = c; // quiet zone: one cell
            let _ = writeln!(
                svg,
                r#"<rect x="{:.3}" y="{:.3}" width="{:.3}" height="{:.3}" fill="none" stroke="grey" stroke-width="0.2"/>"#,
                p.x_mm - q,
                p.y_mm - q,
                p.marker.size_mm + 2.0 * q,
                p.marker.size_mm + 2.0 * q
            );
            imgproc::rectangle(
                &mut png,
                Rect::new(
                    px(p.x_mm - q),
                    px(p.y_mm - q),
                    px(p.marker.size_mm + 2.0 * q),
                    px(p.marker.size_mm + 2.0 * q),
                ),
                Scalar::all(190.0),
                1,
                imgproc::LINE_8,
                0,
            )?;
            for r in 0..n {
                for col in 0..n {
                    if bits[(r * n + col) as usize] {
                        let (x, y) = (p.x_mm + f64::from(col) * c, p.y_mm + f64::from(r) * c);
                        // Slight overlap so that no hairline shows between cells.
                        let _ = writeln!(
                            svg,
                            r#"<rect x="{x:.3}" y="{y:.3}" width="{w:.3}" height="{w:.3}" fill="black"/>"#,
                            w = c + 0.01
                        );
                        let (x0, y0) = (px(x), px(y));
                        let (x1, y1) = (px(x + c), px(y + c));
                        imgproc::rectangle(
                            &mut png,
                            Rect::new(x0, y0, x1 - x0, y1 - y0),
                            Scalar::all(0.0),
                            -1,
                            imgproc::LINE_8,
                            0,
                        )?;
                    }
                }
            }
            let ty = p.y_mm + p.marker.size_mm + q + 4.5;
            let _ = writeln!(
                svg,
                r#"<text x="{:.3}" y="{:.3}" font-family="sans-serif" font-size="3.5">{} · {:.0} mm</text>"#,
                p.x_mm - q,
                ty,
                escape(&p.marker.label),
                p.marker.size_mm
            );
            imgproc::put_text(
                &mut png,
                &format!("{}  {:.0} mm", p.marker.label, p.marker.size_mm),
                Point::new(px(p.x_mm - q), px(ty)),
                imgproc::FONT_HERSHEY_SIMPLEX,
                1.2,
                Scalar::all(0.0),
                2,
                imgproc::LINE_AA,
                false,
            )?;
        }
        svg.push_str("</svg>\n");
        let stem = format!("{prefix}-{}", k + 1);
        let svg_path = dir.join(format!("{stem}.svg"));
        std::fs::write(&svg_path, svg).map_err(|e| VisionError::File {
            path: svg_path.display().to_string(),
            problem: e.to_string(),
        })?;
        let png_path = dir.join(format!("{stem}.png"));
        let params = Vector::<i32>::new();
        if !imgcodecs::imwrite(&png_path, &png, &params)? {
            return Err(VisionError::File {
                path: png_path.display().to_string(),
                problem: "could not write the PNG".into(),
            });
        }
        files.push(svg_path);
        files.push(png_path);
    }
    Ok(files)
}

/// Pixels per millimetre of the PNG sheets.
pub fn png_px_per_mm() -> f64 {
    DPI / 25.4
}
