//! Pictures and tables of plans and runs: SVG plots (plotters) and CSV.

use planner::obstacle::ObstacleModel;
use planner::plan::Trajectory;
use plotters::prelude::*;
use sim::closed_loop::Step;
use sim::slot::SolveRecord;
use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// File system error.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Plotting backend error.
    #[error("cannot draw {path}: {message}")]
    Plot {
        /// The file.
        path: String,
        /// The cause.
        message: String,
    },
}

fn plot_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Plot {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Creates a file, naming it in the error.
pub fn create_file(path: &Path) -> Result<std::io::BufWriter<std::fs::File>, ReportError> {
    std::fs::File::create(path)
        .map(std::io::BufWriter::new)
        .map_err(|source| ReportError::Io {
            path: path.display().to_string(),
            source,
        })
}

/// A CSV writer on a new file (the `csv` crate: fields quoted only when they hold a comma, a
/// quote or a line break; `\n` line ends), naming the file in errors.
pub fn csv_file(path: &Path) -> Result<csv::Writer<std::fs::File>, ReportError> {
    let file = std::fs::File::create(path).map_err(|source| ReportError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok(csv::Writer::from_writer(file))
}

/// A [`ReportError::Io`] for a CSV error on `path` (writing fails only on IO).
pub fn csv_error(path: &Path, e: csv::Error) -> ReportError {
    ReportError::Io {
        path: path.display().to_string(),
        source: e.into(),
    }
}

/// Writes the fields of one CSV record: numbers with `decimals` digits after the point.
fn write_numbers<W: Write>(
    w: &mut csv::Writer<W>,
    values: impl IntoIterator<Item = f64>,
    decimals: usize,
) -> csv::Result<()> {
    let mut field = String::new();
    for v in values {
        field.clear();
        // Writing into a String cannot fail.
        let _ = write!(field, "{v:.decimals$}");
        w.write_field(&field)?;
    }
    Ok(())
}

/// Writes `trajectory.csv`-style samples of a single plan: time, position, command, velocity and
/// the distance to every obstacle's prediction minus its radius.
pub fn write_plan_csv(
    path: &Path,
    traj: &Trajectory,
    obstacles: &[ObstacleModel],
) -> Result<(), ReportError> {
    let mut w = csv_file(path)?;
    let mut header: Vec<String> = ["t", "x", "y", "z", "ux", "uy", "uz", "vx", "vy", "vz"]
        .map(String::from)
        .to_vec();
    for k in 0..obstacles.len() {
        header.extend([
            format!("obs{k}_x"),
            format!("obs{k}_y"),
            format!("obs{k}_z"),
            format!("clearance{k}"),
        ]);
    }
    let rows = |w: &mut csv::Writer<std::fs::File>| -> csv::Result<()> {
        w.write_record(&header)?;
        for t in traj.dense_times(10) {
            let (x, u, v) = (traj.position(t), traj.control(t), traj.velocity(t));
            write_numbers(w, std::iter::once(t).chain(x).chain(u).chain(v), 6)?;
            for o in obstacles {
                let p = o.position_at_f64(t);
                let d = planner::vec3::dist(x, p);
                write_numbers(w, p.into_iter().chain([d - o.radius]), 6)?;
            }
            w.write_record(None::<&[u8]>)?;
        }
        w.flush()?;
        Ok(())
    };
    rows(&mut w).map_err(|e| csv_error(path, e))
}

/// Writes the `trajectory.csv` of a closed-loop run, one line per control step: time (4
/// decimals), true position, the plan's and the sent command, the true obstacle positions, the
/// clearance (5 decimals) and whether the safety filter sent a dash (`safety`, 0 or 1).
pub fn write_steps_csv(path: &Path, steps: &[Step]) -> Result<(), ReportError> {
    let mut w = csv_file(path)?;
    let n = steps.first().map_or(0, |s| s.obstacles.len());
    let mut header: Vec<String> = [
        "t", "x", "y", "z", "u_opt_x", "u_opt_y", "u_opt_z", "u_cmd_x", "u_cmd_y", "u_cmd_z",
    ]
    .map(String::from)
    .to_vec();
    for k in 0..n {
        header.extend([
            format!("obs{k}_x"),
            format!("obs{k}_y"),
            format!("obs{k}_z"),
        ]);
    }
    header.push("clearance".into());
    header.push("safety".into());
    let rows = |w: &mut csv::Writer<std::fs::File>| -> csv::Result<()> {
        w.write_record(&header)?;
        for s in steps {
            write_numbers(w, [s.t], 4)?;
            let numbers = s.position.iter().chain(&s.u_opt).chain(&s.u_cmd);
            let obstacles = s.obstacles.iter().flatten();
            write_numbers(w, numbers.chain(obstacles).copied().chain([s.clearance]), 5)?;
            w.write_field(if s.dashed { "1" } else { "0" })?;
            w.write_record(None::<&[u8]>)?;
        }
        w.flush()?;
        Ok(())
    };
    rows(&mut w).map_err(|e| csv_error(path, e))
}

/// Writes the `solves.csv` of a closed-loop run, one line per optimizer slot: when it started and
/// when its result became available (s, 4 decimals), the plain NLP's status, whether a plan came
/// out, whether the plain NLP failed and was proved infeasible, the elastic plan's radius
/// reduction and the escape plan's planned clearance (m, 6 decimals; empty when the plan is not
/// one), the certificate, refinements, warm start, cold retry, iterations, solve time (ms, 3
/// decimals), whether the result was dropped and whether the plain NLP gave its soft margins up.
pub fn write_solves_csv(path: &Path, solves: &[SolveRecord]) -> Result<(), ReportError> {
    let mut w = csv_file(path)?;
    let optional = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
    let rows = |w: &mut csv::Writer<std::fs::File>| -> csv::Result<()> {
        w.write_record([
            "started_at",
            "available_at",
            "status",
            "converged",
            "regular_failed",
            "infeasible",
            "elastic_reduction_m",
            "escape_clearance_m",
            "certified",
            "refinements",
            "warm",
            "retried_cold",
            "iterations",
            "solve_time_ms",
            "dropped",
            "soft_margins_given_up",
        ])?;
        for s in solves {
            w.write_record([
                format!("{:.4}", s.started_at),
                format!("{:.4}", s.available_at),
                s.status.clone(),
                s.converged.to_string(),
                s.regular_failed.to_string(),
                s.infeasible.to_string(),
                optional(s.elastic),
                optional(s.escape),
                s.certified.to_string(),
                s.refinements.to_string(),
                s.warm.to_string(),
                s.retried_cold.to_string(),
                s.iterations.to_string(),
                format!("{:.3}", s.solve_time_ms),
                s.dropped.to_string(),
                s.soft_margins_given_up.to_string(),
            ])?;
        }
        w.flush()?;
        Ok(())
    };
    rows(&mut w).map_err(|e| csv_error(path, e))
}

/// What to draw in a top view.
#[derive(Debug, Clone, Default)]
pub struct TopView<'a> {
    /// Title.
    pub title: String,
    /// Planned trajectories (dense polynomial) with their nodes.
    pub plans: Vec<&'a Trajectory>,
    /// A flown path (x, y) to draw on top.
    pub flown: Vec<(f64, f64)>,
    /// Obstacle disks: centre (x, y) and radius; drawn at the given positions.
    pub disks: Vec<((f64, f64), f64)>,
    /// Obstacle tracks (x, y), drawn dashed-thin.
    pub tracks: Vec<Vec<(f64, f64)>>,
    /// Plot limits (x_min, x_max, y_min, y_max).
    pub limits: (f64, f64, f64, f64),
    /// Start and goal markers.
    pub markers: Vec<(f64, f64)>,
}

/// Draws a top view (x–y) as SVG: obstacle disks, planned polynomials, their nodes, the flown path.
pub fn draw_top_view(path: &Path, view: &TopView<'_>) -> Result<(), ReportError> {
    let root = SVGBackend::new(path, (720, 720)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let (x0, x1, y0, y1) = view.limits;
    let mut chart = ChartBuilder::on(&root)
        .caption(&view.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()
        .map_err(|e| plot_err(path, e))?;
    for track in &view.tracks {
        chart
            .draw_series(LineSeries::new(
                track.iter().copied(),
                RGBColor(200, 120, 120).stroke_width(1),
            ))
            .map_err(|e| plot_err(path, e))?;
    }
    for &((cx, cy), r) in &view.disks {
        let n = 72;
        let pts: Vec<(f64, f64)> = (0..=n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                (cx + r * a.cos(), cy + r * a.sin())
            })
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                pts.clone(),
                RGBAColor(220, 50, 50, 0.25),
            )))
            .map_err(|e| plot_err(path, e))?;
        chart
            .draw_series(LineSeries::new(pts, RED.stroke_width(2)))
            .map_err(|e| plot_err(path, e))?;
    }
    for (k, traj) in view.plans.iter().enumerate() {
        let shade = if view.plans.len() > 1 {
            0.25 + 0.75 * k as f64 / (view.plans.len() - 1) as f64
        } else {
            1.0
        };
        let color = RGBAColor(30, 90, 200, shade);
        let dense: Vec<(f64, f64)> = traj
            .dense_times(10)
            .iter()
            .map(|&t| traj.position(t))
            .map(|p| (p[0], p[1]))
            .collect();
        chart
            .draw_series(LineSeries::new(dense, color.stroke_width(2)))
            .map_err(|e| plot_err(path, e))?;
        let nodes: Vec<(f64, f64)> = traj
            .phases
            .iter()
            .flat_map(|p| p.x.iter().map(|x| (x[0], x[1])))
            .collect();
        chart
            .draw_series(
                nodes
                    .into_iter()
                    .map(|(x, y)| Circle::new((x, y), 3, color.filled())),
            )
            .map_err(|e| plot_err(path, e))?;
    }
    if !view.flown.is_empty() {
        chart
            .draw_series(LineSeries::new(
                view.flown.iter().copied(),
                BLACK.stroke_width(2),
            ))
            .map_err(|e| plot_err(path, e))?;
    }
    chart
        .draw_series(
            view.markers
                .iter()
                .map(|&(x, y)| Cross::new((x, y), 7, GREEN.stroke_width(3))),
        )
        .map_err(|e| plot_err(path, e))?;
    root.present().map_err(|e| plot_err(path, e))
}

