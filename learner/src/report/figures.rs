//! Line charts of learning curves, averaged over seeds with a shaded ±std band, written as PNG
//! and SVG from the same drawing code (plotters). PNG text uses the DejaVu Sans font embedded
//! from `learner/assets/`, so no system font is needed.

use std::sync::OnceLock;

use anyhow::{anyhow, bail, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::stats::CurvePoint;

const WIDTH: u32 = 960;
const HEIGHT: u32 = 560;
const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// One curve of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub color: RGBColor,
    /// Dashed lines mark the runs without the trust region.
    pub dashed: bool,
    pub points: Vec<CurvePoint>,
}

#[derive(Clone, Debug)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Fixed y range (success in percent); `None` fits the data and its bands.
    pub y_range: Option<(f64, f64)>,
    pub legend: SeriesLabelPosition,
}

/// The chart as PNG bytes and SVG text.
pub fn render(chart: &Chart) -> Result<(Vec<u8>, String)> {
    register_font()?;
    let mut pixels = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (WIDTH, HEIGHT)).into_drawing_area();
        draw(&root, chart).map_err(|e| anyhow!("drawing `{}` (PNG): {e}", chart.title))?;
    }
    let img = image::RgbImage::from_raw(WIDTH, HEIGHT, pixels).ok_or_else(|| anyhow!("PNG buffer has the wrong size"))?;
    let mut png = std::io::Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png).map_err(|e| anyhow!("encoding `{}` as PNG: {e}", chart.title))?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
        draw(&root, chart).map_err(|e| anyhow!("drawing `{}` (SVG): {e}", chart.title))?;
    }
    Ok((png.into_inner(), svg))
}

fn register_font() -> Result<()> {
    static OK: OnceLock<bool> = OnceLock::new();
    if *OK.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()) {
        Ok(())
    } else {
        bail!("learner/assets/DejaVuSans.ttf (embedded): not a usable TrueType font")
    }
}

/// x and y ranges covering every point and band, padded so lines do not sit on the frame.
fn ranges(chart: &Chart) -> ((f64, f64), (f64, f64)) {
    let pts = chart.series.iter().flat_map(|s| &s.points).filter(|p| p.x.is_finite() && p.mean.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        x0 = x0.min(p.x);
        x1 = x1.max(p.x);
        y0 = y0.min(p.mean - p.std);
        y1 = y1.max(p.mean + p.std);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-9 {
        (x0, x1) = (x0 - 1.0, x1 + 1.0);
    }
    let y = match chart.y_range {
        Some(r) => r,
        None => {
            let pad = ((y1 - y0) * 0.06).max(1e-3);
            (y0 - pad, y1 + pad)
        }
    };
    ((x0, x1), y)
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, chart: &Chart) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let ((x0, x1), (y0, y1)) = ranges(chart);
    let mut c = ChartBuilder::on(root)
        .caption(&chart.title, (FONT, 22))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    c.configure_mesh()
        .x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(246, 246, 246))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .draw()?;
    // Bands first, so that no band covers another setting's line.
    for s in &chart.series {
        if s.points.len() >= 2 && s.points.iter().any(|p| p.std > 0.0) {
            let mut band: Vec<(f64, f64)> = s.points.iter().map(|p| (p.x, (p.mean + p.std).min(y1))).collect();
            band.extend(s.points.iter().rev().map(|p| (p.x, (p.mean - p.std).max(y0))));
            c.draw_series(std::iter::once(Polygon::new(band, s.color.mix(0.16).filled())))?;
        }
    }
    for s in &chart.series {
        let style = ShapeStyle::from(&s.color).stroke_width(2);
        let line: Vec<(f64, f64)> = s.points.iter().map(|p| (p.x, p.mean)).collect();
        if s.dashed {
            c.draw_series(DashedLineSeries::new(line.clone(), 9, 6, style))?;
        } else {
            c.draw_series(LineSeries::new(line.clone(), style))?;
        }
        // Markers at every evaluation also show a curve with a single point; the legend entry
        // hangs on them, drawn relative to its anchor, dashed where the line is.
        let (a, b) = if s.dashed { (vec![(0, 0), (9, 0)], vec![(15, 0), (24, 0)]) } else { (vec![(0, 0), (24, 0)], vec![]) };
        c.draw_series(line.iter().map(|&p| Circle::new(p, 2, style.filled())))?
            .label(s.label.as_str())
            .legend(move |(x, y)| EmptyElement::at((x, y)) + PathElement::new(a.clone(), style) + PathElement::new(b.clone(), style));
    }
    c.configure_series_labels()
        .position(chart.legend.clone())
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.35))
        .label_font((FONT, 14))
        .draw()?;
    root.present()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(ys: &[(f64, f64)]) -> Vec<CurvePoint> {
        ys.iter().enumerate().map(|(i, &(mean, std))| CurvePoint { x: 100.0 * (i + 1) as f64, mean, std, n: 2 }).collect()
    }

    #[test]
    fn ranges_cover_bands_and_fixed_ranges_win() {
        let mut chart = Chart {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![Series { label: "a".into(), color: RED, dashed: false, points: pts(&[(0.0, 1.0), (4.0, 1.0)]) }],
            y_range: None,
            legend: SeriesLabelPosition::LowerRight,
        };
        let ((x0, x1), (y0, y1)) = ranges(&chart);
        assert_eq!((x0, x1), (100.0, 200.0));
        // Data span −1..5 (bands included), padded by 6 % of 6 = 0.36 on each side.
        assert!((y0 + 1.36).abs() < 1e-9 && (y1 - 5.36).abs() < 1e-9, "{y0} {y1}");
        chart.y_range = Some((0.0, 100.0));
        assert_eq!(ranges(&chart).1, (0.0, 100.0));
    }

    #[test]
    fn renders_png_and_svg_with_text() {
        let chart = Chart {
            title: "Evaluation return".into(),
            x_label: "training episodes".into(),
            y_label: "return".into(),
            series: vec![
                Series { label: "ε-greedy TRPO".into(), color: BLUE, dashed: false, points: pts(&[(-5.0, 1.0), (2.0, 0.5), (6.0, 0.0)]) },
                Series { label: "ε-greedy no TRPO".into(), color: BLUE, dashed: true, points: pts(&[(-4.0, 0.0)]) },
            ],
            y_range: None,
            legend: SeriesLabelPosition::LowerRight,
        };
        let (png, svg) = render(&chart).unwrap();
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
        let dark = img.pixels().filter(|p| p.0.iter().all(|&c| c < 80)).count();
        assert!(dark > 500, "axes and text are drawn ({dark} dark pixels)");
        assert!(svg.starts_with("<svg") && svg.contains("Evaluation return") && svg.contains("ε-greedy no TRPO"));
    }
}
