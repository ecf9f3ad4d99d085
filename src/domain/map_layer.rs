//! A query for one layer of a map under a mission's models (method.md
//! §13.5): which quantity, along which heading, in which format and over
//! which window, parsed into values that cannot be out of range, with the
//! layers' defaults and limits declared here once.

use travd_engine::route::Noise;

use super::field::FieldError;
use super::names::MapName;
use super::query::DEFAULT_SLIP_THRESHOLD;
use super::route::MAX_SPEED_M_S;
use super::terrain_map::MAX_MAP_SIDE;

/// The most cells a JSON window holds (a 256 x 256 window); an image or
/// GeoTIFF may cover a whole map.
pub const MAX_JSON_LAYER_CELLS: usize = 65_536;

/// The speed a time or energy layer is priced at when none is asked for
/// (m/s).
pub const DEFAULT_LAYER_SPEED_M_S: f64 = 0.05;

/// What a layer shows in each cell, for the move leaving it along a
/// heading (the planner's prices, method.md §13.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LayerKind {
    /// The move's pitch (degrees; negative: a descent).
    Pitch,
    /// The ground's cross slope at the cell, across the heading (degrees).
    Roll,
    /// The median slip of a climb.
    Slip,
    /// P(slip >= y_threshold) of a climb; a descent's is 0.
    PUnsafe,
    /// The median power of the move (W).
    Power,
    /// Seconds per metre of ground at the commanded speed.
    Time,
    /// Joules per metre of ground: median power times seconds per metre.
    Energy,
}

impl LayerKind {
    /// Every layer, in the order the API lists them.
    pub const ALL: [Self; 7] = [
        Self::Pitch,
        Self::Roll,
        Self::Slip,
        Self::PUnsafe,
        Self::Power,
        Self::Time,
        Self::Energy,
    ];

    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Pitch => "pitch",
            Self::Roll => "roll",
            Self::Slip => "slip",
            Self::PUnsafe => "p_unsafe",
            Self::Power => "power",
            Self::Time => "time",
            Self::Energy => "energy",
        }
    }

    /// The unit of its values.
    pub fn unit(self) -> &'static str {
        match self {
            Self::Pitch | Self::Roll => "deg",
            Self::Slip | Self::PUnsafe => "1",
            Self::Power => "W",
            Self::Time => "s/m",
            Self::Energy => "J/m",
        }
    }

    /// Whether it needs the mission's models (the geometric layers do
    /// not).
    pub fn needs_models(self) -> bool {
        !matches!(self, Self::Pitch | Self::Roll)
    }

    /// Whether it needs power models.
    pub fn needs_power(self) -> bool {
        matches!(self, Self::Power | Self::Energy)
    }

    fn parse(name: &str) -> Result<Self, FieldError> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| {
                FieldError::new(
                    "layer",
                    format!(
                        "{name:?} is not a layer ({})",
                        Self::ALL.map(Self::name).join(", ")
                    ),
                )
            })
    }
}

/// Which move of a cell a layer shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HeadingChoice {
    /// The move along one of the eight headings, 0 (north) to 7 clockwise.
    One(usize),
    /// The largest value over the cell's moves.
    Max,
}

/// How the layer is answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayerFormat {
    /// Values in rows, `null` where a cell has none.
    Json,
    /// A heat map with its colour legend below.
    Png,
    /// A one-band float GeoTIFF placed as the map is, NaN where a cell has
    /// none.
    Geotiff,
}

impl LayerFormat {
    /// The media type of an answer in it.
    pub fn media_type(self) -> &'static str {
        match self {
            Self::Json => "application/json",
            Self::Png => "image/png",
            Self::Geotiff => "image/tiff",
        }
    }
}

/// A block of cells: the top-left cell and the extent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerWindow {
    /// Top row.
    pub row: usize,
    /// Left column.
    pub col: usize,
    /// Rows; `None`: to the map's last.
    pub rows: Option<usize>,
    /// Columns; `None`: to the map's last.
    pub cols: Option<usize>,
}

