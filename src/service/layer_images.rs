//! A map layer as an image: a PNG heat map with its colour legend, or a
//! one-band float GeoTIFF placed as the map is, so GIS tools read it.

use std::io::Cursor;

use tiff::encoder::{TiffEncoder, colortype};
use tiff::tags::Tag;

use super::error::ServiceError;
use super::map_layers::MapLayer;

/// The longest side a PNG's map part is drawn at when the window is
/// small (pixels); each cell is a square of whole pixels.
const PNG_TARGET_SIDE: usize = 512;
/// The most pixels a cell is drawn with.
const PNG_MAX_CELL_PX: usize = 16;
/// The least width of a PNG, so its legend's labels fit.
const PNG_MIN_WIDTH: usize = 160;
/// Scale of the legend's 3 x 5 pixel digits.
const GLYPH_SCALE: usize = 2;

/// Viridis at five stops: perceptually even and legible to colour-blind
/// readers.
const STOPS: [[f64; 3]; 5] = [
    [68.0, 1.0, 84.0],
    [59.0, 82.0, 139.0],
    [33.0, 145.0, 140.0],
    [94.0, 201.0, 98.0],
    [253.0, 231.0, 37.0],
];

/// The colour of `t` in [0, 1].
fn colour(t: f64) -> [u8; 4] {
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let c = |k: usize| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8;
    [c(0), c(1), c(2), 255]
}

/// The legend's characters, 3 x 5 pixels, rows top to bottom, bit 2 the
/// left pixel.
fn glyph(ch: char) -> [u8; 5] {
    match ch {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        'e' => [7, 4, 7, 4, 7],
        _ => [0; 5],
    }
}

/// A legend label: three significant digits, scientific when small or
/// large.
pub fn label(v: f32) -> String {
    let a = v.abs();
    if a != 0.0 && !(0.01..10_000.0).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" { "0".into() } else { s.into() }
    }
}

/// An RGBA canvas.
struct Canvas {
    width: usize,
    height: usize,
    rgba: Vec<u8>,
}

impl Canvas {
    fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            rgba: vec![0; width * height * 4],
        }
    }

    fn fill(&mut self, x: usize, y: usize, w: usize, h: usize, c: [u8; 4]) {
        for yy in y..(y + h).min(self.height) {
            for xx in x..(x + w).min(self.width) {
                let at = (yy * self.width + xx) * 4;
                self.rgba[at..at + 4].copy_from_slice(&c);
            }
        }
    }

    fn text_width(text: &str) -> usize {
        text.chars().count() * 4 * GLYPH_SCALE
    }

    fn text(&mut self, x: usize, y: usize, text: &str) {
        let ink = [255, 255, 255, 255];
        for (i, ch) in text.chars().enumerate() {
            for (row, bits) in glyph(ch).iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        self.fill(
                            x + (i * 4 + col) * GLYPH_SCALE,
                            y + row * GLYPH_SCALE,
                            GLYPH_SCALE,
                            GLYPH_SCALE,
                            ink,
                        );
                    }
                }
            }
        }
    }
}

/// The layer as a PNG: each cell a square coloured by its value between
/// the window's least and greatest (viridis), transparent where it has
/// none; below, the colour bar with the least, middle and greatest value
/// written under it. Text chunks name the layer, its unit and its range.
pub fn layer_png(layer: &MapLayer) -> Result<Vec<u8>, ServiceError> {
    let px = (PNG_TARGET_SIDE / layer.rows.max(layer.cols)).clamp(1, PNG_MAX_CELL_PX);
    let (map_w, map_h) = (layer.cols * px, layer.rows * px);
    let width = map_w.max(PNG_MIN_WIDTH);
    let (gap, bar, text_h) = (6, 12, 5 * GLYPH_SCALE);
    let height = map_h + gap + bar + 4 + text_h + 4;
    let mut canvas = Canvas::new(width, height);
    let (lo, hi) = layer.range().unwrap_or((0.0, 0.0));
    let span = f64::from(hi) - f64::from(lo);
    let t = |v: f32| {
        if span > 0.0 {
            (f64::from(v) - f64::from(lo)) / span
        } else {
            0.5
        }
    };
    for r in 0..layer.rows {
        for c in 0..layer.cols {
            let v = layer.values[r * layer.cols + c];
            if v.is_finite() {
                canvas.fill(c * px, r * px, px, px, colour(t(v)));
            }
        }
    }
    // The legend on a dark band, so white digits read on any page.
    canvas.fill(0, map_h, width, height - map_h, [32, 32, 32, 255]);
    let bar_y = map_h + gap;
    for x in 0..width {
        canvas.fill(
            x,
            bar_y,
            1,
            bar,
            colour(x as f64 / (width - 1).max(1) as f64),
        );
    }
    let text_y = bar_y + bar + 4;
    let labels = [label(lo), label(lo + (hi - lo) / 2.0), label(hi)];
    canvas.text(0, text_y, &labels[0]);
    let mid = Canvas::text_width(&labels[1]);
    let right = Canvas::text_width(&labels[2]);
    if Canvas::text_width(&labels[0]) + mid + right + 16 < width {
        canvas.text((width - mid) / 2, text_y, &labels[1]);
    }
    canvas.text(width.saturating_sub(right), text_y, &labels[2]);

    let mut out = Vec::new();
    let png_error = |e: png::EncodingError| ServiceError::Internal(format!("encoding a PNG: {e}"));
    {
        let mut encoder = png::Encoder::new(&mut out, width as u32, height as u32);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        for (key, text) in [
            (
                "Title",
                format!("{} of map {}", layer.layer.name(), layer.map),
            ),
            ("Unit", layer.layer.unit().to_string()),
            ("Range", format!("{lo} {hi}")),
        ] {
            encoder
                .add_text_chunk(key.into(), text)
                .map_err(png_error)?;
        }
        let mut writer = encoder.write_header().map_err(png_error)?;
        writer.write_image_data(&canvas.rgba).map_err(png_error)?;
        writer.finish().map_err(png_error)?;
    }
    Ok(out)
}

