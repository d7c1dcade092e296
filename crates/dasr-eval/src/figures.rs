//! The paper's figures as PNG: Fig. 5 (each view's rMSE relative to ours, per method),
//! Fig. 6 (histogram of EQ uniform spp), Fig. 7 (image grids with zoomed insets), Fig. 8
//! (each method's sampling map), the sampling map beside the uniform denoiser's error
//! (the map-against-error figure), and line plots for convergence (Fig. 10) and time against error
//! (one plot, or a grid of panels: `line_plot_grid`).
//!
//! Plots are drawn with plotters (labels in the DejaVu Sans shipped under `assets/fonts`),
//! image grids with the `image` crate; every file is written through a temporary file and
//! a rename. Images are shown through the filmic tone map and the sRGB curve; maps through
//! a perceptual colour ramp scaled per row.

use std::path::Path;
use std::sync::Once;

use dasr_render::output::{linear_to_srgb, ToneMap};
use plotters::prelude::*;

use crate::error::{EvalError, Result};
use crate::method::Method;
use crate::metrics::rmse_map;
use crate::view::{ViewImages, ViewResult};
use dasr::RgbImage;

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in; a failure here would be a broken asset, caught by the tests.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn fig_err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> EvalError + '_ {
    move |e| EvalError::Figure { path: path.into(), message: format!("{e:?}") }
}

/// Writes 8-bit RGB pixels as a PNG, atomically.
pub fn save_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
    }
    dasr_render::output::write_png_rgb8(path, width, height, rgb)?;
    Ok(())
}

/// An 8-bit RGB canvas that plots and image panels are drawn into.
struct Canvas {
    w: u32,
    h: u32,
    rgb: Vec<u8>,
}

impl Canvas {
    fn new(w: u32, h: u32) -> Canvas {
        Canvas { w, h, rgb: vec![255; 3 * w as usize * h as usize] }
    }

    fn put(&mut self, x: u32, y: u32, c: [u8; 3]) {
        if x < self.w && y < self.h {
            let i = 3 * (y as usize * self.w as usize + x as usize);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Blits `img` (already 8-bit, `iw x ih`) at (x, y), scaled by an integer factor.
    fn blit(&mut self, x: u32, y: u32, iw: u32, ih: u32, img: &[[u8; 3]], scale: u32) {
        for py in 0..ih * scale {
            for px in 0..iw * scale {
                self.put(x + px, y + py, img[((py / scale) * iw + px / scale) as usize]);
            }
        }
    }

    fn rect(&mut self, x: u32, y: u32, w: u32, h: u32, c: [u8; 3]) {
        for t in 0..w {
            self.put(x + t, y, c);
            self.put(x + t, y + h - 1, c);
        }
        for t in 0..h {
            self.put(x, y + t, c);
            self.put(x + w - 1, y + t, c);
        }
    }

    fn text(&mut self, path: &Path, items: &[(i32, i32, String)], size: u32) -> Result<()> {
        register_font();
        let (w, h) = (self.w, self.h);
        let root = BitMapBackend::with_buffer(&mut self.rgb, (w, h)).into_drawing_area();
        for (x, y, t) in items {
            root.draw_text(t, &("sans-serif", size).into_font().color(&BLACK), (*x, *y)).map_err(fig_err(path))?;
        }
        root.present().map_err(fig_err(path))?;
        Ok(())
    }

    fn save(&self, path: &Path) -> Result<()> {
        save_rgb8(path, self.w, self.h, &self.rgb)
    }
}

/// Linear RGB to display sRGB through the default filmic tone map.
pub fn display(img: &RgbImage) -> Vec<[u8; 3]> {
    let tone = ToneMap::default();
    img.to_pixels()
        .into_iter()
        .map(|c| c.to_array().map(|v| (linear_to_srgb(tone.apply(v)) * 255.0 + 0.5) as u8))
        .collect()
}

/// A perceptual ramp (dark blue → teal → yellow, after viridis) at t in [0, 1].
pub fn ramp(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] =
        [[68.0, 1.0, 84.0], [59.0, 82.0, 139.0], [33.0, 145.0, 140.0], [94.0, 201.0, 98.0], [253.0, 231.0, 37.0]];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f32;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * f + 0.5) as u8)
}

