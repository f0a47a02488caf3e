//! `flexarm run … --animate`: an animated GIF of the arm (plotters' GIF backend), and an MP4
//! made from it when `ffmpeg` is on the PATH.
//!
//! Each frame draws the arm from its URDF kinematics in an orthographic view (`--view`):
//! links as segments between joint origins (to the tip frame for the last link), joints as
//! circles, the desired pose ghosted in grey, at each compliant joint a tick pointing where the
//! link would be at q = θ (the motor angle), and flexible links bent by their modal amplitudes
//! δ_k through the assumed mode shapes φ_k (thesis ch.4 eq.3, w(x, t) = Σ φ_k(x) δ_k(t)),
//! scaled by the stated exaggeration factor. Time and the spring deflections are printed in the
//! corner.

use crate::model::Model;
use crate::scenario::runner::RunResult;
use nalgebra::Vector3;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Orthographic view direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// Looking along −x (screen: y right, z up).
    X,
    /// Looking along +y (screen: x right, z up).
    Y,
    /// Looking down along −z (screen: x right, y up).
    Z,
    /// Isometric, from (1, 1, 1).
    Iso,
}

impl std::str::FromStr for View {
    type Err = crate::model::input::ParseChoiceError;
    /// `x`, `y`, `z` or `iso`.
    fn from_str(s: &str) -> Result<View, Self::Err> {
        match s {
            "x" => Ok(View::X),
            "y" => Ok(View::Y),
            "z" => Ok(View::Z),
            "iso" => Ok(View::Iso),
            _ => Err(crate::model::input::ParseChoiceError {
                what: "view",
                value: s.to_string(),
                expected: "x, y, z or iso",
            }),
        }
    }
}

impl View {
    /// Screen coordinates (m) of a base-frame point.
    pub fn project(&self, p: &Vector3<f64>) -> (f64, f64) {
        match self {
            View::X => (p.y, p.z),
            View::Y => (p.x, p.z),
            View::Z => (p.x, p.y),
            View::Iso => {
                let s2 = std::f64::consts::SQRT_2;
                let s6 = 6f64.sqrt();
                ((p.y - p.x) / s2, (2.0 * p.z - p.x - p.y) / s6)
            }
        }
    }
}

/// Animation options.
#[derive(Debug, Clone, Copy)]
pub struct AnimateOptions {
    /// Frames per second of the GIF (1–50).
    pub fps: f64,
    /// View direction.
    pub view: View,
    /// Exaggeration of the flexible links' bending (≥ 0; 1 = true scale).
    pub exaggeration: f64,
    /// Frame edge, pixels.
    pub size_px: u32,
    /// Most frames written; longer runs play faster (the speed-up is printed in the frame).
    pub max_frames: usize,
}

impl Default for AnimateOptions {
    fn default() -> Self {
        AnimateOptions {
            fps: 20.0,
            view: View::Z,
            exaggeration: 1.0,
            size_px: 400,
            max_frames: 400,
        }
    }
}

/// Error of the animation.
#[derive(Debug, thiserror::Error)]
pub enum AnimateError {
    /// Bad options.
    #[error("--animate: {0}")]
    Options(String),
    /// Drawing or writing failed.
    #[error("{file}: {message}")]
    Write {
        /// The file.
        file: String,
        /// What failed.
        message: String,
    },
}

/// The drawn geometry of one instant: polylines of each link and joint points, base frame, m.
struct Pose {
    links: Vec<Vec<Vector3<f64>>>,
    joints: Vec<Vector3<f64>>,
    ticks: Vec<(Vector3<f64>, Vector3<f64>)>,
}

