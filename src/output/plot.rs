//! Headless line-chart rendering to PNG.
//!
//! Figures are grids of [`Panel`]s, each holding one or more [`Series`].
//! Rendering uses `plotters` with its bitmap backend and the `ab_glyph` text
//! renderer. The DejaVu Sans font is embedded in the binary, so no system
//! fonts (and no font-config lookup) are needed: this works on bare CI boxes.
//!
//! Data are plain `f64` slices; units are the caller's business. Non-finite
//! values (NaN, ±inf) are skipped and break the line; very long series are
//! decimated (per-bucket min/max) before drawing so peaks are preserved.

#![cfg_attr(not(feature = "plots"), allow(dead_code))]

use std::path::{Path, PathBuf};
#[cfg(feature = "plots")]
use std::sync::OnceLock;

#[cfg(feature = "plots")]
use plotters::backend::RGBPixel;
#[cfg(feature = "plots")]
use plotters::coord::Shift;
#[cfg(feature = "plots")]
use plotters::element::DashedPathElement;
#[cfg(feature = "plots")]
use plotters::prelude::*;
#[cfg(feature = "plots")]
use plotters::style::FontStyle;

#[cfg(feature = "plots")]
/// The embedded font (DejaVu Sans, see `assets/fonts/LICENSE-DejaVu.txt`).
static FONT_BYTES: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));

#[cfg(feature = "plots")]
/// Family name under which the embedded font is registered.
pub(crate) const FONT_FAMILY: &str = "sans-serif";

/// Maximum number of points drawn per series after decimation.
const MAX_DRAW_POINTS: usize = 4000;

/// If a series is broken by non-finite values into more pieces than this,
/// the pieces are joined for drawing (otherwise decimation could not bound
/// the number of drawn points).
const MAX_SEGMENTS: usize = MAX_DRAW_POINTS / 8;

/// Height in pixels of the band holding the figure title (0 if no title).
const TITLE_BAND: u32 = 40;

/// Smallest accepted panel size in pixels.
const MIN_PANEL: (u32, u32) = (120, 100);

/// Largest accepted figure, in pixels (width × height).
const MAX_PIXELS: u64 = 100_000_000;

/// Relative margin added on each side of the data range.
const RANGE_MARGIN: f64 = 0.05;

/// Axis label areas (pixels).
const X_LABEL_AREA: u32 = 48;
const Y_LABEL_AREA: u32 = 72;

#[cfg(feature = "plots")]
/// Fixed colour palette (matplotlib "tab10"), cycled per series in a panel.
const PALETTE: [RGBColor; 10] = [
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

/// How a series' line is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LineStyle {
    /// Continuous line (e.g. measured / simulated signals).
    #[default]
    Solid,
    /// Dashed line (e.g. desired / reference trajectories).
    Dashed,
    /// Unconnected markers (e.g. measured points of an identification).
    Markers,
}

/// One line in a panel: `y` against `x`, both of the same length.
#[derive(Debug, Clone)]
pub struct Series<'a> {
    /// Legend text; an empty label gets no legend entry.
    pub label: String,
    /// Abscissa values.
    pub x: &'a [f64],
    /// Ordinate values; must have the same length as `x`.
    pub y: &'a [f64],
    /// Stroke style.
    pub style: LineStyle,
}

/// One chart (axes, labels, legend) in the figure grid.
#[derive(Debug, Clone)]
pub struct Panel<'a> {
    /// Panel caption (may be empty).
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// Lines to draw; colours are assigned from a fixed palette in order.
    pub series: Vec<Series<'a>>,
    /// Use the same data units per pixel on both axes (e.g. x–y tip paths).
    pub equal_aspect: bool,
}

/// A whole image: title band on top, panels laid out row-major in a grid.
#[derive(Debug, Clone)]
pub struct Figure<'a> {
    /// Figure title (may be empty, then no title band is reserved).
    pub title: String,
    /// Panels, filled into the grid row by row.
    pub panels: Vec<Panel<'a>>,
    /// Number of grid columns (0 is treated as 1); rows are computed.
    pub columns: usize,
    /// Size of each panel cell in pixels (width, height).
    pub panel_size: (u32, u32),
}

/// Errors from plotting.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The figure description is unusable (no panels, bad size, ...).
    #[error("invalid figure: {0}")]
    InvalidFigure(String),
    /// A series has `x` and `y` of different lengths.
    #[error("series `{series}` in panel `{panel}`: x has {x_len} values but y has {y_len}")]
    LengthMismatch {
        /// Title of the panel containing the series.
        panel: String,
        /// Label of the offending series.
        series: String,
        /// Length of `x`.
        x_len: usize,
        /// Length of `y`.
        y_len: usize,
    },
    /// The embedded font could not be registered.
    #[error("embedded font could not be loaded")]
    Font,
    /// Drawing into the pixel buffer failed.
    #[error("drawing failed: {0}")]
    Draw(String),
    /// Writing / encoding the PNG file failed.
    #[error("cannot write PNG `{}`: {message}", path.display())]
    Write {
        /// Target file.
        path: PathBuf,
        /// Underlying cause (I/O or encoder error).
        message: String,
    },
    /// flexarm was built without the `plots` feature: no figure can be drawn.
    #[error("cannot plot `{}`: flexarm was built without the `plots` feature", path.display())]
    NotBuilt {
        /// Target file.
        path: PathBuf,
    },
    /// Any rendering error, annotated with the file that was being written.
    #[error("cannot plot `{}`: {source}", path.display())]
    Render {
        /// Target file.
        path: PathBuf,
        /// Underlying rendering error.
        #[source]
        source: Box<PlotError>,
    },
}

/// Without the `plots` feature: no PNG is drawn; always [`PlotError::NotBuilt`].
#[cfg(not(feature = "plots"))]
pub fn write_png(path: &Path, _fig: &Figure) -> Result<(), PlotError> {
    Err(PlotError::NotBuilt {
        path: path.to_path_buf(),
    })
}