/// A parsed layer query.
#[derive(Debug, Clone, PartialEq)]
pub struct LayerQuery {
    /// The map.
    pub map: MapName,
    /// What each cell shows.
    pub layer: LayerKind,
    /// Which of its moves.
    pub heading: HeadingChoice,
    /// The slip a climb must not reach.
    pub y_threshold: f64,
    /// The commanded speed (m/s).
    pub speed_m_s: f64,
    /// An observation's predictive or the latent function's.
    pub noise: Noise,
    /// The answer's format.
    pub format: LayerFormat,
    /// The cells answered.
    pub window: LayerWindow,
}

/// A layer query as a transport received it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LayerDraft {
    /// The map's name.
    pub map: String,
    /// The layer's name.
    pub layer: String,
    /// 0 to 7, clockwise from north; `None`: the largest over the moves.
    pub heading: Option<u64>,
    /// Default 0.6.
    pub y_threshold: Option<f64>,
    /// Default [`DEFAULT_LAYER_SPEED_M_S`].
    pub speed_m_s: Option<f64>,
    /// `observed` (default) or `latent`.
    pub noise: Option<String>,
    /// `json` (default), `png` or `geotiff`.
    pub format: Option<String>,
    /// Top row of the window (default 0).
    pub row: Option<u64>,
    /// Left column of the window (default 0).
    pub col: Option<u64>,
    /// Rows of the window (default: to the map's last).
    pub rows: Option<u64>,
    /// Columns of the window (default: to the map's last).
    pub cols: Option<u64>,
}

impl LayerDraft {
    /// Parses the draft; the first bad field is named.
    pub fn parse(self) -> Result<LayerQuery, FieldError> {
        let map = MapName::parse("map", &self.map)?;
        let layer = LayerKind::parse(&self.layer)?;
        let heading = match self.heading {
            None => HeadingChoice::Max,
            Some(h) if h < 8 => HeadingChoice::One(h as usize),
            Some(h) => {
                return Err(FieldError::new(
                    "heading",
                    format!("must be 0 (north) to 7, clockwise, got {h}"),
                ));
            }
        };
        let y_threshold = self.y_threshold.unwrap_or(DEFAULT_SLIP_THRESHOLD);
        if !y_threshold.is_finite() {
            return Err(FieldError::new("y_threshold", "must be a finite slip"));
        }
        let speed_m_s = self.speed_m_s.unwrap_or(DEFAULT_LAYER_SPEED_M_S);
        if !(speed_m_s.is_finite() && speed_m_s > 0.0 && speed_m_s <= MAX_SPEED_M_S) {
            return Err(FieldError::new(
                "speed_m_s",
                format!("must be in (0, {MAX_SPEED_M_S}] m/s, got {speed_m_s}"),
            ));
        }
        let noise = match self.noise.as_deref() {
            None | Some("observed") => Noise::Observed,
            Some("latent") => Noise::Latent,
            Some(other) => {
                return Err(FieldError::new(
                    "noise",
                    format!("{other:?} is neither \"observed\" nor \"latent\""),
                ));
            }
        };
        let format = match self.format.as_deref() {
            None | Some("json") => LayerFormat::Json,
            Some("png") => LayerFormat::Png,
            Some("geotiff") => LayerFormat::Geotiff,
            Some(other) => {
                return Err(FieldError::new(
                    "format",
                    format!("{other:?} is not json, png or geotiff"),
                ));
            }
        };
        let side = |field: &str, v: Option<u64>, least: u64| match v {
            Some(v) if v < least || v > MAX_MAP_SIDE as u64 => Err(FieldError::new(
                field,
                format!("must be {least} to {MAX_MAP_SIDE}, got {v}"),
            )),
            v => Ok(v.map(|v| v as usize)),
        };
        let window = LayerWindow {
            row: side("row", self.row, 0)?.unwrap_or(0),
            col: side("col", self.col, 0)?.unwrap_or(0),
            rows: side("rows", self.rows, 1)?,
            cols: side("cols", self.cols, 1)?,
        };
        Ok(LayerQuery {
            map,
            layer,
            heading,
            y_threshold,
            speed_m_s,
            noise,
            format,
            window,
        })
    }
}