/// Segments of body `i`: from its joint origin to each child joint, else to the frames fixed to
/// it (the tip), in body coordinates.
fn link_ends(model: &Model, i: usize) -> Vec<Vector3<f64>> {
    let mut ends: Vec<Vector3<f64>> = model
        .children(Some(i))
        .map(|c| model.joints[c].origin.translation.vector)
        .collect();
    if ends.is_empty() {
        ends = model
            .frames
            .iter()
            .filter(|f| f.body == Some(i))
            .map(|f| f.offset.translation.vector)
            .filter(|p| p.norm() > 1e-9)
            .collect();
    }
    if ends.is_empty()
        && let Some(f) = model.flexible_link(i)
    {
        ends.push(Vector3::x() * f.length);
    }
    ends
}

struct Drawer<'a> {
    model: &'a Model,
    shapes: Vec<Vec<crate::dynamics::flexible::ModeShape>>,
    /// Column of each link's first modal amplitude in the series.
    modal_col: Vec<usize>,
}

impl Drawer<'_> {
    /// Geometry at link angles q, motor angles θ (per joint; NaN or equal for rigid), modal
    /// amplitudes δ (series order) scaled by `exag`.
    fn pose(&self, q: &[f64], theta: Option<&[f64]>, modal: &[f64], exag: f64) -> Pose {
        let m = self.model;
        let n = m.n_links();
        // Flexible links: each child sits at the bent tip, turned by the tip slope (the
        // planar assumed-modes kinematics).
        let mut poses: Vec<nalgebra::Isometry3<f64>> = Vec::with_capacity(n);
        let mut links = Vec::with_capacity(n);
        let mut joints = Vec::with_capacity(n);
        let mut ticks = Vec::new();
        let mut bend: Vec<Option<(f64, f64)>> = vec![None; n];
        for (i, j) in m.joints.iter().enumerate() {
            let parent = j
                .parent
                .map_or(nalgebra::Isometry3::identity(), |p| poses[p]);
            let mut origin = j.origin;
            if let Some(p) = j.parent
                && let Some((w, s)) = bend[p]
            {
                // Shift by the exaggerated tip deflection along the parent's beam normal and
                // turn by the tip slope about the parent's joint axis.
                let ax = m.joints[p].axis.into_inner();
                let nrm = ax.cross(&Vector3::x());
                origin = nalgebra::Isometry3::from_parts(
                    nalgebra::Translation3::from(origin.translation.vector + nrm * w),
                    nalgebra::UnitQuaternion::from_axis_angle(&m.joints[p].axis, s)
                        * origin.rotation,
                );
            }
            let pose = parent * origin * crate::model::joint_motion(j, q[i]);
            poses.push(pose);
            joints.push(pose.translation.vector);
            let ends = link_ends(m, i);
            let mut line = Vec::new();
            if let Some(f) = m.flexible_link(i).filter(|_| !self.shapes[i].is_empty()) {
                let ax = j.axis.into_inner();
                let nrm = ax.cross(&Vector3::x());
                let c0 = self.modal_col[i];
                let amp = |x: f64| -> (f64, f64) {
                    let mut w = 0.0;
                    let mut s = 0.0;
                    for (k, sh) in self.shapes[i].iter().enumerate() {
                        let (p, dp, _) = sh.eval(x);
                        let d = modal.get(c0 + k).copied().unwrap_or(0.0);
                        w += p * d;
                        s += dp * d;
                    }
                    (w * exag, s * exag)
                };
                let k = 24;
                for s in 0..=k {
                    let x = f.length * s as f64 / k as f64;
                    let (w, _) = amp(x);
                    line.push(pose * nalgebra::Point3::from(Vector3::x() * x + nrm * w));
                }
                bend[i] = Some(amp(f.length));
                links.push(line.iter().map(|p| p.coords).collect());
            } else {
                for e in &ends {
                    links.push(vec![
                        pose.translation.vector,
                        (pose * nalgebra::Point3::from(*e)).coords,
                    ]);
                }
                if ends.is_empty() {
                    links.push(vec![pose.translation.vector]);
                }
            }
            if let (Some(th), true) = (theta, j.is_compliant()) {
                let dir = ends.first().copied().unwrap_or(Vector3::x());
                let rot = parent * origin * crate::model::joint_motion(j, th[i]);
                let tip = (rot * nalgebra::Point3::from(dir)).coords - rot.translation.vector;
                ticks.push((rot.translation.vector, tip));
            }
        }
        Pose {
            links,
            joints,
            ticks,
        }
    }
}

