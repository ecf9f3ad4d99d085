//! A map of the library (method.md §13): an elevation grid, north up, and
//! per-cell probabilities of the terrains each cell may be, as the wire's
//! JSON or an ESRI ASCII grid parsed into values that cannot be out of
//! range, with the limits of a map declared here once.

use super::field::FieldError;
use super::names::{DomainName, MapName};
use super::route::{MAX_TERRAIN_CHOICES, PROBABILITY_SUM_TOLERANCE};

/// Most cells along either side of a map.
pub const MAX_MAP_SIDE: usize = 1024;
/// Fewest cells along either side: a plan needs somewhere to go.
pub const MIN_MAP_SIDE: usize = 2;
/// Largest cell side (m).
pub const MAX_CELL_M: f64 = 10_000.0;
/// Largest height on a map, above or below its datum (m): Earth's and
/// Mars's relief fit well inside it.
pub const MAX_ELEVATION_M: f64 = 100_000.0;
/// Longest map description.
pub const MAX_MAP_DESCRIPTION: usize = 2_000;

/// What a cell's terrain may be.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum MapTerrain {
    /// The surface of the mission that plans on the map.
    Mission,
    /// A library domain.
    Domain(DomainName),
}

/// One terrain's probability in every cell, row by row from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainLayer {
    /// The terrain.
    pub terrain: MapTerrain,
    /// Its probability per cell.
    pub probability: Vec<f64>,
}

/// A map: heights and terrain probabilities on one grid of square cells.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainMap {
    /// Name.
    pub name: MapName,
    /// What it shows.
    pub description: String,
    /// The map x of the grid's left edge (m).
    pub origin_x: f64,
    /// The map y of the grid's top edge (m); y grows northwards, rows go
    /// south.
    pub origin_y: f64,
    /// Cell side (m).
    pub cell_m: f64,
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Heights (m), row by row from the top.
    pub elevation_m: Vec<f64>,
    /// The terrains cells may be on; empty: every cell is the planning
    /// mission's surface. Probabilities sum to 1 in every cell.
    pub terrain: Vec<TerrainLayer>,
}

impl TerrainMap {
    /// The cell holding map point (x, y), if it is on the map.
    pub fn cell_at(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let col = (x - self.origin_x) / self.cell_m;
        let row = (self.origin_y - y) / self.cell_m;
        if !(col >= 0.0 && row >= 0.0) {
            return None;
        }
        let (row, col) = (row.floor() as usize, col.floor() as usize);
        (row < self.rows && col < self.cols).then_some((row, col))
    }

    /// The map point at the centre of a cell.
    pub fn centre(&self, row: usize, col: usize) -> (f64, f64) {
        (
            self.origin_x + (col as f64 + 0.5) * self.cell_m,
            self.origin_y - (row as f64 + 0.5) * self.cell_m,
        )
    }
}

/// One terrain layer as a transport received it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TerrainLayerDraft {
    /// A library domain; none: the planning mission's surface.
    pub domain: Option<String>,
    /// Probability per cell, row by row from the top.
    pub probability: Vec<Vec<f64>>,
}

/// A map as a transport received it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapDraft {
    /// What it shows.
    pub description: Option<String>,
    /// Map x of the left edge (m).
    pub origin_x: f64,
    /// Map y of the top edge (m).
    pub origin_y: f64,
    /// Cell side (m).
    pub cell_size_m: f64,
    /// Heights, rows from the top.
    pub elevation_m: Vec<Vec<f64>>,
    /// Terrain probability layers.
    pub terrain: Vec<TerrainLayerDraft>,
}

impl MapDraft {
    /// Parses the draft for the map `name`; the first bad field is named.
    pub fn parse(self, name: MapName) -> Result<TerrainMap, FieldError> {
        let description = self.description.unwrap_or_default();
        if description.chars().count() > MAX_MAP_DESCRIPTION {
            return Err(FieldError::new(
                "description",
                format!("at most {MAX_MAP_DESCRIPTION} characters"),
            ));
        }
        for (field, v) in [("origin_x", self.origin_x), ("origin_y", self.origin_y)] {
            if !v.is_finite() {
                return Err(FieldError::new(field, "must be a finite coordinate"));
            }
        }
        let cell_m = self.cell_size_m;
        if !(cell_m.is_finite() && cell_m > 0.0 && cell_m <= MAX_CELL_M) {
            return Err(FieldError::new(
                "cell_size_m",
                format!("must be in (0, {MAX_CELL_M}] m, got {cell_m}"),
            ));
        }
        let (rows, cols, elevation_m) = grid("elevation_m", self.elevation_m, None)?;
        if let Some(i) = elevation_m
            .iter()
            .position(|z| !(z.is_finite() && z.abs() <= MAX_ELEVATION_M))
        {
            return Err(FieldError::new(
                format!("elevation_m[{}][{}]", i / cols, i % cols),
                format!("must be a finite height within {MAX_ELEVATION_M} m of the datum"),
            ));
        }
        let terrain = parse_layers(self.terrain, rows, cols)?;
        Ok(TerrainMap {
            name,
            description,
            origin_x: self.origin_x,
            origin_y: self.origin_y,
            cell_m,
            rows,
            cols,
            elevation_m,
            terrain,
        })
    }
}