/// Without the `plots` feature: nothing is rendered; always [`PlotError::NotBuilt`].
#[cfg(not(feature = "plots"))]
pub fn render_rgb(_fig: &Figure) -> Result<(Vec<u8>, u32, u32), PlotError> {
    Err(PlotError::NotBuilt {
        path: PathBuf::new(),
    })
}

/// What a figure shows, for `plots.json` beside the PNGs (and tests): per panel its title,
/// axis labels, the plotted axis ranges (as drawn: data range plus margin) and per series its
/// label, style and finite / non-finite point counts with the finite y range.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FigureMeta {
    /// PNG file name.
    pub file: String,
    /// Figure title.
    pub title: String,
    /// Panels in drawing order.
    pub panels: Vec<PanelMeta>,
}

/// One panel of a [`FigureMeta`].
#[derive(Debug, Clone, serde::Serialize)]
pub struct PanelMeta {
    /// Caption.
    pub title: String,
    /// Horizontal axis label.
    pub x_label: String,
    /// Vertical axis label.
    pub y_label: String,
    /// Plotted x range (before an equal-aspect widening).
    pub x_range: [f64; 2],
    /// Plotted y range (before an equal-aspect widening).
    pub y_range: [f64; 2],
    /// Series.
    pub series: Vec<SeriesMeta>,
}

/// One series of a [`PanelMeta`].
#[derive(Debug, Clone, serde::Serialize)]
pub struct SeriesMeta {
    /// Legend text ("" for none).
    pub label: String,
    /// "solid", "dashed" or "markers".
    pub style: String,
    /// Points with finite x and y.
    pub points: usize,
    /// Points skipped as non-finite.
    pub non_finite: usize,
    /// Finite y range, None without finite points.
    pub y_range: Option<[f64; 2]>,
}

impl FigureMeta {
    /// The description of `fig` written as `file`.
    pub fn of(file: &str, fig: &Figure) -> FigureMeta {
        let panels = fig
            .panels
            .iter()
            .map(|p| {
                let finite = || {
                    p.series.iter().flat_map(|s| {
                        s.x.iter()
                            .zip(s.y)
                            .filter(|(x, y)| x.is_finite() && y.is_finite())
                    })
                };
                let xr = axis_range(finite().map(|(x, _)| *x));
                let yr = axis_range(finite().map(|(_, y)| *y));
                PanelMeta {
                    title: p.title.clone(),
                    x_label: p.x_label.clone(),
                    y_label: p.y_label.clone(),
                    x_range: [xr.0, xr.1],
                    y_range: [yr.0, yr.1],
                    series: p
                        .series
                        .iter()
                        .map(|s| {
                            let ys: Vec<f64> =
                                s.x.iter()
                                    .zip(s.y)
                                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                                    .map(|(_, y)| *y)
                                    .collect();
                            SeriesMeta {
                                label: s.label.clone(),
                                style: match s.style {
                                    LineStyle::Solid => "solid",
                                    LineStyle::Dashed => "dashed",
                                    LineStyle::Markers => "markers",
                                }
                                .into(),
                                points: ys.len(),
                                non_finite: s.x.len().min(s.y.len()) - ys.len(),
                                y_range: (!ys.is_empty()).then(|| {
                                    [
                                        ys.iter().copied().fold(f64::INFINITY, f64::min),
                                        ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                                    ]
                                }),
                            }
                        })
                        .collect(),
                }
            })
            .collect();
        FigureMeta {
            file: file.to_string(),
            title: fig.title.clone(),
            panels,
        }
    }
}

#[cfg(feature = "plots")]
/// Registers the embedded font with plotters exactly once.
pub(crate) fn ensure_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

#[cfg(feature = "plots")]
fn draw_err<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Draw(e.to_string())
}

#[cfg(feature = "plots")]
/// Renders `fig` into a PNG file at `path`.
///
/// The parent directory must exist and the extension must be `png` (the
/// encoder picks the format from it). All errors carry `path` in their message.
pub fn write_png(path: &Path, fig: &Figure) -> Result<(), PlotError> {
    let is_png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !is_png {
        return Err(PlotError::Write {
            path: path.to_path_buf(),
            message: "file extension must be .png".into(),
        });
    }
    let (buf, w, h) = render_rgb(fig).map_err(|e| PlotError::Render {
        path: path.to_path_buf(),
        source: Box::new(e),
    })?;
    let write_err = |e: &dyn std::fmt::Display| PlotError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut backend = BitMapBackend::new(path, (w, h));
    backend
        .blit_bitmap((0, 0), (w, h), &buf)
        .map_err(|e| write_err(&e))?;
    backend.present().map_err(|e| write_err(&e))?;
    Ok(())
}

#[cfg(feature = "plots")]
/// Renders `fig` into an in-memory RGB8 buffer (row-major, 3 bytes per pixel).
///
/// Returns `(pixels, width, height)`. The image is
/// `columns * panel_size.0` wide and `rows * panel_size.1` (plus a 40 px
/// title band when the title is non-empty) high.
pub fn render_rgb(fig: &Figure) -> Result<(Vec<u8>, u32, u32), PlotError> {
    ensure_font()?;
    let layout = Layout::of(fig)?;
    // Validate and prepare all data before allocating / drawing anything.
    let prepared: Vec<Vec<PreparedSeries>> = fig
        .panels
        .iter()
        .map(prepare_panel)
        .collect::<Result<_, _>>()?;

    let (w, h) = (layout.width, layout.height);
    let len = usize::try_from(u64::from(w) * u64::from(h) * 3)
        .map_err(|_| PlotError::InvalidFigure("figure too large".into()))?;
    let mut buf = vec![0u8; len];
    {
        let backend = BitMapBackend::<RGBPixel>::with_buffer_and_format(&mut buf, (w, h))
            .map_err(draw_err)?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let body = if fig.title.is_empty() {
            root.clone()
        } else {
            let (band, body) = root.split_vertically(TITLE_BAND);
            band.draw_text(
                &fig.title,
                &font(22.0).pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                )),
                (w as i32 / 2, TITLE_BAND as i32 / 2),
            )
            .map_err(draw_err)?;
            body
        };
        let cells = body.split_evenly((layout.rows, layout.columns));
        for ((panel, series), cell) in fig.panels.iter().zip(&prepared).zip(cells.iter()) {
            draw_panel(cell, panel, series)?;
        }
        root.present().map_err(draw_err)?;
    }
    Ok((buf, w, h))
}