/// A scalar map through [`ramp`], scaled so that `max` is the top of the ramp.
pub fn colour_map(values: &[f32], max: f32) -> Vec<[u8; 3]> {
    let max = if max > 0.0 && max.is_finite() { max } else { 1.0 };
    values.iter().map(|&v| ramp(v / max)).collect()
}

/// The `side x side` window with the largest summed value of `map` (`w x h`), searched on a
/// grid of `side / 2` steps: where an inset should look.
pub fn worst_window(map: &[f32], w: u32, h: u32, side: u32) -> (u32, u32) {
    let side = side.min(w).min(h);
    let step = (side / 2).max(1);
    let mut best = (f64::NEG_INFINITY, 0, 0);
    let mut y = 0;
    while y + side <= h {
        let mut x = 0;
        while x + side <= w {
            let s: f64 = (y..y + side)
                .flat_map(|yy| (x..x + side).map(move |xx| (yy * w + xx) as usize))
                .map(|i| map[i] as f64)
                .sum();
            if s > best.0 {
                best = (s, x, y);
            }
            x += step;
        }
        y += step;
    }
    (best.1, best.2)
}

const PAD: u32 = 6;
const HEADER: u32 = 24;

/// Integer scale that shows a `w`-pixel-wide image at least 128 pixels wide.
fn panel_scale(w: u32) -> u32 {
    128u32.div_ceil(w.max(1)).max(1)
}

/// Fig. 7: one row per view of reference, Uniform, Variance, SURE and Ours (denoised), each
/// with a zoomed inset below of the window where the uniform result errs most (outlined on
/// the reference), and each method's rMSE under it.
pub fn fig7_grid(views: &[(String, ViewImages)], path: &Path) -> Result<()> {
    let Some((_, first)) = views.first() else { return Ok(()) };
    let (w, h) = (first.reference.width, first.reference.height);
    let ps = panel_scale(w);
    let (pw, ph) = (w * ps, h * ps);
    let side = (w.min(h) / 4).max(4).min(w.min(h));
    let zoom = (pw / side).max(1);
    let cols: Vec<(&str, Option<Method>)> = vec![
        ("Reference", None),
        ("Uniform", Some(Method::Uniform)),
        ("Variance", Some(Method::Variance)),
        ("SURE", Some(Method::Sure)),
        ("Ours", Some(Method::Ours)),
    ];
    let cell_h = ph + PAD + side * zoom + HEADER;
    let label_w = 120;
    let mut c =
        Canvas::new(label_w + cols.len() as u32 * (pw + PAD) + PAD, HEADER + views.len() as u32 * (cell_h + PAD));
    let mut labels = Vec::new();
    for (k, (name, _)) in cols.iter().enumerate() {
        labels.push(((label_w + k as u32 * (pw + PAD)) as i32, 4, name.to_string()));
    }
    for (r, (name, v)) in views.iter().enumerate() {
        if (v.reference.width, v.reference.height) != (w, h) {
            return Err(EvalError::Shape(format!("{name}: every view of a grid must be {w}x{h}")));
        }
        let y0 = HEADER + r as u32 * (cell_h + PAD);
        let uniform = v.method(Method::Uniform).map(|m| m.2).unwrap_or(&v.reference);
        let err = rmse_map(uniform, &v.reference)?;
        let (ix, iy) = worst_window(&err, w, h, side);
        labels.push((4, (y0 + ph / 2) as i32, name.trim_start_matches("showcase-").to_string()));
        for (k, (_, m)) in cols.iter().enumerate() {
            let img = match m {
                None => &v.reference,
                Some(m) => v.method(*m).map(|x| x.2).ok_or_else(|| EvalError::Shape(format!("{name}: no {m:?}")))?,
            };
            let x0 = label_w + k as u32 * (pw + PAD);
            c.blit(x0, y0, w, h, &display(img), ps);
            let inset = img.crop(ix, iy, side, side)?;
            c.blit(x0, y0 + ph + PAD, side, side, &display(&inset), zoom);
            if m.is_none() {
                c.rect(x0 + ix * ps, y0 + iy * ps, side * ps, side * ps, [230, 30, 30]);
            } else {
                let e = crate::metrics::rmse(img, &v.reference)?;
                labels.push((
                    (x0 + 2) as i32,
                    (y0 + ph + PAD + side * zoom + 4) as i32,
                    format!("rMSE {:.2}e-3", e * 1e3),
                ));
            }
        }
    }
    c.text(path, &labels, 14)?;
    c.save(path)
}