/// A rectangular grid of rows, within the map limits (and of `shape` when
/// given), flattened row by row.
fn grid(
    field: &str,
    rows: Vec<Vec<f64>>,
    shape: Option<(usize, usize)>,
) -> Result<(usize, usize, Vec<f64>), FieldError> {
    let n = rows.len();
    let m = rows.first().map_or(0, Vec::len);
    let within = |k: usize| (MIN_MAP_SIDE..=MAX_MAP_SIDE).contains(&k);
    if !(within(n) && within(m)) {
        return Err(FieldError::new(
            field,
            format!("a map has {MIN_MAP_SIDE} to {MAX_MAP_SIDE} rows and columns, got {n} x {m}"),
        ));
    }
    if let Some((r, c)) = shape.filter(|s| *s != (n, m)) {
        return Err(FieldError::new(
            field,
            format!("must be {r} x {c} like the elevation, got {n} x {m}"),
        ));
    }
    if let Some(i) = rows.iter().position(|r| r.len() != m) {
        return Err(FieldError::new(
            format!("{field}[{i}]"),
            format!("every row has {m} cells, this one {}", rows[i].len()),
        ));
    }
    Ok((n, m, rows.into_iter().flatten().collect()))
}

fn parse_layers(
    drafts: Vec<TerrainLayerDraft>,
    rows: usize,
    cols: usize,
) -> Result<Vec<TerrainLayer>, FieldError> {
    if drafts.len() > MAX_TERRAIN_CHOICES {
        return Err(FieldError::new(
            "terrain",
            format!(
                "at most {MAX_TERRAIN_CHOICES} terrains, got {}",
                drafts.len()
            ),
        ));
    }
    let mut layers: Vec<TerrainLayer> = Vec::with_capacity(drafts.len());
    for (i, d) in drafts.into_iter().enumerate() {
        let at = format!("terrain[{i}]");
        let terrain = match d.domain {
            Some(name) => MapTerrain::Domain(DomainName::parse(&format!("{at}.domain"), &name)?),
            None => MapTerrain::Mission,
        };
        if layers.iter().any(|l| l.terrain == terrain) {
            return Err(FieldError::new(at, "names a terrain another layer names"));
        }
        let field = format!("{at}.probability");
        let (_, _, probability) = grid(&field, d.probability, Some((rows, cols)))?;
        if let Some(k) = probability
            .iter()
            .position(|p| !(p.is_finite() && (0.0..=1.0).contains(p)))
        {
            return Err(FieldError::new(
                format!("{field}[{}][{}]", k / cols, k % cols),
                "must be a probability in [0, 1]",
            ));
        }
        layers.push(TerrainLayer {
            terrain,
            probability,
        });
    }
    if !layers.is_empty() {
        for k in 0..rows * cols {
            let total: f64 = layers.iter().map(|l| l.probability[k]).sum();
            if (total - 1.0).abs() > PROBABILITY_SUM_TOLERANCE {
                return Err(FieldError::new(
                    "terrain",
                    format!(
                        "the probabilities of cell [{}][{}] sum to {total}, not 1",
                        k / cols,
                        k % cols
                    ),
                ));
            }
        }
    }
    Ok(layers)
}

