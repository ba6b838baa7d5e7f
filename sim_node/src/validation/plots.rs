//! The report's figures, PNG through plotters' bitmap backend. Text uses a TrueType font
//! read at run time (`$SPACEGRAINS_FONT`, else DejaVu Sans in the usual places); without
//! one the figures are skipped and the report says so.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::measure::Series;
use super::runner::{engine_name, CaseResult};
use crate::study::StudyError;
use granular::diagnostics::{clustering_criterion_f, FalconFrontierFit, PistonCell};

/// A figure written for the report.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// File name inside the report folder.
    pub file: String,
    /// Caption.
    pub caption: String,
}

const FONT_CANDIDATES: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
];

/// Registers a font for the figures once; the path used, or `None` if none was found.
pub fn register_font() -> Option<PathBuf> {
    static FONT: std::sync::OnceLock<Option<PathBuf>> = std::sync::OnceLock::new();
    FONT.get_or_init(|| {
        let mut paths: Vec<PathBuf> =
            std::env::var_os("SPACEGRAINS_FONT").map(PathBuf::from).into_iter().collect();
        paths.extend(FONT_CANDIDATES.iter().map(PathBuf::from));
        for p in paths {
            if let Ok(bytes) = std::fs::read(&p) {
                // The font table of plotters keeps &'static data: the bytes live as long as
                // the process, loaded once.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Some(p);
                }
            }
        }
        None
    })
    .clone()
}

/// Draws the legend of `chart` at `position` in the style of every figure of the report.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    name: &str,
) -> Result<(), StudyError> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(|e| err(name, e))
}

fn err(name: &str, e: impl std::fmt::Debug) -> StudyError {
    StudyError::Plot { name: name.to_string(), message: format!("{e:?}") }
}

/// The series `name` of the target's results made by the event engine (`event`) or not.
fn series<'a>(results: &'a [CaseResult], target: u32, name: &str, event: bool) -> Vec<&'a Series> {
    results
        .iter()
        .filter(|r| r.target == target)
        .filter(|r| (engine_name(r) == "event") == event)
        .filter_map(|r| r.measurement.as_ref())
        .flat_map(|m| m.series.iter().filter(|s| s.name == name))
        .collect()
}

fn regime_colour(tag: &str) -> RGBColor {
    match tag {
        "I" => RGBColor(30, 90, 200),
        "II" => RGBColor(40, 160, 60),
        "III" => RGBColor(230, 140, 0),
        _ => RGBColor(200, 30, 30),
    }
}

/// Markers: filled for the soft-sphere DEM, open rings for the event-driven engine.
const ENGINES: [(bool, &str); 2] = [(false, "DEM"), (true, "event engine")];

fn marker(c: RGBColor, event: bool) -> ShapeStyle {
    if event {
        c.stroke_width(2)
    } else {
        c.filled()
    }
}

/// Draws every figure into `dir`.
pub fn draw_all(dir: &Path, results: &[CaseResult]) -> Result<Vec<Figure>, StudyError> {
    Ok(vec![
        regime_map(dir, results)?,
        threshold_law(dir, results)?,
        cluster_position(dir, results)?,
        maxwell(dir, results)?,
        haff(dir, results)?,
    ])
}