/// Fig. 8: one row per view of the 1-spp render (exposed so the reference's log-average
/// luminance is middle grey, so a dark room is visible; the factor is printed under it) and the Variance,
/// SURE and Ours sampling maps, each on its own scale (0 to its 99th percentile, so a few
/// huge counts do not flatten the rest) with its colour bar and range under it.
pub fn fig8_maps(views: &[(String, ViewImages)], path: &Path) -> Result<()> {
    let Some((_, first)) = views.first() else { return Ok(()) };
    let (iw, ih) = (first.reference.width, first.reference.height);
    let methods = [Method::Variance, Method::Sure, Method::Ours];
    let ps = panel_scale(iw);
    let (w, h) = (iw * ps, ih * ps);
    let label_w = 120;
    const BAR: u32 = 8;
    let row = h + BAR + 2 * PAD + HEADER;
    let mut c = Canvas::new(label_w + 4 * (w + PAD) + PAD, HEADER + views.len() as u32 * row);
    let mut labels = vec![(label_w as i32, 4, "1 spp (exposed)".to_string())];
    for (k, m) in methods.iter().enumerate() {
        labels.push(((label_w + (k as u32 + 1) * (w + PAD)) as i32, 4, format!("{} map", m.label())));
    }
    let bar: Vec<f32> = (0..iw).map(|x| x as f32 / (iw.max(2) - 1) as f32).collect();
    let bar_pixels = colour_map(&bar, 1.0);
    for (r, (name, v)) in views.iter().enumerate() {
        let y0 = HEADER + r as u32 * row;
        labels.push((4, (y0 + h / 2) as i32, name.trim_start_matches("showcase-").to_string()));
        let exposure = exposure_for(&v.reference);
        let exposed = RgbImage::new(iw, ih, v.initial.data.iter().map(|x| x * exposure).collect())?;
        c.blit(label_w, y0, iw, ih, &display(&exposed), ps);
        labels.push((label_w as i32, (y0 + h + PAD) as i32, format!("exposure x{exposure:.2}")));
        for (k, &m) in methods.iter().enumerate() {
            let Some(map) = v.method(m).map(|x| x.0.iter().map(|&s| s as f32).collect::<Vec<f32>>()) else { continue };
            if map.len() != (iw * ih) as usize {
                continue;
            }
            let mut sorted = map.clone();
            sorted.sort_by(f32::total_cmp);
            let max = sorted[sorted.len() * 99 / 100].max(1.0);
            let x0 = label_w + (k as u32 + 1) * (w + PAD);
            c.blit(x0, y0, iw, ih, &colour_map(&map, max), ps);
            // the colour bar: BAR rows of the ramp, as wide as the panel
            for t in 0..BAR {
                c.blit(x0, y0 + h + PAD / 2 + t, iw, 1, &bar_pixels, ps);
            }
            labels.push((x0 as i32, (y0 + h + BAR + PAD) as i32, format!("0 to {max:.0}+ more spp")));
        }
    }
    c.text(path, &labels, 15)?;
    c.save(path)
}

/// The factor that brings `reference`'s log-average luminance to middle grey (0.18, as
/// Reinhard's key value): at least 1, so a bright image is shown as it is, and at most 1e4;
/// 1 for a black image.
fn exposure_for(reference: &RgbImage) -> f32 {
    let lum: Vec<f64> = reference
        .to_pixels()
        .iter()
        .map(|p| (0.2126 * p.x + 0.7152 * p.y + 0.0722 * p.z) as f64)
        .filter(|v| v.is_finite())
        .collect();
    if !lum.iter().any(|&v| v > 0.0) {
        return 1.0; // black (or empty): nothing to expose
    }
    let log_avg = (lum.iter().map(|&v| (v.max(0.0) + 1e-6).ln()).sum::<f64>() / lum.len() as f64).exp();
    (0.18 / log_avg).clamp(1.0, 1e4) as f32
}