/// Parses an ESRI ASCII grid (`ncols`, `nrows`, `xllcorner` or
/// `xllcenter`, `yllcorner` or `yllcenter`, `cellsize`, an optional
/// `NODATA_value`, then the rows from the top) into a draft of heights.
pub fn parse_esri_ascii(text: &str) -> Result<MapDraft, FieldError> {
    let mut tokens = text.split_ascii_whitespace().peekable();
    let mut header = std::collections::BTreeMap::new();
    while let Some(key) = tokens
        .peek()
        .filter(|t| t.starts_with(|c: char| c.is_ascii_alphabetic()))
    {
        let key = key.to_ascii_lowercase();
        tokens.next();
        let value = tokens
            .next()
            .and_then(|v| v.parse::<f64>().ok())
            .ok_or_else(|| FieldError::new(&key, "needs a number after it"))?;
        header.insert(key, value);
    }
    let need = |k: &str| {
        header
            .get(k)
            .copied()
            .ok_or_else(|| FieldError::new(k, "is missing from the grid's header"))
    };
    let count = |k: &str| -> Result<usize, FieldError> {
        let v = need(k)?;
        if v.fract() == 0.0 && (MIN_MAP_SIDE as f64..=MAX_MAP_SIDE as f64).contains(&v) {
            Ok(v as usize)
        } else {
            Err(FieldError::new(
                k,
                format!("must be a whole number from {MIN_MAP_SIDE} to {MAX_MAP_SIDE}, got {v}"),
            ))
        }
    };
    let (cols, rows, cell) = (count("ncols")?, count("nrows")?, need("cellsize")?);
    // A centre registration names the lower-left cell's centre.
    let half = |corner: &str, center: &str| match (header.get(corner), header.get(center)) {
        (Some(v), _) => Ok(*v),
        (None, Some(v)) => Ok(v - 0.5 * cell),
        (None, None) => Err(FieldError::new(corner, "is missing from the grid's header")),
    };
    let (x_ll, y_ll) = (
        half("xllcorner", "xllcenter")?,
        half("yllcorner", "yllcenter")?,
    );
    let nodata = header.get("nodata_value").copied();
    let mut elevation = vec![Vec::with_capacity(cols); rows];
    for (r, row) in elevation.iter_mut().enumerate() {
        for c in 0..cols {
            let at = || format!("row {r} column {c}");
            let v = tokens
                .next()
                .ok_or_else(|| FieldError::new("elevation_m", format!("ends before {}", at())))?
                .parse::<f64>()
                .map_err(|_| FieldError::new("elevation_m", format!("{} is not a number", at())))?;
            if nodata == Some(v) {
                return Err(FieldError::new(
                    "elevation_m",
                    format!("{} has no data: a map gives every cell a height", at()),
                ));
            }
            row.push(v);
        }
    }
    if tokens.next().is_some() {
        return Err(FieldError::new(
            "elevation_m",
            format!("holds more than the {rows} x {cols} cells its header declares"),
        ));
    }
    Ok(MapDraft {
        description: None,
        origin_x: x_ll,
        origin_y: y_ll + rows as f64 * cell,
        cell_size_m: cell,
        elevation_m: elevation,
        terrain: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn name() -> MapName {
        MapName::parse("name", "hill").unwrap()
    }

    fn draft() -> MapDraft {
        MapDraft {
            origin_x: 100.0,
            origin_y: 50.0,
            cell_size_m: 2.0,
            elevation_m: vec![vec![0.0, 1.0, 2.0], vec![0.5, 1.5, 2.5]],
            ..MapDraft::default()
        }
    }

    #[test]
    fn a_map_places_points_in_cells_north_up() {
        let map = draft().parse(name()).unwrap();
        assert_eq!((map.rows, map.cols), (2, 3));
        assert_eq!(map.cell_at(100.1, 49.9), Some((0, 0)));
        assert_eq!(map.cell_at(105.9, 46.1), Some((1, 2)));
        assert_eq!(map.cell_at(99.9, 49.0), None);
        assert_eq!(map.cell_at(101.0, 45.9), None);
        assert_eq!(map.centre(1, 2), (105.0, 47.0));
    }

    #[test]
    fn bad_maps_are_refused_naming_the_field() {
        let mut ragged = draft();
        ragged.elevation_m[1].pop();
        assert_eq!(ragged.parse(name()).unwrap_err().field, "elevation_m[1]");
        let mut flat_cell = draft();
        flat_cell.cell_size_m = 0.0;
        assert_eq!(flat_cell.parse(name()).unwrap_err().field, "cell_size_m");
        let mut high = draft();
        high.elevation_m[0][2] = 1e9;
        assert_eq!(high.parse(name()).unwrap_err().field, "elevation_m[0][2]");
        let mut layers = draft();
        layers.terrain = vec![
            TerrainLayerDraft {
                domain: Some("gravel".into()),
                probability: vec![vec![0.5; 3]; 2],
            },
            TerrainLayerDraft {
                domain: None,
                probability: vec![vec![0.5, 0.5, 0.4], vec![0.5; 3]],
            },
        ];
        let e = layers.parse(name()).unwrap_err();
        assert_eq!(e.field, "terrain");
        assert!(e.reason.contains("[0][2]"), "{e}");
        let mut one_row = draft();
        one_row.elevation_m.truncate(1);
        assert_eq!(one_row.parse(name()).unwrap_err().field, "elevation_m");
    }

    #[test]
    fn an_esri_grid_reads_with_its_lower_left_corner_or_centre() {
        let text = "ncols 3\nnrows 2\nxllcorner 100\nyllcorner 46\ncellsize 2\nNODATA_value -9999\n0 1 2\n0.5 1.5 2.5\n";
        let parsed = parse_esri_ascii(text).unwrap().parse(name()).unwrap();
        assert_eq!(parsed, draft().parse(name()).unwrap());
        let centred = text
            .replace("xllcorner 100", "xllcenter 101")
            .replace("yllcorner 46", "yllcenter 47");
        assert_eq!(
            parse_esri_ascii(&centred).unwrap().parse(name()).unwrap(),
            parsed
        );
        let holed = text.replace("1.5", "-9999");
        assert!(
            parse_esri_ascii(&holed)
                .unwrap_err()
                .reason
                .contains("row 1 column 1")
        );
        let short = text.replace(" 2.5", "");
        assert!(parse_esri_ascii(&short).is_err());
    }
}