fn regime_map(dir: &Path, results: &[CaseResult]) -> Result<Figure, StudyError> {
    let name = "regime_map.png";
    let path = dir.join(name);
    let root = BitMapBackend::new(&path, (900, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(name, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Falcon cube (A = 2.5 mm, f = 30 Hz): regimes and the thesis's frontiers",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..0.27, 0.10..0.42)
        .map_err(|e| err(name, e))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("packing fraction η (L³)")
        .y_desc("grain radius R (mm)")
        .draw()
        .map_err(|e| err(name, e))?;
    let fit = FalconFrontierFit::A2P5_F30;
    // The three frontiers meet at the triple point where η_c(R) = η*: each is drawn on its
    // own side of it only (PRE11 Fig 5).
    let eta_star = 0.1266;
    let r_triple_mm = (fit.r_clust_m + fit.delta_clust_m - fit.delta_clust_m / eta_star) * 1e3;
    let radii: Vec<f64> = (0..=400).map(|i| 0.10 + 0.32 * i as f64 / 400.0).collect();
    let gas_cluster: Vec<(f64, f64)> = radii
        .iter()
        .filter(|&&r| r <= r_triple_mm)
        .filter_map(|&r| fit.eta_gas_cluster(r * 1e-3).map(|e| (e, r)))
        .collect();
    chart
        .draw_series(LineSeries::new(gas_cluster, BLACK.stroke_width(2)))
        .map_err(|e| err(name, e))?
        .label("gas → cluster, JPCS11 eq 5")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    let v_cube = 1e-6_f64; // (10 mm)³
    let cluster_agg: Vec<(f64, f64)> = radii
        .iter()
        .filter(|&&r| r <= r_triple_mm)
        .map(|&r| {
            let rm = r * 1e-3;
            (fit.n_bouncing_aggregate(rm) * 4.0 / 3.0 * std::f64::consts::PI * rm.powi(3) / v_cube, r)
        })
        .filter(|(e, _)| *e <= 0.2)
        .collect();
    let grey = RGBColor(110, 110, 110);
    chart
        .draw_series(LineSeries::new(cluster_agg, grey.stroke_width(2)))
        .map_err(|e| err(name, e))?
        .label("cluster → aggregate, JPCS11 eq 7")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(2)));
    let purple = RGBColor(140, 60, 160);
    chart
        .draw_series(LineSeries::new(vec![(eta_star, r_triple_mm), (eta_star, 0.42)], purple.stroke_width(2)))
        .map_err(|e| err(name, e))?
        .label("gas → aggregate η* = 0.127, PRE11 eq 7")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], purple.stroke_width(2)));
    for (tag, label) in [
        ("I", "measured I gas"),
        ("II", "measured II partial"),
        ("III", "measured III cluster"),
        ("IV", "measured IV aggregate"),
    ] {
        for (event, engine) in ENGINES {
            let pts: Vec<(f64, f64)> = series(results, 4, "regime_points", event)
                .into_iter()
                .chain(series(results, 7, "regime_points", event))
                .chain(series(results, 6, "regime_points", event))
                .flat_map(|s| {
                    s.x.iter()
                        .zip(&s.y)
                        .zip(&s.tags)
                        .map(|((x, y), t)| (*y, *x, t.clone()))
                        .collect::<Vec<_>>()
                })
                .filter(|(_, _, t)| t == tag)
                .map(|(e, r, _)| (e, r))
                .collect();
            if pts.is_empty() {
                continue;
            }
            let c = regime_colour(tag);
            let size = if event { 9 } else { 6 };
            chart
                .draw_series(pts.into_iter().map(move |p| Circle::new(p, size, marker(c, event))))
                .map_err(|e| err(name, e))?
                .label(format!("{label} ({engine})"))
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, marker(c, event)));
        }
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight, name)?;
    root.present().map_err(|e| err(name, e))?;
    Ok(Figure {
        file: name.into(),
        caption:
            "Regime map of the Falcon cube: the thesis's fitted frontiers (JPCS11 Table 1) with the regimes \
                  measured here (targets 4, 6, 7)."
                .into(),
    })
}