/// The layer as a one-band 32-bit float GeoTIFF: tie point at the
/// window's top-left corner (pixel is area), square pixels of the map's
/// cell side, NaN as its no-data value.
pub fn layer_geotiff(layer: &MapLayer) -> Result<Vec<u8>, ServiceError> {
    let tiff_error =
        |e: tiff::TiffError| ServiceError::Internal(format!("encoding a GeoTIFF: {e}"));
    let mut out = Cursor::new(Vec::new());
    {
        let mut encoder = TiffEncoder::new(&mut out).map_err(tiff_error)?;
        let mut image = encoder
            .new_image::<colortype::Gray32Float>(layer.cols as u32, layer.rows as u32)
            .map_err(tiff_error)?;
        let e = image.encoder();
        e.write_tag(
            Tag::ModelPixelScaleTag,
            &[layer.cell_size_m, layer.cell_size_m, 0.0][..],
        )
        .map_err(tiff_error)?;
        e.write_tag(
            Tag::ModelTiepointTag,
            &[0.0, 0.0, 0.0, layer.origin_x, layer.origin_y, 0.0][..],
        )
        .map_err(tiff_error)?;
        // Version 1.1.0, one key: GTRasterTypeGeoKey = RasterPixelIsArea.
        e.write_tag(Tag::GeoKeyDirectoryTag, &[1u16, 1, 0, 1, 1025, 0, 1, 1][..])
            .map_err(tiff_error)?;
        e.write_tag(Tag::GdalNodata, "nan").map_err(tiff_error)?;
        image.write_data(&layer.values).map_err(tiff_error)?;
    }
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::map_layer::{HeadingChoice, LayerKind};

    fn layer(values: Vec<f32>, rows: usize, cols: usize) -> MapLayer {
        MapLayer {
            map: crate::domain::MapName::parse("m", "crater").unwrap(),
            layer: LayerKind::PUnsafe,
            heading: HeadingChoice::Max,
            row: 0,
            col: 0,
            rows,
            cols,
            origin_x: 100.0,
            origin_y: 50.0,
            cell_size_m: 2.0,
            values,
            models: Vec::new(),
        }
    }

    #[test]
    fn labels_keep_three_significant_places() {
        assert_eq!(label(0.0), "0");
        assert_eq!(label(0.25), "0.25");
        assert_eq!(label(12.5), "12.5");
        assert_eq!(label(0.001234), "1.2e-3");
        assert_eq!(label(-3.0), "-3");
        assert_eq!(label(25_000.0), "2.5e4");
    }

    #[test]
    fn the_colour_map_runs_from_viridis_dark_to_light() {
        assert_eq!(colour(0.0), [68, 1, 84, 255]);
        assert_eq!(colour(1.0), [253, 231, 37, 255]);
        assert_eq!(colour(0.5), [33, 145, 140, 255]);
        assert_eq!(colour(-1.0), colour(0.0), "clamped");
    }

    #[test]
    fn a_png_colours_cells_by_value_and_leaves_empty_ones_clear() {
        let l = layer(vec![0.0, 1.0, f32::NAN, 0.5], 2, 2);
        let bytes = layer_png(&l).unwrap();
        let decoder = png::Decoder::new(Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        // 2 x 2 cells of 16 px (the largest), padded to the legend's width.
        assert_eq!(info.width as usize, PNG_MIN_WIDTH);
        let px = |x: usize, y: usize| {
            let at = (y * info.width as usize + x) * 4;
            [buf[at], buf[at + 1], buf[at + 2], buf[at + 3]]
        };
        assert_eq!(px(8, 8), colour(0.0));
        assert_eq!(px(24, 8), colour(1.0));
        assert_eq!(px(8, 24)[3], 0, "no value: transparent");
        assert_eq!(px(24, 24), colour(0.5));
        let texts = &reader.info().uncompressed_latin1_text;
        assert!(
            texts
                .iter()
                .any(|t| t.keyword == "Range" && t.text == "0 1")
        );
    }

    #[test]
    fn a_geotiff_reads_back_as_the_same_grid_at_the_same_place() {
        let l = layer(vec![0.5, 1.5, 2.5, 3.5, 4.5, 5.5], 2, 3);
        let bytes = layer_geotiff(&l).unwrap();
        let draft = crate::domain::geotiff::parse_geotiff(&bytes).unwrap();
        assert_eq!(
            draft.elevation_m,
            vec![vec![0.5, 1.5, 2.5], vec![3.5, 4.5, 5.5]]
        );
        assert_eq!((draft.origin_x, draft.origin_y), (100.0, 50.0));
        assert_eq!(draft.cell_size_m, 2.0);
    }
}
