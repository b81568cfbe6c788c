//! Line plots on log-log axes (error against time), drawn with `plotters` as SVG or, by
//! the file's extension, PNG.
//!
//! The text of a plot is laid out with a TrueType font of the system's (a sans-serif
//! one, found once with `fontdb`): the SVG names the family, and the PNG draws the
//! glyphs, so both need one. A system without any font gets an error, not a plot with
//! its labels misplaced.

use crate::base::fs::{FileError, write_atomically};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The plot's size in pixels (the SVG's view box).
pub const SIZE: (u32, u32) = (800, 560);

/// One line of a plot: its name in the legend and its points (x, y), both above 0.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// The legend's name.
    pub name: String,
    /// The points, in the order they are joined.
    pub points: Vec<(f64, f64)>,
}

/// A log-log line plot.
#[derive(Clone, Debug)]
pub struct LogLogPlot<'a> {
    /// The title, above the plot.
    pub title: &'a str,
    /// Lines of smaller text under the title (what the values were measured against).
    pub notes: &'a [String],
    /// The x axis's label.
    pub x_label: &'a str,
    /// The y axis's label.
    pub y_label: &'a str,
    /// The lines.
    pub series: &'a [Series],
}

/// The plot file formats, chosen by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlotFormat {
    /// Scalable vector graphics.
    Svg,
    /// 8-bit RGB pixels.
    Png,
}

/// Why a plot could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The file name's extension names no plot format.
    #[error("cannot write the plot `{}`: unknown format {extension}; use .svg or .png", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// Its extension as shown, e.g. "`.jpg`" or "(no extension)".
        extension: String,
    },
    /// No font to lay out the text with.
    #[error(
        "no TrueType font was found on this system to lay out the plot's text (install one, such as Debian's fonts-dejavu-core)"
    )]
    NoFont,
    /// No point can be drawn on log axes.
    #[error("nothing to plot: no point has both coordinates above 0")]
    Empty,
    /// The drawing library failed.
    #[error("cannot draw the plot: {0}")]
    Draw(String),
    /// Writing the file failed.
    #[error(transparent)]
    File(#[from] FileError),
}

impl PlotFormat {
    /// The format of a path's extension.
    pub fn from_path(path: &Path) -> Result<PlotFormat, PlotError> {
        let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("svg") => Ok(PlotFormat::Svg),
            Some("png") => Ok(PlotFormat::Png),
            other => Err(PlotError::UnknownFormat {
                path: path.to_path_buf(),
                extension: other.map_or("(no extension)".to_string(), |e| format!("`.{e}`")),
            }),
        }
    }
}

/// The lines' colours, in series order (then again from the first).
const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Draws the plot and writes it atomically to `path`, in the format of its extension.
pub fn write(plot: &LogLogPlot, path: &Path) -> Result<(), PlotError> {
    let bytes = encode(plot, PlotFormat::from_path(path)?)?;
    Ok(write_atomically(path, &bytes)?)
}

/// Draws the plot as the bytes of a file of `format`.
pub fn encode(plot: &LogLogPlot, format: PlotFormat) -> Result<Vec<u8>, PlotError> {
    register_font()?;
    let (w, h) = SIZE;
    match format {
        PlotFormat::Svg => {
            let mut text = String::new();
            draw(plot, SVGBackend::with_string(&mut text, (w, h)).into_drawing_area())?;
            Ok(text.into_bytes())
        }
        PlotFormat::Png => {
            let mut rgb = vec![0u8; w as usize * h as usize * 3];
            let area = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            draw(plot, area)?;
            png_bytes(&rgb, w, h)
        }
    }
}

/// The x and y ranges that hold every point, widened a little on the log scale.
fn bounds(series: &[Series]) -> Option<((f64, f64), (f64, f64))> {
    let points = || series.iter().flat_map(|s| &s.points).filter(|(x, y)| *x > 0.0 && *y > 0.0);
    let fold = |f: fn(&(f64, f64)) -> f64| {
        points().map(f).fold(None, |acc: Option<(f64, f64)>, v| {
            Some(acc.map_or((v, v), |(lo, hi)| (lo.min(v), hi.max(v))))
        })
    };
    let widen = |(lo, hi): (f64, f64)| (lo / 1.25, hi * 1.25);
    Some((widen(fold(|p| p.0)?), widen(fold(|p| p.1)?)))
}