fn threshold_law(dir: &Path, results: &[CaseResult]) -> Result<Figure, StudyError> {
    let name = "threshold_phi_law.png";
    let path = dir.join(name);
    let root = BitMapBackend::new(&path, (900, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(name, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("Gas → cluster thresholds against the φ-law (EPL12 eq 13)", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..0.2, 0.0..160.0)
        .map_err(|e| err(name, e))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("packing fraction φ at threshold, volume l²(L+2A)")
        .y_desc("δ/R")
        .draw()
        .map_err(|e| err(name, e))?;
    let law: Vec<(f64, f64)> = (1..400)
        .filter_map(|i| {
            let phi = 0.2015 * i as f64 / 400.0;
            clustering_criterion_f(phi, 0.9).map(|f| (phi, f)).filter(|(_, f)| *f < 160.0)
        })
        .collect();
    chart
        .draw_series(LineSeries::new(law, BLACK.stroke_width(2)))
        .map_err(|e| err(name, e))?
        .label("f(φ) = ξ/(3φ) · 1/(1 − 3(r₀/R)φ)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    let s = PistonCell::set_s();
    let thesis_point = (s.packing_fraction(3525, 0.0005), 68.93);
    let orange = RGBColor(230, 140, 0);
    chart
        .draw_series(std::iter::once(TriangleMarker::new(thesis_point, 9, orange.filled())))
        .map_err(|e| err(name, e))?
        .label("thesis set S (EPL12: N ≈ 3525)")
        .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, orange.filled()));
    let blue = RGBColor(30, 90, 200);
    for (event, engine) in ENGINES {
        let pts: Vec<(f64, f64)> = series(results, 13, "threshold_points", event)
            .into_iter()
            .chain(series(results, 14, "threshold_points", event))
            .flat_map(|s| s.x.iter().copied().zip(s.y.iter().copied()).collect::<Vec<_>>())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        if pts.is_empty() {
            continue;
        }
        chart
            .draw_series(pts.into_iter().map(move |p| Circle::new(p, 6, marker(blue, event))))
            .map_err(|e| err(name, e))?
            .label(format!("measured here ({engine})"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, marker(blue, event)));
    }
    legend(&mut chart, SeriesLabelPosition::UpperMiddle, name)?;
    root.present().map_err(|e| err(name, e))?;
    Ok(Figure {
        file: name.into(),
        caption: "Threshold points (φ_c, δ/R) against the clustering law f(φ) (targets 13, 14); a cell clusters above \
                  the curve."
            .into(),
    })
}

fn cluster_position(dir: &Path, results: &[CaseResult]) -> Result<Figure, StudyError> {
    let name = "cluster_position.png";
    let path = dir.join(name);
    let root = BitMapBackend::new(&path, (900, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(name, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("Cluster position under asymmetric driving (EPJE-T eq 4)", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..1.0, -5.0..25.0)
        .map_err(|e| err(name, e))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("amplitude ratio a = A_c/A_h")
        .y_desc("z_cl (mm, towards the cold plate)")
        .draw()
        .map_err(|e| err(name, e))?;
    let model = |a: f64| 20.0 * (1.0 - a) / (1.0 + a);
    let line: Vec<(f64, f64)> = (0..=100).map(|i| i as f64 / 100.0).map(|a| (a, model(a))).collect();
    chart
        .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
        .map_err(|e| err(name, e))?
        .label("z_cl* = (L − e)/2 · (1 − a)/(1 + a), e = 10 mm")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    let grey = RGBColor(150, 150, 150);
    for d in [-2.0, 2.0] {
        let band: Vec<(f64, f64)> = (0..=100).map(|i| i as f64 / 100.0).map(|a| (a, model(a) + d)).collect();
        chart.draw_series(LineSeries::new(band, grey)).map_err(|e| err(name, e))?;
    }
    let blue = RGBColor(30, 90, 200);
    for (event, engine) in ENGINES {
        let pts: Vec<(f64, f64)> = series(results, 19, "z_cl", event)
            .into_iter()
            .flat_map(|s| s.x.iter().copied().zip(s.y.iter().copied()).collect::<Vec<_>>())
            .collect();
        if pts.is_empty() {
            continue;
        }
        chart
            .draw_series(pts.into_iter().map(move |p| Circle::new(p, 6, marker(blue, event))))
            .map_err(|e| err(name, e))?
            .label(format!("measured here, median z ({engine})"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, marker(blue, event)));
    }
    legend(&mut chart, SeriesLabelPosition::MiddleRight, name)?;
    root.present().map_err(|e| err(name, e))?;
    Ok(Figure {
        file: name.into(),
        caption: "Cluster position z_cl against the amplitude ratio a, with the model line and its ± 2 mm tolerance \
                  (target 19)."
            .into(),
    })
}

fn maxwell(dir: &Path, results: &[CaseResult]) -> Result<Figure, StudyError> {
    let name = "maxwell_occupancy.png";
    let path = dir.join(name);
    let root = BitMapBackend::new(&path, (900, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(name, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("Maxwell's demon: compartment occupancy against N (PRE13 §III.B)", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..8000.0, 0.0..1.05)
        .map_err(|e| err(name, e))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("N")
        .y_desc("n_i/N (largest first)")
        .draw()
        .map_err(|e| err(name, e))?;
    let thesis = vec![
        (0.0, 0.25),
        (808.0, 0.25),
        (808.0, 0.95),
        (3000.0, 0.95),
        (3000.0, 0.5),
        (4200.0, 0.5),
        (4200.0, 0.33),
        (6000.0, 0.33),
        (6000.0, 0.25),
        (8000.0, 0.25),
    ];
    chart
        .draw_series(LineSeries::new(thesis, BLACK.stroke_width(2)))
        .map_err(|e| err(name, e))?
        .label("thesis: largest compartment (gas, 1, 2, 3 traps, 4 clusters)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    let colours =
        [RGBColor(200, 30, 30), RGBColor(230, 140, 0), RGBColor(40, 160, 60), RGBColor(30, 90, 200)];
    for (i, c) in colours.iter().enumerate() {
        let c = *c;
        for (event, engine) in ENGINES {
            let pts: Vec<(f64, f64)> = series(results, 16, &format!("occupancy_{}", i + 1), event)
                .into_iter()
                .flat_map(|s| s.x.iter().copied().zip(s.y.iter().copied()).collect::<Vec<_>>())
                .collect();
            if pts.is_empty() {
                continue;
            }
            chart
                .draw_series(pts.into_iter().map(move |p| Circle::new(p, 5, marker(c, event))))
                .map_err(|e| err(name, e))?
                .label(format!("measured, compartment rank {} ({engine})", i + 1))
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, marker(c, event)));
        }
    }
    legend(&mut chart, SeriesLabelPosition::MiddleRight, name)?;
    root.present().map_err(|e| err(name, e))?;
    Ok(Figure {
        file: name.into(),
        caption:
            "Maxwell-demon occupancy n_i/N against N: the thesis's bifurcation sequence and the fillings \
                  measured here (target 16)."
                .into(),
    })
}

fn haff(dir: &Path, results: &[CaseResult]) -> Result<Figure, StudyError> {
    let name = "haff_cooling.png";
    let path = dir.join(name);
    let root = BitMapBackend::new(&path, (900, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(name, e))?;
    let measured = series(results, 23, "haff_measured", false);
    let t_max = measured.iter().flat_map(|s| s.x.iter().copied()).fold(0.1, f64::max) * 1e3;
    let mut chart = ChartBuilder::on(&root)
        .caption("Free cooling of a dilute gas (Haff's law, Ch.1 eq 1.8)", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, 0.3..1.02)
        .map_err(|e| err(name, e))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("t (ms)")
        .y_desc("⟨|v|⟩ / v₀")
        .draw()
        .map_err(|e| err(name, e))?;
    let first = |n: &str| series(results, 23, n, false).into_iter().next().cloned();
    for (n, label, c) in [
        ("haff_thesis", "thesis τ_H = 2/[v₀(1−ε²)n_Vσ]", RGBColor(200, 30, 30)),
        ("haff_kinetic", "kinetic theory τ = 6/[√2 χ(1−ε²)n_Vσv₀]", BLACK),
        ("haff_kinetic_box", "kinetic theory in the closed box (walls, (L−2R)³)", RGBColor(40, 160, 60)),
    ] {
        if let Some(s) = first(n) {
            let pts: Vec<(f64, f64)> = s.x.iter().map(|t| t * 1e3).zip(s.y.iter().copied()).collect();
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                .map_err(|e| err(name, e))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
    }
    let blue = RGBColor(30, 90, 200);
    if let Some(s) = measured.first() {
        let pts: Vec<(f64, f64)> = s.x.iter().map(|t| t * 1e3).zip(s.y.iter().copied()).collect();
        chart
            .draw_series(pts.into_iter().map(move |p| Circle::new(p, 4, blue.filled())))
            .map_err(|e| err(name, e))?
            .label("measured here")
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, blue.filled()));
    }
    legend(&mut chart, SeriesLabelPosition::LowerLeft, name)?;
    root.present().map_err(|e| err(name, e))?;
    Ok(Figure {
        file: name.into(),
        caption: "Haff cooling: measured mean speed against the thesis's law and the kinetic-theory law (target 23).".into(),
    })
}