#[cfg(feature = "plots")]
/// Text style using the embedded font.
fn font(size: f64) -> TextStyle<'static> {
    (FONT_FAMILY, size).into_font().color(&BLACK)
}

/// Grid geometry of a figure.
#[derive(Debug, Clone, Copy)]
struct Layout {
    columns: usize,
    rows: usize,
    width: u32,
    height: u32,
}

impl Layout {
    fn of(fig: &Figure) -> Result<Self, PlotError> {
        let n = fig.panels.len();
        if n == 0 {
            return Err(PlotError::InvalidFigure("figure has no panels".into()));
        }
        let (pw, ph) = fig.panel_size;
        if pw < MIN_PANEL.0 || ph < MIN_PANEL.1 {
            return Err(PlotError::InvalidFigure(format!(
                "panel size {pw}x{ph} is below the minimum {}x{}",
                MIN_PANEL.0, MIN_PANEL.1
            )));
        }
        let columns = fig.columns.clamp(1, n);
        let rows = n.div_ceil(columns);
        let title = if fig.title.is_empty() { 0 } else { TITLE_BAND };
        let width = columns as u64 * u64::from(pw);
        let height = rows as u64 * u64::from(ph) + u64::from(title);
        if width * height > MAX_PIXELS || width > i32::MAX as u64 || height > i32::MAX as u64 {
            return Err(PlotError::InvalidFigure(format!(
                "figure of {width}x{height} pixels is too large"
            )));
        }
        Ok(Self {
            columns,
            rows,
            width: width as u32,
            height: height as u32,
        })
    }
}

/// A series split at non-finite values and decimated, ready to draw.
#[derive(Debug)]
struct PreparedSeries {
    segments: Vec<Vec<(f64, f64)>>,
}

fn prepare_panel(panel: &Panel) -> Result<Vec<PreparedSeries>, PlotError> {
    panel
        .series
        .iter()
        .map(|s| {
            if s.x.len() != s.y.len() {
                return Err(PlotError::LengthMismatch {
                    panel: panel.title.clone(),
                    series: s.label.clone(),
                    x_len: s.x.len(),
                    y_len: s.y.len(),
                });
            }
            Ok(prepare_series(s.x, s.y, MAX_DRAW_POINTS))
        })
        .collect()
}

/// Splits into finite runs and decimates to about `max_points` in total.
fn prepare_series(x: &[f64], y: &[f64], max_points: usize) -> PreparedSeries {
    let mut segments: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current = Vec::new();
    for (&xi, &yi) in x.iter().zip(y) {
        if xi.is_finite() && yi.is_finite() {
            current.push((xi, yi));
        } else if !current.is_empty() {
            segments.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        segments.push(current);
    }
    if segments.len() > MAX_SEGMENTS {
        // Too fragmented to honour the gaps within the point budget.
        segments = vec![segments.concat()];
    }
    let total: usize = segments.iter().map(Vec::len).sum();
    if total > max_points {
        for seg in &mut segments {
            let budget = ((max_points as u128 * seg.len() as u128) / total as u128) as usize;
            *seg = decimate(seg, budget.max(8));
        }
    }
    PreparedSeries { segments }
}

/// Reduces `points` to at most about `max_points`, keeping in each bucket the
/// points with minimum and maximum x and y (in original order) as well as the
/// first and last point, so extremes and peaks survive.
fn decimate(points: &[(f64, f64)], max_points: usize) -> Vec<(f64, f64)> {
    let n = points.len();
    let buckets = max_points.saturating_sub(2) / 4;
    if n <= max_points || buckets == 0 {
        return points.to_vec();
    }
    let mut out = Vec::with_capacity(buckets * 4 + 2);
    for b in 0..buckets {
        let start = b * n / buckets;
        let end = (b + 1) * n / buckets;
        if start >= end {
            continue;
        }
        let chunk = &points[start..end];
        let (mut ix_min, mut ix_max, mut iy_min, mut iy_max) = (0, 0, 0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.0 < chunk[ix_min].0 {
                ix_min = i;
            }
            if p.0 > chunk[ix_max].0 {
                ix_max = i;
            }
            if p.1 < chunk[iy_min].1 {
                iy_min = i;
            }
            if p.1 > chunk[iy_max].1 {
                iy_max = i;
            }
        }
        let mut idx = vec![ix_min, ix_max, iy_min, iy_max];
        if b == 0 {
            idx.push(0);
        }
        if b == buckets - 1 {
            idx.push(chunk.len() - 1);
        }
        idx.sort_unstable();
        idx.dedup();
        out.extend(idx.into_iter().map(|i| chunk[i]));
    }
    out
}

/// Data range of all prepared series along one axis, with margin and a
/// guaranteed minimum width. Falls back to `[0, 1]` without finite data.
fn axis_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo > hi {
        return (0.0, 1.0);
    }
    // Keep away from the edge of f64 so spans stay finite.
    const LIMIT: f64 = 1e300;
    let (lo, hi) = (lo.clamp(-LIMIT, LIMIT), hi.clamp(-LIMIT, LIMIT));
    let center = 0.5 * lo + 0.5 * hi;
    let min_span = (center.abs() * 1e-9).max(1e-200);
    let (lo, hi) = if hi - lo < min_span {
        let half = if center == 0.0 {
            1.0
        } else {
            center.abs() * 0.1
        };
        (center - half, center + half)
    } else {
        let m = (hi - lo) * RANGE_MARGIN;
        (lo - m, hi + m)
    };
    (lo.max(-2.0 * LIMIT), hi.min(2.0 * LIMIT))
}