/// Draws the plot on `area`.
fn draw<DB: DrawingBackend>(plot: &LogLogPlot, area: DrawingArea<DB, Shift>) -> Result<(), PlotError> {
    let fail = |e: &dyn std::fmt::Display| PlotError::Draw(e.to_string());
    let ((x0, x1), (y0, y1)) = bounds(plot.series).ok_or(PlotError::Empty)?;
    area.fill(&WHITE).map_err(|e| fail(&e))?;
    let (top, body) = area.split_vertically(44 + 20 * plot.notes.len() as u32);
    top.draw(&Text::new(plot.title, (20, 12), ("sans-serif", 22).into_font())).map_err(|e| fail(&e))?;
    let grey = ("sans-serif", 14).into_font().color(&RGBColor(80, 80, 80));
    for (i, line) in plot.notes.iter().enumerate() {
        top.draw(&Text::new(line.as_str(), (20, 40 + 20 * i as i32), grey.clone())).map_err(|e| fail(&e))?;
    }
    let mut chart = ChartBuilder::on(&body)
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .build_cartesian_2d(
            (x0..x1).log_scale().with_key_points(ticks(x0, x1)),
            (y0..y1).log_scale().with_key_points(ticks(y0, y1)),
        )
        .map_err(|e| fail(&e))?;
    chart
        .configure_mesh()
        .x_desc(plot.x_label)
        .y_desc(plot.y_label)
        .y_label_formatter(&|v| format!("{v:.1e}").replace(".0e", "e"))
        .x_label_formatter(&|v| short(*v))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(|e| fail(&e))?;
    for (i, s) in plot.series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let points: Vec<(f64, f64)> =
            s.points.iter().copied().filter(|(x, y)| *x > 0.0 && *y > 0.0).collect();
        chart
            .draw_series(LineSeries::new(points.iter().copied(), colour.stroke_width(2)))
            .map_err(|e| fail(&e))?
            .label(s.name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(2)));
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 3, colour.filled())))
            .map_err(|e| fail(&e))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(|e| fail(&e))?;
    area.present().map_err(|e| fail(&e))
}

/// Tick values in `[lo, hi]` (0 < lo <= hi): powers of ten, with 2 and 5 times them
/// or every multiple where that leaves fewer than four ticks.
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let within = |mantissas: &[f64]| -> Vec<f64> {
        let (first, last) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (first..=last)
            .flat_map(|e| mantissas.iter().map(move |m| m * 10f64.powi(e)))
            .filter(|v| (lo..=hi).contains(v))
            .collect()
    };
    let sets: [&[f64]; 3] = [&[1.0], &[1.0, 2.0, 5.0], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]];
    let mut out = Vec::new();
    for set in sets {
        out = within(set);
        if out.len() >= 4 {
            break;
        }
    }
    out
}

/// A number in at most three significant digits, without trailing zeros.
fn short(v: f64) -> String {
    let digits = (2 - v.abs().max(1e-300).log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}

/// 8-bit RGB pixels as a PNG file's bytes.
fn png_bytes(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, PlotError> {
    let fail = |e: png::EncodingError| PlotError::Draw(format!("cannot encode the PNG: {e}"));
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(fail)?;
    writer.write_image_data(rgb).map_err(fail)?;
    writer.finish().map_err(fail)?;
    Ok(bytes)
}

/// Font families tried first, in order; after them any upright, regular face will do.
const PREFERRED: [&str; 6] =
    ["DejaVu Sans", "Liberation Sans", "Noto Sans", "Arial", "Helvetica", "FreeSans"];

/// Registers a system font as plotters' "sans-serif", once per process: a plot can be
/// drawn after this succeeds (callers check it before the work whose result they plot).
pub fn register_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        system_font().is_some_and(|bytes| {
            // plotters keeps fonts for the life of the program.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
        })
    });
    if ok { Ok(()) } else { Err(PlotError::NoFont) }
}