/// Pearson correlation of two equally long series (0 if either is constant).
pub fn correlation(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len().min(b.len()) as f64;
    if n == 0.0 {
        return 0.0;
    }
    let (ma, mb) = (a.iter().map(|&v| v as f64).sum::<f64>() / n, b.iter().map(|&v| v as f64).sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (&x, &y) in a.iter().zip(b) {
        let (dx, dy) = (x as f64 - ma, y as f64 - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    if saa == 0.0 || sbb == 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// The issue-6 figure: for each view, the reference, our trained sampling map, and the
/// per-pixel rMSE of the uniform-input denoiser at 4 spp (log scale) — where the network
/// should place samples. Returns each view's correlation between the map and
/// log(1 + error / mean error).
pub fn map_vs_error(views: &[(String, ViewImages)], path: &Path) -> Result<Vec<(String, f64)>> {
    let Some((_, first)) = views.first() else { return Ok(Vec::new()) };
    let (iw, ih) = (first.reference.width, first.reference.height);
    let ps = panel_scale(iw);
    let (w, h) = (iw * ps, ih * ps);
    let label_w = 120;
    let mut c = Canvas::new(label_w + 3 * (w + PAD) + PAD, HEADER + views.len() as u32 * (h + 2 * HEADER));
    let mut labels = vec![
        (label_w as i32, 4, "Reference".to_string()),
        ((label_w + w + PAD) as i32, 4, "Ours: sampling map".to_string()),
        ((label_w + 2 * (w + PAD)) as i32, 4, "Uniform denoiser error".to_string()),
    ];
    let mut corr = Vec::new();
    for (r, (name, v)) in views.iter().enumerate() {
        let y0 = HEADER + r as u32 * (h + 2 * HEADER);
        let (Some(ours), Some(uniform)) = (v.method(Method::Ours), v.method(Method::Uniform)) else { continue };
        let map: Vec<f32> = ours.0.iter().map(|&s| s as f32).collect();
        let err = rmse_map(uniform.2, &v.reference)?;
        let mean = (err.iter().map(|&e| e as f64).sum::<f64>() / err.len().max(1) as f64).max(1e-12) as f32;
        let log_err: Vec<f32> = err.iter().map(|&e| (e / mean).ln_1p()).collect();
        let rho = correlation(&map, &log_err);
        corr.push((name.clone(), rho));
        labels.push((4, (y0 + h / 2) as i32, name.trim_start_matches("showcase-").to_string()));
        c.blit(label_w, y0, iw, ih, &display(&v.reference), ps);
        let max = map.iter().fold(0.0f32, |a, &b| a.max(b));
        c.blit(label_w + w + PAD, y0, iw, ih, &colour_map(&map, max), ps);
        let emax = log_err.iter().fold(0.0f32, |a, &b| a.max(b));
        c.blit(label_w + 2 * (w + PAD), y0, iw, ih, &colour_map(&log_err, emax), ps);
        labels.push(((label_w + w + PAD) as i32, (y0 + h + 2) as i32, format!("correlation {rho:.2}")));
    }
    c.text(path, &labels, 15)?;
    c.save(path)?;
    Ok(corr)
}

/// Colours of the methods in every plot.
pub fn method_colour(m: Method) -> RGBColor {
    match m {
        Method::Variance => RGBColor(31, 119, 180),
        Method::Sure => RGBColor(255, 127, 14),
        Method::Uniform => RGBColor(44, 160, 44),
        Method::Ours => RGBColor(214, 39, 40),
    }
}

/// One named series of a line plot.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Its colour.
    pub colour: RGBColor,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
}

/// A line plot with markers; `log_x` / `log_y` ask for logarithmic axes (positive values
/// only; an axis spanning less than a factor of 20 stays linear so that it has labels).
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log_x: bool,
    log_y: bool,
) -> Result<()> {
    register_font();
    let (w, h) = (900u32, 560u32);
    let mut buf = vec![255u8; (3 * w * h) as usize];
    {
        let f = fig_err(path);
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        draw_line_panel(&root, path, title, x_label, y_label, series, log_x, log_y, 22, 15)?;
        root.present().map_err(&f)?;
    }
    save_rgb8(path, w, h, &buf)
}

/// One panel of a [`line_plot_grid`].
pub struct Panel {
    /// The panel's caption.
    pub title: String,
    /// Its lines.
    pub series: Vec<Series>,
}

/// Line plots in a grid of `columns` panels per row (row-major), each with its own axes
/// (log-log where they span a factor of 20), under one title.
pub fn line_plot_grid(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    panels: &[Panel],
    columns: usize,
) -> Result<()> {
    register_font();
    let columns = columns.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let (pw, ph, top) = (420u32, 300u32, 40u32);
    let (w, h) = (pw * columns as u32, ph * rows as u32 + top);
    let mut buf = vec![255u8; (3 * w * h) as usize];
    {
        let f = fig_err(path);
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let (head, body) = root.split_vertically(top);
        head.titled(title, ("sans-serif", 22)).map_err(&f)?;
        for (area, panel) in body.split_evenly((rows, columns)).iter().zip(panels) {
            draw_line_panel(area, path, &panel.title, x_label, y_label, &panel.series, true, true, 15, 11)?;
        }
        root.present().map_err(&f)?;
    }
    save_rgb8(path, w, h, &buf)
}

#[allow(clippy::too_many_arguments)]
fn draw_line_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log_x: bool,
    log_y: bool,
    title_size: u32,
    label_size: u32,
) -> Result<()> {
    let f = fig_err(path);
    let pts = || series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts() {
        if (log_x && x <= 0.0) || (log_y && y <= 0.0) {
            continue;
        }
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (1.0, 2.0, 1.0, 2.0);
    }
    // plotters labels a log axis only at powers of ten: within less than a decade or so
    // a log axis would have no labels, so such an axis is drawn linear.
    let log_x = log_x && x0 > 0.0 && x1 / x0 >= 20.0;
    let log_y = log_y && y0 > 0.0 && y1 / y0 >= 20.0;
    let pad = |a: f64, b: f64, log: bool| {
        if log {
            (a / 1.2, b * 1.2)
        } else {
            let d = ((b - a) * 0.05).max(1e-9);
            (a - d, b + d)
        }
    };
    let ((x0, x1), (y0, y1)) = (pad(x0, x1, log_x), pad(y0, y1, log_y));
    let mut builder = ChartBuilder::on(area);
    let scale = label_size as f64 / 15.0;
    builder
        .caption(title, ("sans-serif", title_size))
        .margin((14.0 * scale) as u32)
        .x_label_area_size((48.0 * scale) as u32)
        .y_label_area_size((80.0 * scale) as u32);
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .label_style(("sans-serif", label_size))
                .draw()
                .map_err(&f)?;
            for s in series {
                let col = s.colour;
                let p: Vec<(f64, f64)> =
                    s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
                chart
                    .draw_series(LineSeries::new(p.clone(), col.stroke_width(2)))
                    .map_err(&f)?
                    .label(s.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
                chart.draw_series(p.iter().map(|&q| Circle::new(q, 4, col.filled()))).map_err(&f)?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", label_size))
                .draw()
                .map_err(&f)?;
        }};
    }
    match (log_x, log_y) {
        (false, false) => draw!(builder.build_cartesian_2d(x0..x1, y0..y1).map_err(&f)?),
        (true, false) => draw!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1).map_err(&f)?),
        (false, true) => draw!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale()).map_err(&f)?),
        (true, true) => draw!(builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale()).map_err(&f)?),
    }
    Ok(())
}