/// Widens one of the ranges so both axes have the same units per pixel.
fn equalize(x: (f64, f64), y: (f64, f64), w: u32, h: u32) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (f64::from(w.max(1)), f64::from(h.max(1)));
    let scale = ((x.1 - x.0) / w).max((y.1 - y.0) / h);
    let widen = |r: (f64, f64), px: f64| {
        let c = 0.5 * r.0 + 0.5 * r.1;
        let half = 0.5 * scale * px;
        (c - half, c + half)
    };
    (widen(x, w), widen(y, h))
}

/// Maximum number of tick labels per axis.
const MAX_TICKS: usize = 7;

#[cfg(feature = "plots")]
/// The tick step plotters uses on `range` with [`MAX_TICKS`] labels: the spacing of its own
/// key points (steps of 10^k × {1, 0.5, 0.2}, chosen from the snapped end points), so the labels
/// get exactly the decimals that step needs (an estimate from the span alone once printed a
/// 0.005 step with 2 decimals: "0.01, 0.01, 0.01").
fn tick_step(range: (f64, f64)) -> f64 {
    use plotters::coord::ranged1d::Ranged;
    let (lo, hi) = (range.0.min(range.1), range.0.max(range.1));
    let span = (hi - lo).max(1e-300);
    let kp = plotters::coord::types::RangedCoordf64::from(lo..hi).key_points(MAX_TICKS);
    let step = kp
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    if step.is_finite() {
        step
    } else {
        10f64.powf(span.log10().floor())
    }
}

#[cfg(feature = "plots")]
/// Formats a tick value with a precision suited to the axis span.
fn fmt_tick(v: f64, range: (f64, f64)) -> String {
    let step = tick_step(range);
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    let mag = range.0.abs().max(range.1.abs());
    if !(1e-3..1e5).contains(&mag) {
        let digits = (mag.log10().floor() - (step.log10() + 1e-9).floor()).clamp(0.0, 6.0) as usize;
        format!("{v:.digits$e}")
    } else {
        // 1e-9: a step of 0.1 computed as 0.09999… still needs one decimal, not two.
        let decimals = (-step.log10() - 1e-9).ceil().clamp(0.0, 10.0) as usize;
        format!("{v:.decimals$}")
    }
}

#[cfg(feature = "plots")]
fn draw_panel<DB: DrawingBackend>(
    cell: &DrawingArea<DB, Shift>,
    panel: &Panel,
    series: &[PreparedSeries],
) -> Result<(), PlotError> {
    let area = cell.margin(6, 6, 6, 14);
    let area = if panel.title.is_empty() {
        area
    } else {
        area.titled(&panel.title, font(17.0)).map_err(draw_err)?
    };

    let points = || series.iter().flat_map(|s| s.segments.iter().flatten());
    let mut xr = axis_range(points().map(|p| p.0));
    let mut yr = axis_range(points().map(|p| p.1));
    if panel.equal_aspect {
        let (w, h) = area.dim_in_pixel();
        let pw = w.saturating_sub(Y_LABEL_AREA);
        let ph = h.saturating_sub(X_LABEL_AREA);
        (xr, yr) = equalize(xr, yr, pw, ph);
    }

    let mut chart = ChartBuilder::on(&area)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(draw_err)?;

    let x_fmt = move |v: &f64| fmt_tick(*v, xr);
    let y_fmt = move |v: &f64| fmt_tick(*v, yr);
    chart
        .configure_mesh()
        .x_labels(MAX_TICKS)
        .y_labels(MAX_TICKS)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style(font(13.0))
        .axis_desc_style(font(15.0))
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .max_light_lines(2)
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(draw_err)?;

    let mut any_label = false;
    // Everything drawn stays inside the frame: segments are clipped to the axis ranges
    // (values beyond the ±1e300 range clamp, e.g. of a diverging run, once crossed titles).
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let clipped: Vec<Vec<Vec<(f64, f64)>>> = series
        .iter()
        .map(|p| {
            p.segments
                .iter()
                .flat_map(|s| clip_polyline(s, xr, yr))
                .flat_map(|s| split_sharp_turns(&s, xr, yr, (pw, ph)))
                .collect()
        })
        .collect();
    for (i, (spec, segs)) in panel.series.iter().zip(&clipped).enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let style = ShapeStyle::from(&color).stroke_width(2);
        let mut labelled = spec.label.is_empty();
        for seg in segs {
            let anno = if seg.len() == 1 || spec.style == LineStyle::Markers {
                chart
                    .draw_series(seg.iter().map(|&p| Circle::new(p, 3, color.filled())))
                    .map_err(draw_err)?
            } else {
                match spec.style {
                    LineStyle::Solid => chart
                        .draw_series(LineSeries::new(seg.iter().copied(), style))
                        .map_err(draw_err)?,
                    LineStyle::Dashed => chart
                        .draw_series(DashedLineSeries::new(seg.iter().copied(), 9, 6, style))
                        .map_err(draw_err)?,
                    LineStyle::Markers => unreachable!("markers are drawn as circles above"),
                }
            };
            if !labelled {
                labelled = true;
                any_label = true;
                let anno = anno.label(spec.label.as_str());
                match spec.style {
                    LineStyle::Solid => {
                        anno.legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], style));
                    }
                    LineStyle::Dashed => {
                        anno.legend(move |(x, y)| {
                            DashedPathElement::new([(x, y), (x + 24, y)], 6, 4, style)
                        });
                    }
                    LineStyle::Markers => {
                        anno.legend(move |(x, y)| Circle::new((x + 12, y), 3, color.filled()));
                    }
                }
            }
        }
    }

    if any_label {
        let n_labels = panel.series.iter().filter(|s| !s.label.is_empty()).count();
        let (w, h) = chart.plotting_area().dim_in_pixel();
        let corner = legend_corner(&clipped, xr, yr, (w, h), n_labels, panel);
        chart
            .configure_series_labels()
            .position(corner)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(150, 150, 150))
            .label_font(font(13.0))
            .draw()
            .map_err(draw_err)?;
    }
    Ok(())
}