/// The bytes of the system's best sans-serif face (the first of a file: plotters reads
/// no other face of a collection).
fn system_font() -> Option<Vec<u8>> {
    let mut db = fontdb::Database::new();
    db.load_system_fonts();
    let plain = |f: &&fontdb::FaceInfo| {
        f.index == 0
            && f.style == fontdb::Style::Normal
            && f.weight == fontdb::Weight::NORMAL
            && !f.monospaced
    };
    let named = |name: &str| {
        db.faces().filter(plain).find(|f| f.families.iter().any(|(family, _)| family == name)).map(|f| f.id)
    };
    let id = PREFERRED.iter().find_map(|n| named(n)).or_else(|| db.faces().find(plain).map(|f| f.id))?;
    db.with_face_data(id, |data, _| data.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> Vec<Series> {
        vec![
            Series { name: "a".into(), points: vec![(0.5, 1e-1), (1.0, 5e-2), (2.0, 2.6e-2)] },
            Series { name: "b".into(), points: vec![(0.6, 3e-2), (1.1, 1.4e-2), (0.0, 1.0)] },
        ]
    }

    #[test]
    fn ticks_are_round_and_enough() {
        assert_eq!(ticks(0.05, 2000.0), vec![0.1, 1.0, 10.0, 100.0, 1000.0]);
        assert_eq!(ticks(0.3, 12.0), vec![0.5, 1.0, 2.0, 5.0, 10.0]);
        // 0.5, 1 and 2 alone would be three: every multiple then.
        assert_eq!(
            ticks(0.4, 2.5).iter().map(|&v| short(v)).collect::<Vec<_>>(),
            ["0.4", "0.5", "0.6", "0.7", "0.8", "0.9", "1", "2"]
        );
        let t = ticks(1.1e-2, 0.125);
        assert!(t.len() >= 4 && t.iter().all(|v| (1.1e-2..=0.125).contains(v)), "{t:?}");
    }

    #[test]
    fn axis_numbers_are_short() {
        assert_eq!(short(0.25), "0.25");
        assert_eq!(short(2.0), "2");
        assert_eq!(short(12.5), "12.5");
        assert_eq!(short(300.0), "300");
        assert_eq!(short(0.0031), "0.0031");
    }

    #[test]
    fn formats_follow_the_extension() {
        assert_eq!(PlotFormat::from_path(Path::new("r.SVG")).ok(), Some(PlotFormat::Svg));
        assert_eq!(PlotFormat::from_path(Path::new("r.png")).ok(), Some(PlotFormat::Png));
        let e = PlotFormat::from_path(Path::new("r.jpg")).unwrap_err().to_string();
        assert!(e.contains("`.jpg`") && e.contains(".svg or .png"), "{e}");
    }

    #[test]
    fn bounds_leave_out_what_log_axes_cannot_show() {
        let ((x0, x1), (y0, y1)) = bounds(&example()).unwrap();
        assert!((x0 - 0.4).abs() < 1e-12 && (x1 - 2.5).abs() < 1e-12, "{x0} {x1}");
        assert!((y0 - 1.4e-2 / 1.25).abs() < 1e-12 && (y1 - 0.125).abs() < 1e-12, "{y0} {y1}");
        let none = [Series { name: "z".into(), points: vec![(0.0, 1.0), (1.0, -1.0)] }];
        assert!(bounds(&none).is_none());
    }

    #[test]
    fn svg_and_png_hold_the_labels_and_the_pixels() {
        let series = example();
        let plot = LogLogPlot {
            title: "t1tle",
            notes: &["n0te".to_string(), "sec0nd".to_string()],
            x_label: "seconds",
            y_label: "relMSE",
            series: &series,
        };
        let svg = String::from_utf8(encode(&plot, PlotFormat::Svg).unwrap()).unwrap();
        for text in ["<svg", "t1tle", "n0te", "sec0nd", "seconds", "relMSE", "<polyline"] {
            assert!(svg.contains(text), "{text} missing");
        }
        let texts: Vec<&str> =
            svg.split("</text>").filter_map(|t| t.rsplit('>').next()).map(str::trim).collect();
        assert!(texts.contains(&"a") && texts.contains(&"b"), "the legend: {texts:?}");
        let png = encode(&plot, PlotFormat::Png).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let reader = decoder.read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), SIZE);
        let dir = std::env::temp_dir().join(format!("rayfile-plot-{}", std::process::id()));
        crate::base::fs::create_dir_all(&dir).unwrap();
        write(&plot, &dir.join("p.svg")).unwrap();
        assert_eq!(std::fs::read(dir.join("p.svg")).unwrap(), svg.as_bytes());
        assert!(matches!(write(&plot, &dir.join("p.gif")), Err(PlotError::UnknownFormat { .. })));
        let _ = std::fs::remove_dir_all(&dir);
        let empty = [Series { name: "z".into(), points: vec![] }];
        let plot = LogLogPlot { series: &empty, ..plot };
        assert!(matches!(encode(&plot, PlotFormat::Svg), Err(PlotError::Empty)));
    }
}