/// Fig. 5: every view's rMSE of each baseline divided by ours, views sorted by the uniform
/// ratio; above 1 means ours is better.
pub fn fig5_relative_rmse(results: &[ViewResult], path: &Path) -> Result<()> {
    let ratio = |r: &ViewResult, m: Method| -> Option<f64> {
        let o = r.method(Method::Ours)?.metrics.rmse;
        (o > 0.0).then(|| r.method(m).map(|b| b.metrics.rmse / o)).flatten()
    };
    let mut order: Vec<&ViewResult> = results.iter().collect();
    order.sort_by(|a, b| ratio(a, Method::Uniform).unwrap_or(0.0).total_cmp(&ratio(b, Method::Uniform).unwrap_or(0.0)));
    let mut series: Vec<Series> = [Method::Variance, Method::Sure, Method::Uniform]
        .iter()
        .map(|&m| Series {
            label: format!("{} / Ours", m.label()),
            colour: method_colour(m),
            points: order.iter().enumerate().filter_map(|(i, r)| Some((i as f64 + 1.0, ratio(r, m)?))).collect(),
        })
        .collect();
    series.push(Series {
        label: "equal error".into(),
        colour: RGBColor(0, 0, 0),
        points: vec![(1.0, 1.0), (order.len().max(1) as f64, 1.0)],
    });
    line_plot(
        path,
        "Fig. 5: rMSE relative to ours, per test view",
        "test view (sorted by Uniform / Ours)",
        "rMSE / rMSE of ours",
        &series,
        false,
        true,
    )
}