/// Splits a polyline at its sharp turns, judged on the pixel grid the backend rounds to: a
/// 2-px polyline is polygonized with mitred joins, and the miter of a near-reversal (noisy
/// torques, chattering signals) shoots far outside the frame. Pieces share the turning vertex;
/// points on the same pixel as their predecessor are dropped.
fn split_sharp_turns(
    pts: &[(f64, f64)],
    xr: (f64, f64),
    yr: (f64, f64),
    (w, h): (u32, u32),
) -> Vec<Vec<(f64, f64)>> {
    let px = |p: &(f64, f64)| {
        (
            ((p.0 - xr.0) / (xr.1 - xr.0) * f64::from(w)).round(),
            ((yr.1 - p.1) / (yr.1 - yr.0) * f64::from(h)).round(),
        )
    };
    let mut out = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let mut cur_px: Vec<(f64, f64)> = Vec::new();
    for p in pts {
        let q = px(p);
        if cur_px.last() == Some(&q) {
            continue;
        }
        if cur.len() >= 2 {
            let (a, b) = (cur_px[cur_px.len() - 2], cur_px[cur_px.len() - 1]);
            let (u, v) = ((b.0 - a.0, b.1 - a.1), (q.0 - b.0, q.1 - b.1));
            // A turn of more than 90°: start a new piece at the turning vertex.
            if u.0 * v.0 + u.1 * v.1 < 0.0 {
                let last = cur[cur.len() - 1];
                out.push(std::mem::take(&mut cur));
                cur = vec![last];
                cur_px = vec![b];
            }
        }
        cur.push(*p);
        cur_px.push(q);
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Liang–Barsky clipping of a polyline to the rectangle `xr` × `yr`: the visible pieces.
fn clip_polyline(pts: &[(f64, f64)], xr: (f64, f64), yr: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let inside = |p: &(f64, f64)| p.0 >= xr.0 && p.0 <= xr.1 && p.1 >= yr.0 && p.1 <= yr.1;
    if pts.len() == 1 {
        return if inside(&pts[0]) {
            vec![pts.to_vec()]
        } else {
            vec![]
        };
    }
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let mut visible = true;
        for (p, q) in [
            (-dx, a.0 - xr.0),
            (dx, xr.1 - a.0),
            (-dy, a.1 - yr.0),
            (dy, yr.1 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    visible = false;
                    break;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
        if !visible || t0 > t1 || !t0.is_finite() || !t1.is_finite() {
            if cur.len() > 1 {
                out.push(std::mem::take(&mut cur));
            }
            cur.clear();
            continue;
        }
        let pa = (a.0 + t0 * dx, a.1 + t0 * dy);
        let pb = (a.0 + t1 * dx, a.1 + t1 * dy);
        if cur.is_empty() || t0 > 0.0 {
            if cur.len() > 1 {
                out.push(std::mem::take(&mut cur));
            }
            cur = vec![pa];
        }
        cur.push(pb);
        if t1 < 1.0 {
            out.push(std::mem::take(&mut cur));
        }
    }
    if cur.len() > 1 {
        out.push(cur);
    }
    out
}

#[cfg(feature = "plots")]
/// The legend corner that covers the fewest drawn points (ties: upper right, upper left,
/// lower right, lower left). The legend box is estimated from its entries: about 18 px per
/// label and 8 px per character of the longest label.
fn legend_corner(
    segs: &[Vec<Vec<(f64, f64)>>],
    xr: (f64, f64),
    yr: (f64, f64),
    (w, h): (u32, u32),
    n_labels: usize,
    panel: &Panel,
) -> SeriesLabelPosition {
    let longest = panel
        .series
        .iter()
        .map(|s| s.label.chars().count())
        .max()
        .unwrap_or(0);
    let bw = ((longest * 8 + 50) as f64 / f64::from(w.max(1))).min(1.0);
    let bh = ((n_labels * 18 + 14) as f64 / f64::from(h.max(1))).min(1.0);
    let corners = [
        (SeriesLabelPosition::UpperRight, 1.0 - bw, 1.0 - bh),
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0 - bh),
        (SeriesLabelPosition::LowerRight, 1.0 - bw, 0.0),
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
    ];
    let mut best = (usize::MAX, 0);
    for (k, (_, x0, y0)) in corners.iter().enumerate() {
        let mut n = 0usize;
        for seg in segs.iter().flatten() {
            // Sample the polyline densely enough that a line crossing the box is counted.
            for win in seg.windows(2).chain(seg.len().eq(&1).then_some(&seg[..])) {
                let (a, b) = (win[0], *win.last().unwrap_or(&win[0]));
                for t in [0.0, 0.25, 0.5, 0.75] {
                    let u = ((a.0 + t * (b.0 - a.0)) - xr.0) / (xr.1 - xr.0);
                    let v = ((a.1 + t * (b.1 - a.1)) - yr.0) / (yr.1 - yr.0);
                    if u >= *x0 && u <= x0 + bw && v >= *y0 && v <= y0 + bh {
                        n += 1;
                    }
                }
            }
        }
        if n < best.0 {
            best = (n, k);
        }
    }
    corners[best.1].0.clone()
}

#[cfg(feature = "plots")]
#[cfg(test)]
mod tick_tests {
    use super::*;
    use plotters::coord::ranged1d::Ranged;

    /// Over many ranges (spans 1e-4 … 1e4, offsets), the labels plotters draws are distinct
    /// and each reads back within a tenth of the step of its value.
    #[test]
    fn tick_labels_are_distinct_and_faithful() {
        let mut n = 0;
        for e in -4..=4 {
            for m in [1.0, 1.3, 2.1, 3.3, 4.7, 6.9, 9.4] {
                for off in [-0.37, 0.0, 0.51, 3.0] {
                    let span = m * 10f64.powi(e);
                    let r = (off * span - 0.13 * span, off * span + 0.87 * span);
                    let kp = plotters::coord::types::RangedCoordf64::from(r.0..r.1)
                        .key_points(MAX_TICKS);
                    let labels: Vec<String> = kp.iter().map(|v| fmt_tick(*v, r)).collect();
                    let step = tick_step(r);
                    for (v, l) in kp.iter().zip(&labels) {
                        let back: f64 = l.parse().unwrap();
                        assert!((back - v).abs() <= 0.1 * step, "{r:?}: {v} → {l}");
                    }
                    let mut d = labels.clone();
                    d.dedup();
                    assert_eq!(d.len(), labels.len(), "{r:?}: {labels:?}");
                    n += 1;
                }
            }
        }
        assert_eq!(n, 9 * 7 * 4);
    }
}

#[cfg(feature = "plots")]
#[cfg(test)]
mod tests {
    use super::*;

    fn sine(n: usize) -> (Vec<f64>, Vec<f64>) {
        let x: Vec<f64> = (0..n).map(|i| i as f64 * 1e-4).collect();
        let y = x
            .iter()
            .map(|t| (2.0 * std::f64::consts::PI * 3.0 * t).sin() * 0.5)
            .collect();
        (x, y)
    }

    fn unique_path(name: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        std::env::temp_dir().join(format!(
            "flexarm-plot-{name}-{}-{nanos}.png",
            std::process::id()
        ))
    }

    fn panel<'a>(title: &str, series: Vec<Series<'a>>, equal_aspect: bool) -> Panel<'a> {
        Panel {
            title: title.into(),
            x_label: "t [s]".into(),
            y_label: "q [rad]".into(),
            series,
            equal_aspect,
        }
    }

    fn series<'a>(label: &str, x: &'a [f64], y: &'a [f64], style: LineStyle) -> Series<'a> {
        Series {
            label: label.into(),
            x,
            y,
            style,
        }
    }

    fn is_ink(buf: &[u8], w: u32, x: u32, y: u32) -> bool {
        let i = 3 * (y as usize * w as usize + x as usize);
        buf[i..i + 3].iter().any(|&c| c < 200)
    }

    fn count_ink(buf: &[u8], w: u32, xs: std::ops::Range<u32>, ys: std::ops::Range<u32>) -> usize {
        ys.flat_map(|y| xs.clone().map(move |x| (x, y)))
            .filter(|&(x, y)| is_ink(buf, w, x, y))
            .count()
    }

    /// Count of pixels in a region whose colour is the given palette entry.
    fn count_colour(
        buf: &[u8],
        w: u32,
        xs: std::ops::Range<u32>,
        ys: std::ops::Range<u32>,
        c: RGBColor,
    ) -> usize {
        ys.flat_map(|y| xs.clone().map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let i = 3 * (y as usize * w as usize + x as usize);
                buf[i] == c.0 && buf[i + 1] == c.1 && buf[i + 2] == c.2
            })
            .count()
    }

    #[test]
    fn renders_2x2_figure_to_png() {
        let (sx, sy) = sine(200_000);
        let desired: Vec<f64> = sy.iter().map(|v| v * 0.9).collect();
        let cx = [0.0, 1.0, 2.0, 3.0];
        let cy = [2.5; 4];
        let empty: [f64; 0] = [];
        let nx: Vec<f64> = (0..100).map(f64::from).collect();
        let ny: Vec<f64> = nx
            .iter()
            .map(|&v| {
                if (40.0..50.0).contains(&v) {
                    f64::NAN
                } else {
                    (v * 0.1).cos()
                }
            })
            .collect();
        let all_nan = [f64::NAN, f64::INFINITY];
        let fig = Figure {
            title: "Joint response".into(),
            panels: vec![
                panel(
                    "sine",
                    vec![
                        series("actual", &sx, &sy, LineStyle::Solid),
                        series("desired", &sx, &desired, LineStyle::Dashed),
                    ],
                    false,
                ),
                panel(
                    "constant",
                    vec![series("c", &cx, &cy, LineStyle::Solid)],
                    false,
                ),
                panel(
                    "empty",
                    vec![
                        series("", &empty, &empty, LineStyle::Solid),
                        series("bad", &all_nan, &all_nan, LineStyle::Solid),
                    ],
                    true,
                ),
                panel("nan", vec![series("", &nx, &ny, LineStyle::Solid)], false),
            ],
            columns: 2,
            panel_size: (500, 360),
        };

        let (buf, w, h) = render_rgb(&fig).expect("render");
        assert_eq!((w, h), (1000, 720 + TITLE_BAND));
        assert_eq!(buf.len(), (w * h * 3) as usize);
        // Title text in the band.
        assert!(
            count_ink(&buf, w, 0..w, 0..TITLE_BAND) > 100,
            "no title text"
        );
        // Every panel has something drawn (axes, ticks, labels).
        for r in 0..2 {
            for c in 0..2 {
                let xs = c * 500..(c + 1) * 500;
                let ys = TITLE_BAND + r * 360..TITLE_BAND + (r + 1) * 360;
                assert!(count_ink(&buf, w, xs, ys) > 500, "panel ({r},{c}) blank");
            }
        }
        // Series lines in their palette colours: sine panel has both colours,
        // constant panel has the first colour, NaN panel too.
        assert!(count_colour(&buf, w, 0..500, TITLE_BAND..TITLE_BAND + 360, PALETTE[0]) > 200);
        assert!(count_colour(&buf, w, 0..500, TITLE_BAND..TITLE_BAND + 360, PALETTE[1]) > 100);
        assert!(count_colour(&buf, w, 500..1000, TITLE_BAND..TITLE_BAND + 360, PALETTE[0]) > 100);
        assert!(count_colour(&buf, w, 500..1000, TITLE_BAND + 360..h, PALETTE[0]) > 100);

        let path = unique_path("2x2");
        write_png(&path, &fig).expect("write");
        let bytes = std::fs::read(&path).expect("read back");
        let _ = std::fs::remove_file(&path);
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&bytes[12..16], b"IHDR");
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        assert_eq!(be(&bytes[16..20]), w);
        assert_eq!(be(&bytes[20..24]), h);
        assert!(bytes.len() > 10_000, "suspiciously small PNG");
    }

    #[test]
    fn decimation_keeps_extremes_and_bounds_size() {
        let (x, mut y) = sine(200_000);
        y[123_457] = 7.0; // a single-sample spike
        y[99_999] = -3.0;
        let prep = prepare_series(&x, &y, MAX_DRAW_POINTS);
        let pts: Vec<(f64, f64)> = prep.segments.concat();
        assert!(pts.len() <= MAX_DRAW_POINTS + 2, "{} points", pts.len());
        let max = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        let min = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert_eq!(max, 7.0);
        assert_eq!(min, -3.0);
        assert_eq!(pts.first(), Some(&(x[0], y[0])));
        assert_eq!(pts.last(), Some(&(x[199_999], y[199_999])));
        assert!(pts.windows(2).all(|w| w[0].0 < w[1].0), "order not kept");
    }

    #[test]
    fn non_finite_values_split_segments() {
        let x = [0.0, 1.0, f64::NAN, 3.0, 4.0, 5.0, 6.0];
        let y = [0.0, 1.0, 2.0, f64::INFINITY, 4.0, 5.0, f64::NEG_INFINITY];
        let prep = prepare_series(&x, &y, MAX_DRAW_POINTS);
        assert_eq!(
            prep.segments,
            vec![vec![(0.0, 0.0), (1.0, 1.0)], vec![(4.0, 4.0), (5.0, 5.0)]]
        );
        let prep = prepare_series(&[f64::NAN], &[1.0], MAX_DRAW_POINTS);
        assert!(prep.segments.is_empty());
    }

    #[test]
    fn ranges_have_margin_and_minimum_width() {
        let (lo, hi) = axis_range([0.0, 10.0].into_iter());
        assert!((lo + 0.5).abs() < 1e-12 && (hi - 10.5).abs() < 1e-12);
        let (lo, hi) = axis_range([2.5, 2.5].into_iter());
        assert!(lo < 2.5 && hi > 2.5);
        let (lo, hi) = axis_range([0.0].into_iter());
        assert!(lo < 0.0 && hi > 0.0);
        assert_eq!(axis_range(std::iter::empty()), (0.0, 1.0));
        let (lo, hi) = axis_range([-1e308, 1e308].into_iter());
        assert!(lo.is_finite() && hi.is_finite() && (hi - lo).is_finite());
    }

    #[test]
    fn equal_aspect_gives_same_scale() {
        let (x, y) = equalize((0.0, 1.0), (0.0, 4.0), 400, 200);
        let sx = (x.1 - x.0) / 400.0;
        let sy = (y.1 - y.0) / 200.0;
        assert!((sx - sy).abs() < 1e-12);
        assert!(x.0 <= 0.0 && x.1 >= 1.0 && y.0 <= 0.0 && y.1 >= 4.0);
    }

    #[test]
    fn mismatched_lengths_name_the_series() {
        let x = [0.0, 1.0, 2.0];
        let y = [0.0, 1.0];
        let fig = Figure {
            title: String::new(),
            panels: vec![panel(
                "p",
                vec![series("tip x", &x, &y, LineStyle::Solid)],
                false,
            )],
            columns: 1,
            panel_size: (300, 200),
        };
        let err = render_rgb(&fig).unwrap_err();
        assert!(matches!(err, PlotError::LengthMismatch { .. }));
        assert!(err.to_string().contains("tip x"), "{err}");

        let path = unique_path("mismatch");
        let err = write_png(&path, &fig).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("tip x") && msg.contains(&*path.to_string_lossy()),
            "{msg}"
        );
        assert!(!path.exists());
    }

    #[test]
    fn io_error_names_the_path() {
        let x = [0.0, 1.0];
        let fig = Figure {
            title: "t".into(),
            panels: vec![panel(
                "p",
                vec![series("a", &x, &x, LineStyle::Solid)],
                false,
            )],
            columns: 1,
            panel_size: (300, 200),
        };
        let path = std::env::temp_dir()
            .join("flexarm-plot-no-such-dir-f7a3")
            .join("out.png");
        let err = write_png(&path, &fig).unwrap_err();
        assert!(matches!(err, PlotError::Write { .. }));
        assert!(err.to_string().contains("out.png"), "{err}");
        let path = std::env::temp_dir().join("flexarm-plot-wrong-ext.jpg");
        let err = write_png(&path, &fig).unwrap_err();
        assert!(err.to_string().contains(".jpg"), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn invalid_figures_are_errors() {
        let fig = Figure {
            title: "t".into(),
            panels: vec![],
            columns: 2,
            panel_size: (300, 200),
        };
        assert!(matches!(render_rgb(&fig), Err(PlotError::InvalidFigure(_))));
        let x = [1.0];
        let fig = Figure {
            title: "t".into(),
            panels: vec![panel(
                "p",
                vec![series("a", &x, &x, LineStyle::Solid)],
                false,
            )],
            columns: 0,
            panel_size: (10, 10),
        };
        assert!(matches!(render_rgb(&fig), Err(PlotError::InvalidFigure(_))));
        // columns = 0 is treated as 1 and a single point is drawn as a marker.
        let fig = Figure {
            panel_size: (300, 200),
            ..fig
        };
        let (_, w, h) = render_rgb(&fig).expect("render");
        assert_eq!((w, h), (300, 200 + TITLE_BAND));
    }

    #[test]
    fn tick_format_is_compact() {
        assert_eq!(fmt_tick(0.5, (0.0, 2.0)), "0.5");
        // A range like the puma560 j5 error panel's: plotters steps 0.005 there (7 points), so
        // three decimals (the span-based estimate gave 0.01 and printed "0.03").
        assert_eq!(fmt_tick(0.025, (-0.0095, 0.0262)), "0.025");
        assert_eq!(fmt_tick(2.7, (2.25, 2.75)), "2.7");
        assert_eq!(fmt_tick(35.0, (-5.0, 105.0)), "35");
        assert_eq!(fmt_tick(4.0, (0.0, 10.0)), "4");
        assert_eq!(fmt_tick(-1e-17, (-1.0, 1.0)), "0.0");
        assert_eq!(fmt_tick(250_000.0, (0.0, 1e6)), "2.5e5");
        assert_eq!(fmt_tick(2e-4, (0.0, 5e-4)), "2e-4");
    }

    /// Renders the example figure used for visual inspection; run with
    /// `FLEXARM_PLOT_EXAMPLE=path.png cargo test -- example`.
    #[test]
    fn example_figure() {
        let Some(path) = std::env::var_os("FLEXARM_PLOT_EXAMPLE") else {
            return;
        };
        use std::f64::consts::TAU;
        let t: Vec<f64> = (0..200_000).map(|i| f64::from(i) * 1e-4).collect();
        let qd: Vec<f64> = t.iter().map(|t| 0.5 * (TAU * 0.2 * t).sin()).collect();
        let q: Vec<f64> = t
            .iter()
            .map(|t| 0.5 * (TAU * 0.2 * (t - 0.3)).sin() + 0.02 * (TAU * 7.0 * t).sin())
            .collect();
        let tau: Vec<f64> = t
            .iter()
            .map(|t| 12.0 * (-t).exp() * (40.0 * t).cos())
            .collect();
        let th: Vec<f64> = (0..2000)
            .map(|i| i as f64 * std::f64::consts::TAU / 1999.0)
            .collect();
        let px: Vec<f64> = th.iter().map(|a| 0.8 * a.cos()).collect();
        let py: Vec<f64> = th.iter().map(|a| 0.3 * a.sin()).collect();
        let dx: Vec<f64> = th.iter().map(|a| 0.82 * a.cos()).collect();
        let dy: Vec<f64> = th.iter().map(|a| 0.28 * a.sin()).collect();
        let fig = Figure {
            title: "flexarm example: joint tracking".into(),
            panels: vec![
                Panel {
                    title: "Joint angle".into(),
                    x_label: "time [s]".into(),
                    y_label: "q [rad]".into(),
                    series: vec![
                        series("measured", &t, &q, LineStyle::Solid),
                        series("desired", &t, &qd, LineStyle::Dashed),
                    ],
                    equal_aspect: false,
                },
                Panel {
                    title: "Motor torque".into(),
                    x_label: "time [s]".into(),
                    y_label: "τ [N·m]".into(),
                    series: vec![series("", &t, &tau, LineStyle::Solid)],
                    equal_aspect: false,
                },
                Panel {
                    title: "Tip path".into(),
                    x_label: "x [m]".into(),
                    y_label: "y [m]".into(),
                    series: vec![
                        series("tip", &px, &py, LineStyle::Solid),
                        series("reference", &dx, &dy, LineStyle::Dashed),
                    ],
                    equal_aspect: true,
                },
            ],
            columns: 2,
            panel_size: (640, 420),
        };
        write_png(Path::new(&path), &fig).expect("example");
    }

    /// Lines are cut at the frame: a piece leaving the box ends on its edge, a piece wholly
    /// outside disappears, one crossing it is kept between its two edge points.
    #[test]
    fn polylines_are_clipped_to_the_frame() {
        let (xr, yr) = ((0.0, 10.0), (-1.0, 1.0));
        let out = clip_polyline(&[(0.0, 0.0), (5.0, 0.5), (6.0, 1e305), (7.0, 0.0)], xr, yr);
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(out[0][0], (0.0, 0.0));
        let exit = *out[0].last().unwrap();
        assert!(
            (exit.1 - 1.0).abs() < 1e-12 && exit.0 >= 5.0 && exit.0 < 5.0 + 1e-9,
            "{exit:?}"
        );
        let entry = out[1][0];
        // (The true entry is (7 − 1e-305, 1): f64 rounds it to the segment's end.)
        assert!(entry.0 >= 6.0, "{entry:?}");
        for p in out.iter().flatten() {
            assert!(
                p.0 >= xr.0 && p.0 <= xr.1 && p.1 >= yr.0 && p.1 <= yr.1,
                "{p:?}"
            );
        }
        assert!(clip_polyline(&[(20.0, 0.0), (30.0, 0.0)], xr, yr).is_empty());
        let through = clip_polyline(&[(-5.0, 0.0), (15.0, 0.0)], xr, yr);
        assert_eq!(through, vec![vec![(0.0, 0.0), (10.0, 0.0)]]);
    }

    /// A chattering signal (sign reversal at every sample, as a saturated torque) drawn 2 px
    /// wide leaves no ink above the frame: the mitred joins of reversals once shot spikes
    /// through the titles. Without a figure or panel title the top 6 rows are margin.
    #[test]
    fn chattering_lines_stay_inside_the_frame() {
        let x: Vec<f64> = (0..3000).map(|i| i as f64 * 1e-3).collect();
        let y: Vec<f64> = (0..3000)
            .map(|i| {
                if i % 2 == 0 {
                    20.0
                } else {
                    -20.0 + (i % 7) as f64
                }
            })
            .collect();
        let fig = Figure {
            title: String::new(),
            panels: vec![panel("", vec![series("", &x, &y, LineStyle::Solid)], false)],
            columns: 1,
            panel_size: (640, 420),
        };
        let (buf, w, _h) = render_rgb(&fig).unwrap();
        assert_eq!(count_ink(&buf, w, 0..w, 0..5), 0);
    }
}
