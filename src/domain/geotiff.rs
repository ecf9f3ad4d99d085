//! GeoTIFF elevation maps (method.md §13): one band of heights, placed by
//! the GeoTIFF tie point and pixel scale, read with the `tiff` crate into
//! the same draft a JSON map makes.

use std::io::Cursor;

use tiff::ColorType;
use tiff::decoder::{Decoder, DecodingResult};
use tiff::tags::Tag;

use super::field::FieldError;
use super::terrain_map::{MAX_MAP_SIDE, MIN_MAP_SIDE, MapDraft};

/// GeoTIFF's key of the raster type in the GeoKeyDirectory.
const RASTER_TYPE_KEY: u64 = 1025;
/// The raster type whose tie point names a pixel's centre (the other,
/// 1, names its corner).
const PIXEL_IS_POINT: u64 = 2;

fn bad(reason: impl Into<String>) -> FieldError {
    FieldError::new("geotiff", reason)
}

fn tiff_error(e: tiff::TiffError) -> FieldError {
    bad(format!("not a readable TIFF: {e}"))
}

/// The heights as f64, row by row from the top.
fn heights(image: DecodingResult) -> Vec<f64> {
    match image {
        DecodingResult::U8(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::U16(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::U32(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::U64(v) => v.into_iter().map(|z| z as f64).collect(),
        DecodingResult::I8(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::I16(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::I32(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::I64(v) => v.into_iter().map(|z| z as f64).collect(),
        DecodingResult::F32(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::F64(v) => v,
    }
}

/// Whether the GeoKeyDirectory says the tie point names a pixel's centre.
fn pixel_is_point(decoder: &mut Decoder<Cursor<&[u8]>>) -> Result<bool, FieldError> {
    let Some(keys) = decoder
        .find_tag_unsigned_vec::<u64>(Tag::GeoKeyDirectoryTag)
        .map_err(tiff_error)?
    else {
        return Ok(false);
    };
    // A header of four shorts, then four per key: id, location, count,
    // value (location 0: the value is inline).
    Ok(keys
        .get(4..)
        .unwrap_or_default()
        .chunks_exact(4)
        .any(|k| k[0] == RASTER_TYPE_KEY && k[1] == 0 && k[3] == PIXEL_IS_POINT))
}

/// Parses a single-band GeoTIFF into a draft of heights: square cells of
/// the pixel scale, the grid's top-left corner from the tie point. A
/// pixel holding the GDAL no-data value is refused, naming it.
pub fn parse_geotiff(bytes: &[u8]) -> Result<MapDraft, FieldError> {
    let mut decoder = Decoder::new(Cursor::new(bytes)).map_err(tiff_error)?;
    let (width, height) = decoder.dimensions().map_err(tiff_error)?;
    let (cols, rows) = (width as usize, height as usize);
    let within = |k: usize| (MIN_MAP_SIDE..=MAX_MAP_SIDE).contains(&k);
    if !(within(rows) && within(cols)) {
        return Err(bad(format!(
            "a map has {MIN_MAP_SIDE} to {MAX_MAP_SIDE} rows and columns, got {rows} x {cols}"
        )));
    }
    match decoder.colortype().map_err(tiff_error)? {
        ColorType::Gray(_) => {}
        other => return Err(bad(format!("one band of heights, got {other:?}"))),
    }
    if decoder
        .find_tag(Tag::ModelTransformationTag)
        .map_err(tiff_error)?
        .is_some()
    {
        return Err(bad(
            "a rotated or sheared grid (ModelTransformationTag) is not a map of square cells north up",
        ));
    }
    let scale = decoder
        .find_tag(Tag::ModelPixelScaleTag)
        .map_err(tiff_error)?
        .map(|v| v.into_f64_vec())
        .transpose()
        .map_err(tiff_error)?
        .ok_or_else(|| bad("needs its ModelPixelScaleTag (the cell size)"))?;
    let tie = decoder
        .find_tag(Tag::ModelTiepointTag)
        .map_err(tiff_error)?
        .map(|v| v.into_f64_vec())
        .transpose()
        .map_err(tiff_error)?
        .ok_or_else(|| bad("needs its ModelTiepointTag (where the grid lies)"))?;
    let (&[sx, sy, ..], &[i, j, _, x, y, ..]) = (scale.as_slice(), tie.as_slice()) else {
        return Err(bad("a pixel scale of 3 values and a tie point of 6"));
    };
    if !(sx > 0.0 && (sx - sy).abs() <= 1e-9 * sx) {
        return Err(bad(format!(
            "cells must be square: the pixel scale is {sx} by {sy}"
        )));
    }
    // The tie point maps raster (i, j) to map (x, y): the grid's corner is
    // then (x - i sx, y + j sy), or half a cell further for a centre.
    let half = if pixel_is_point(&mut decoder)? {
        0.5
    } else {
        0.0
    };
    let origin_x = x - (i + half) * sx;
    let origin_y = y + (j + half) * sx;
    let nodata = decoder
        .get_tag_ascii_string(Tag::GdalNodata)
        .ok()
        .and_then(|s| s.trim_matches(char::from(0)).trim().parse::<f64>().ok());
    let flat = heights(decoder.read_image().map_err(tiff_error)?);
    if flat.len() != rows * cols {
        return Err(bad(format!(
            "{} samples for {rows} x {cols} pixels: one band of heights",
            flat.len()
        )));
    }
    if let Some(k) = nodata.and_then(|n| flat.iter().position(|z| *z == n)) {
        return Err(bad(format!(
            "row {} column {} has no data: a map gives every cell a height",
            k / cols,
            k % cols
        )));
    }
    Ok(MapDraft {
        description: None,
        origin_x,
        origin_y,
        cell_size_m: sx,
        elevation_m: flat.chunks(cols).map(<[f64]>::to_vec).collect(),
        terrain: Vec::new(),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use tiff::encoder::{TiffEncoder, colortype};

    /// A GeoTIFF of `rows` x `cols` f32 heights `z(r, c)`, cells of
    /// `cell` m, the top-left corner at (x0, y0); a centre tie point when
    /// `centre`.
    pub(crate) fn geotiff(
        rows: u32,
        cols: u32,
        cell: f64,
        (x0, y0): (f64, f64),
        centre: bool,
        z: impl Fn(u32, u32) -> f32,
    ) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        {
            let mut encoder = TiffEncoder::new(&mut out).unwrap();
            let mut image = encoder
                .new_image::<colortype::Gray32Float>(cols, rows)
                .unwrap();
            image
                .encoder()
                .write_tag(Tag::ModelPixelScaleTag, &[cell, cell, 0.0][..])
                .unwrap();
            let (tx, ty) = if centre {
                (x0 + 0.5 * cell, y0 - 0.5 * cell)
            } else {
                (x0, y0)
            };
            image
                .encoder()
                .write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, tx, ty, 0.0][..])
                .unwrap();
            let raster_type = if centre { 2u16 } else { 1 };
            image
                .encoder()
                .write_tag(
                    Tag::GeoKeyDirectoryTag,
                    &[1u16, 1, 0, 1, 1025, 0, 1, raster_type][..],
                )
                .unwrap();
            let data: Vec<f32> = (0..rows)
                .flat_map(|r| (0..cols).map(move |c| (r, c)))
                .map(|(r, c)| z(r, c))
                .collect();
            image.write_data(&data).unwrap();
        }
        out.into_inner()
    }

    #[test]
    fn a_geotiff_is_placed_by_its_tie_point_and_scale() {
        let z = |r: u32, c: u32| (r * 10 + c) as f32 * 0.5;
        for centre in [false, true] {
            let draft = parse_geotiff(&geotiff(3, 4, 2.5, (100.0, 50.0), centre, z)).unwrap();
            assert_eq!(draft.cell_size_m, 2.5);
            assert!((draft.origin_x - 100.0).abs() < 1e-12, "{centre}");
            assert!((draft.origin_y - 50.0).abs() < 1e-12, "{centre}");
            assert_eq!(draft.elevation_m.len(), 3);
            assert_eq!(draft.elevation_m[2], [10.0, 10.5, 11.0, 11.5]);
        }
    }

    #[test]
    fn what_is_not_a_map_of_heights_is_refused() {
        assert!(parse_geotiff(b"not a tiff").is_err());
        let tiny = geotiff(1, 4, 1.0, (0.0, 0.0), false, |_, _| 0.0);
        assert!(
            parse_geotiff(&tiny)
                .unwrap_err()
                .reason
                .contains("rows and columns")
        );
        // Without its geo tags.
        let mut out = Cursor::new(Vec::new());
        TiffEncoder::new(&mut out)
            .unwrap()
            .write_image::<colortype::Gray32Float>(2, 2, &[0.0; 4])
            .unwrap();
        let e = parse_geotiff(&out.into_inner()).unwrap_err();
        assert!(e.reason.contains("ModelPixelScaleTag"), "{e}");
    }
}