/// Fig. 6: histogram of the EQ uniform spp over the views (views that did not reach ours'
/// error within the cap are drawn at the cap).
pub fn fig6_eq_histogram(results: &[ViewResult], max_spp: u32, path: &Path) -> Result<()> {
    register_font();
    let (w, h) = (900u32, 520u32);
    let mut buf = vec![255u8; (3 * w * h) as usize];
    {
        let f = fig_err(path);
        let spp: Vec<u32> = results.iter().map(|r| r.eq.stopped_at).collect();
        let hi = spp.iter().copied().max().unwrap_or(1).max(8).min(max_spp.max(1));
        let mut counts = vec![0u32; hi as usize + 1];
        for &s in &spp {
            counts[s.min(hi) as usize] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(1).max(1);
        let mean = spp.iter().map(|&s| s as f64).sum::<f64>() / spp.len().max(1) as f64;
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Fig. 6: EQ uniform spp (mean {mean:.2}; paper 6.12){}",
                    match results.iter().filter(|r| r.eq.spp.is_none()).count() {
                        0 => String::new(),
                        n => format!("; {n} at the cap {max_spp} did not reach ours"),
                    }
                ),
                ("sans-serif", 20),
            )
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(60)
            .build_cartesian_2d((1u32..hi + 1).into_segmented(), 0u32..top + 1)
            .map_err(&f)?;
        chart
            .configure_mesh()
            .x_desc("uniform spp matching ours' rMSE")
            .y_desc("views")
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(&f)?;
        chart
            .draw_series(
                Histogram::vertical(&chart)
                    .style(method_colour(Method::Uniform).filled())
                    .margin(3)
                    .data(spp.iter().map(|&s| (s.min(hi), 1u32))),
            )
            .map_err(&f)?;
        root.present().map_err(&f)?;
    }
    save_rgb8(path, w, h, &buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dark_view_is_exposed_and_a_bright_one_left_alone() {
        let dark = RgbImage::new(10, 10, vec![0.01; 300]).unwrap();
        assert!((exposure_for(&dark) - 18.0).abs() < 0.01, "{}", exposure_for(&dark));
        let bright = RgbImage::new(10, 10, vec![3.0; 300]).unwrap();
        assert_eq!(exposure_for(&bright), 1.0);
        assert_eq!(exposure_for(&RgbImage::new(10, 10, vec![0.0; 300]).unwrap()), 1.0);
    }

    #[test]
    fn the_ramp_runs_from_dark_to_bright_and_clamps() {
        assert_eq!(ramp(0.0), [68, 1, 84]);
        assert_eq!(ramp(1.0), [253, 231, 37]);
        assert_eq!(ramp(-3.0), ramp(0.0));
        assert_eq!(ramp(f32::NAN), ramp(0.0));
        let lum = |c: [u8; 3]| c[0] as u32 * 3 + c[1] as u32 * 6 + c[2] as u32;
        assert!((0..10).all(|i| lum(ramp(i as f32 / 10.0)) < lum(ramp((i + 1) as f32 / 10.0))));
    }

    #[test]
    fn the_worst_window_finds_the_bright_spot() {
        let (w, h) = (32, 24);
        let mut map = vec![0.0f32; w * h];
        map[18 * w + 25] = 5.0;
        let (x, y) = worst_window(&map, w as u32, h as u32, 8);
        assert!((x..x + 8).contains(&25) && (y..y + 8).contains(&18), "({x}, {y})");
    }

    #[test]
    fn correlation_known_values() {
        assert!((correlation(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0]) - 1.0).abs() < 1e-12);
        assert!((correlation(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert_eq!(correlation(&[1.0, 1.0], &[1.0, 2.0]), 0.0);
    }

    #[test]
    fn a_line_plot_is_a_png_of_the_stated_size() {
        let path = std::env::temp_dir().join(format!("dasr-eval-plot-{}.png", std::process::id()));
        let s = Series { label: "a".into(), colour: RGBColor(1, 2, 3), points: vec![(1.0, 2.0), (4.0, 8.0)] };
        line_plot(&path, "t", "x", "y", &[s], true, true).unwrap();
        let img = image::open(&path).unwrap();
        assert_eq!((img.width(), img.height()), (900, 560));
        std::fs::remove_file(&path).unwrap();
    }
}