/// A window placed on a map of `rows x cols` cells: (top row, left
/// column, rows, columns), or why it does not fit.
pub fn place_window(
    window: LayerWindow,
    format: LayerFormat,
    rows: usize,
    cols: usize,
) -> Result<(usize, usize, usize, usize), FieldError> {
    if window.row >= rows {
        return Err(FieldError::new(
            "row",
            format!("the map has rows 0 to {}, got {}", rows - 1, window.row),
        ));
    }
    if window.col >= cols {
        return Err(FieldError::new(
            "col",
            format!("the map has columns 0 to {}, got {}", cols - 1, window.col),
        ));
    }
    let height = window.rows.unwrap_or(rows - window.row);
    let width = window.cols.unwrap_or(cols - window.col);
    if window.row + height > rows {
        return Err(FieldError::new(
            "rows",
            format!(
                "{height} rows from row {} run past the map's {rows}",
                window.row
            ),
        ));
    }
    if window.col + width > cols {
        return Err(FieldError::new(
            "cols",
            format!(
                "{width} columns from column {} run past the map's {cols}",
                window.col
            ),
        ));
    }
    if format == LayerFormat::Json && height * width > MAX_JSON_LAYER_CELLS {
        return Err(FieldError::new(
            "rows",
            format!(
                "a JSON window holds at most {MAX_JSON_LAYER_CELLS} cells, {height} x {width} asked: ask for a smaller window or a png or geotiff"
            ),
        ));
    }
    Ok((window.row, window.col, height, width))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draft(layer: &str) -> LayerDraft {
        LayerDraft {
            map: "crater".into(),
            layer: layer.into(),
            ..LayerDraft::default()
        }
    }

    #[test]
    fn a_bare_query_takes_every_default() {
        let q = draft("p_unsafe").parse().unwrap();
        assert_eq!(q.layer, LayerKind::PUnsafe);
        assert_eq!(q.heading, HeadingChoice::Max);
        assert_eq!(q.y_threshold, DEFAULT_SLIP_THRESHOLD);
        assert_eq!(q.speed_m_s, DEFAULT_LAYER_SPEED_M_S);
        assert_eq!(q.noise, Noise::Observed);
        assert_eq!(q.format, LayerFormat::Json);
        assert_eq!(
            place_window(q.window, q.format, 96, 80).unwrap(),
            (0, 0, 96, 80)
        );
    }

    #[test]
    fn each_bad_field_is_named() {
        let field = |d: LayerDraft| d.parse().unwrap_err().field;
        assert_eq!(field(draft("slope")), "layer");
        assert_eq!(
            field(LayerDraft {
                heading: Some(8),
                ..draft("slip")
            }),
            "heading"
        );
        assert_eq!(
            field(LayerDraft {
                speed_m_s: Some(0.0),
                ..draft("time")
            }),
            "speed_m_s"
        );
        assert_eq!(
            field(LayerDraft {
                format: Some("jpeg".into()),
                ..draft("slip")
            }),
            "format"
        );
        assert_eq!(
            field(LayerDraft {
                rows: Some(0),
                ..draft("slip")
            }),
            "rows"
        );
        assert_eq!(
            field(LayerDraft {
                map: "".into(),
                ..draft("slip")
            }),
            "map"
        );
    }

    #[test]
    fn a_window_must_lie_on_the_map_and_json_stays_small() {
        let w = |row, col, rows, cols| LayerWindow {
            row,
            col,
            rows,
            cols,
        };
        let json = LayerFormat::Json;
        assert_eq!(
            place_window(w(10, 20, Some(5), None), json, 96, 80).unwrap(),
            (10, 20, 5, 60)
        );
        assert_eq!(
            place_window(w(96, 0, None, None), json, 96, 80)
                .unwrap_err()
                .field,
            "row"
        );
        assert_eq!(
            place_window(w(0, 80, None, None), json, 96, 80)
                .unwrap_err()
                .field,
            "col"
        );
        assert_eq!(
            place_window(w(90, 0, Some(7), None), json, 96, 80)
                .unwrap_err()
                .field,
            "rows"
        );
        assert_eq!(
            place_window(w(0, 75, None, Some(6)), json, 96, 80)
                .unwrap_err()
                .field,
            "cols"
        );
        // 257 x 256 cells are one row too many for JSON, not for an image.
        assert!(place_window(w(0, 0, Some(257), Some(256)), json, 1024, 1024).is_err());
        assert!(place_window(w(0, 0, Some(256), Some(256)), json, 1024, 1024).is_ok());
        assert!(place_window(w(0, 0, None, None), LayerFormat::Png, 1024, 1024).is_ok());
    }
}