/// A line plot of one or more series against a common x axis.
pub fn draw_lines(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[(&str, Vec<(f64, f64)>)],
    hline: Option<f64>,
) -> Result<(), ReportError> {
    let root = SVGBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let pts = series.iter().flat_map(|(_, s)| s.iter());
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in pts {
        if x.is_finite() && y.is_finite() {
            xmin = xmin.min(x);
            xmax = xmax.max(x);
            ymin = ymin.min(y);
            ymax = ymax.max(y);
        }
    }
    if let Some(h) = hline {
        ymin = ymin.min(h);
        ymax = ymax.max(h);
    }
    if !xmin.is_finite() {
        (xmin, xmax, ymin, ymax) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = ((ymax - ymin) * 0.05).max(1e-6);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(xmin..xmax.max(xmin + 1e-9), (ymin - pad)..(ymax + pad))
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
        .map_err(|e| plot_err(path, e))?;
    let palette = [
        RGBColor(30, 90, 200),
        RGBColor(220, 60, 40),
        RGBColor(40, 160, 60),
        RGBColor(150, 60, 180),
    ];
    for (k, (name, s)) in series.iter().enumerate() {
        let c = palette[k % palette.len()];
        chart
            .draw_series(LineSeries::new(s.iter().copied(), c.stroke_width(2)))
            .map_err(|e| plot_err(path, e))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
    }
    if let Some(h) = hline {
        chart
            .draw_series(LineSeries::new(
                vec![(xmin, h), (xmax, h)],
                BLACK.stroke_width(1),
            ))
            .map_err(|e| plot_err(path, e))?;
    }
    if series.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_err(path, e))?;
    }
    root.present().map_err(|e| plot_err(path, e))
}

/// A histogram of values (e.g. solve times) with `bins` bins.
pub fn draw_histogram(
    path: &Path,
    title: &str,
    x_desc: &str,
    values: &[f64],
    bins: usize,
) -> Result<(), ReportError> {
    let root = SVGBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let (lo, hi) = finite
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (lo, hi) = if lo.is_finite() {
        (lo.min(0.0), hi.max(lo + 1e-9))
    } else {
        (0.0, 1.0)
    };
    let bins = bins.max(1);
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0u32; bins];
    for v in &finite {
        let b = (((v - lo) / width) as usize).min(bins - 1);
        counts[b] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(lo..hi, 0u32..(top + top / 10 + 1))
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("count")
        .draw()
        .map_err(|e| plot_err(path, e))?;
    chart
        .draw_series(counts.iter().enumerate().map(|(i, &c)| {
            let x0 = lo + i as f64 * width;
            Rectangle::new(
                [(x0, 0), (x0 + width, c)],
                RGBColor(30, 90, 200).mix(0.7).filled(),
            )
        }))
        .map_err(|e| plot_err(path, e))?;
    root.present().map_err(|e| plot_err(path, e))
}