/// Writes `arm.gif` (and `arm.mp4` when ffmpeg is found) into `dir`; returns the files.
pub fn write(
    dir: &Path,
    model: &Model,
    res: &RunResult,
    opts: &AnimateOptions,
) -> Result<Vec<PathBuf>, AnimateError> {
    if !(opts.fps.is_finite() && (1.0..=50.0).contains(&opts.fps)) {
        return Err(AnimateError::Options(format!(
            "--fps {} must lie in 1–50 frames per second",
            opts.fps
        )));
    }
    if !(opts.exaggeration.is_finite() && opts.exaggeration >= 0.0) {
        return Err(AnimateError::Options(format!(
            "--exaggerate {} must be a finite factor ≥ 0",
            opts.exaggeration
        )));
    }
    let s = &res.series;
    let rows = s.t.len();
    let path = dir.join("arm.gif");
    let file = path.display().to_string();
    let werr = |m: String| AnimateError::Write {
        file: file.clone(),
        message: m,
    };
    if rows == 0 {
        return Err(werr("the run recorded no samples".into()));
    }
    crate::output::plot::ensure_font().map_err(|e| werr(e.to_string()))?;
    let n = model.n_links();
    let t_end = *s.t.last().unwrap_or(&0.0);
    // (the recorded end time is a sum of steps: allow for its rounding)
    let wanted = ((t_end * opts.fps + 1e-6).floor() as usize + 1).max(1);
    let frames = wanted.min(opts.max_frames);
    let speed = wanted as f64 / frames as f64;
    let mut shapes = Vec::with_capacity(n);
    let mut modal_col = Vec::with_capacity(n);
    let mut col = 0;
    for i in 0..n {
        let sh = crate::dynamics::flexible::mode_shapes(model, i).unwrap_or_default();
        modal_col.push(col);
        col += model.flexible_link(i).map_or(0, |f| f.modes);
        shapes.push(sh);
    }
    let drawer = Drawer {
        model,
        shapes,
        modal_col,
    };
    // Sample rows for the frames (nearest recorded instant).
    let frame_rows: Vec<usize> = (0..frames)
        .map(|k| {
            let t = k as f64 * speed / opts.fps;
            s.t.partition_point(|&x| x < t).min(rows - 1)
        })
        .collect();
    let has_des = (0..n).all(|j| s.q_des[j].iter().all(|v| v.is_finite()));
    let row_q = |r: usize, src: &[Vec<f64>]| -> Vec<f64> { (0..n).map(|j| src[j][r]).collect() };
    let row_modal = |r: usize| -> Vec<f64> { s.modal.iter().map(|c| c[r]).collect() };
    let mut geo = Vec::with_capacity(frames);
    for &r in &frame_rows {
        let q = row_q(r, &s.q_link);
        let th = row_q(r, &s.q_motor);
        let live = drawer.pose(&q, Some(&th), &row_modal(r), opts.exaggeration);
        let ghost = has_des.then(|| drawer.pose(&row_q(r, &s.q_des), None, &[], 0.0));
        geo.push((r, live, ghost));
    }
    // Bounds over every frame, equal aspect.
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    let mut grow = |p: &Vector3<f64>| {
        let (x, y) = opts.view.project(p);
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    };
    grow(&Vector3::zeros());
    for (_, live, ghost) in &geo {
        for p in live.links.iter().flatten().chain(&live.joints) {
            grow(p);
        }
        if let Some(g) = ghost {
            for p in g.links.iter().flatten() {
                grow(p);
            }
        }
    }
    let span = (x1 - x0).max(y1 - y0).max(1e-3) * 1.15;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let px = opts.size_px as f64;
    let to_px = |p: &Vector3<f64>| -> (i32, i32) {
        let (x, y) = opts.view.project(p);
        (
            ((x - cx) / span * px + px / 2.0).round() as i32,
            (px / 2.0 - (y - cy) / span * px).round() as i32,
        )
    };
    let tick_len = 0.12 * span;
    let delay_ms = (1000.0 / opts.fps).round() as u32;
    {
        let root = BitMapBackend::gif(&path, (opts.size_px, opts.size_px), delay_ms)
            .map_err(|e| werr(e.to_string()))?
            .into_drawing_area();
        let font = |sz: f64| {
            (crate::output::plot::FONT_FAMILY, sz)
                .into_font()
                .color(&BLACK)
        };
        let ghost_col = RGBColor(190, 190, 190);
        let link_col = RGBColor(30, 80, 160);
        let flex = model.has_flexible_links();
        for (r, live, ghost) in &geo {
            root.fill(&WHITE).map_err(|e| werr(e.to_string()))?;
            let dr = |e: plotters::drawing::DrawingAreaErrorKind<_>| werr(e.to_string());
            if let Some(g) = ghost {
                for l in &g.links {
                    let pts: Vec<_> = l.iter().map(to_px).collect();
                    root.draw(&PathElement::new(pts, ghost_col.stroke_width(5)))
                        .map_err(dr)?;
                }
            }
            for l in &live.links {
                let pts: Vec<_> = l.iter().map(to_px).collect();
                root.draw(&PathElement::new(pts, link_col.stroke_width(3)))
                    .map_err(dr)?;
            }
            for (o, d) in &live.ticks {
                let dn = d.norm().max(1e-12);
                let e = o + d / dn * tick_len;
                root.draw(&PathElement::new(
                    vec![to_px(o), to_px(&e)],
                    RED.stroke_width(2),
                ))
                .map_err(dr)?;
            }
            for p in &live.joints {
                root.draw(&Circle::new(to_px(p), 5, BLACK.stroke_width(2)))
                    .map_err(dr)?;
            }
            let mut lines = vec![format!("t = {:.3} s", s.t[*r])];
            if speed > 1.0 + 1e-9 {
                lines[0].push_str(&format!("  (×{speed:.2} speed)"));
            }
            for (j, jt) in model.joints.iter().enumerate().take(4) {
                if jt.is_compliant() {
                    lines.push(format!(
                        "θ−q {}: {:+.3} mrad",
                        jt.name,
                        1e3 * (s.q_motor[j][*r] - s.q_link[j][*r])
                    ));
                }
            }
            if flex {
                lines.push(format!("bending ×{} (exaggerated)", opts.exaggeration));
            }
            lines.push(format!(
                "view {:?}; grey: desired; red: motor angle",
                opts.view
            ));
            for (k, l) in lines.iter().enumerate() {
                root.draw(&Text::new(l.clone(), (6, 4 + 15 * k as i32), font(13.0)))
                    .map_err(dr)?;
            }
            root.present().map_err(|e| werr(e.to_string()))?;
        }
    }
    let mut files = vec![path.clone()];
    if let Some(mp4) = mp4_from_gif(&path, dir) {
        files.push(mp4);
    }
    Ok(files)
}

/// `arm.mp4` next to the GIF through ffmpeg, when ffmpeg runs; `None` otherwise.
fn mp4_from_gif(gif: &Path, dir: &Path) -> Option<PathBuf> {
    let out = dir.join("arm.mp4");
    let status = std::process::Command::new("ffmpeg")
        .args(["-y", "-loglevel", "error", "-i"])
        .arg(gif)
        .args([
            "-movflags",
            "faststart",
            "-pix_fmt",
            "yuv420p",
            "-vf",
            "scale=trunc(iw/2)*2:trunc(ih/2)*2",
        ])
        .arg(&out)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .ok()?;
    status.success().then_some(out)
}
