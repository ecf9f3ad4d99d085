//! The sample CSV format: header `pitch_deg` with `slip` and/or `power_w`,
//! plus optional `domain`, `roll_deg`, `roughness_m`, `anchor`, `rover`,
//! `time`, in any order. A column the format does not know is refused,
//! naming the known column it is nearest to (a misspelt `powr_w` would
//! otherwise pass as "power not measured"); an empty slip or power cell
//! means "not measured"; an empty or missing domain is the owner's (the
//! domain or mission the file is posted to). A malformed row is an error
//! naming its line.

use super::{Sample, SampleError};

const REQUIRED: [&str; 1] = ["pitch_deg"];

/// Every column of the format, in the order [`write_samples`] writes them.
pub const COLUMNS: [&str; 9] = [
    "domain",
    "pitch_deg",
    "roll_deg",
    "roughness_m",
    "slip",
    "power_w",
    "anchor",
    "rover",
    "time",
];

/// Why a header column is not one of [`COLUMNS`], with the known column
/// it most likely meant: the nearest by edit distance, if it is within a
/// third of the longer name's length.
fn unknown_column(name: &str) -> String {
    let (nearest, distance) = COLUMNS
        .iter()
        .map(|known| (*known, edit_distance(name, known)))
        .min_by_key(|(_, d)| *d)
        .unwrap_or(("", usize::MAX));
    if distance.saturating_mul(3) <= name.len().max(nearest.len()) {
        format!("unknown column `{name}`; did you mean `{nearest}`?")
    } else {
        format!("unknown column `{name}` (known: {})", COLUMNS.join(", "))
    }
}

/// Levenshtein distance between two names, counted in characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut previous: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut current = Vec::with_capacity(b.len() + 1);
        current.push(i + 1);
        for (j, cb) in b.iter().enumerate() {
            let substitute = previous[j] + usize::from(ca != *cb);
            current.push(substitute.min(previous[j + 1] + 1).min(current[j] + 1));
        }
        previous = current;
    }
    previous[b.len()]
}

/// Splits one CSV record, honouring double quotes (`""` inside quotes is a quote).
fn split_record(line: &str) -> Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                field.push('"');
                chars.next();
            }
            (true, '"') => quoted = false,
            (false, '"') if field.is_empty() => quoted = true,
            (false, ',') => fields.push(std::mem::take(&mut field)),
            (_, c) => field.push(c),
        }
    }
    if quoted {
        return Err("unterminated quoted field".into());
    }
    fields.push(field);
    Ok(fields)
}

/// Where each column of the format is in one document's header.
struct Columns {
    width: usize,
    domain: Option<usize>,
    pitch: Option<usize>,
    roll: Option<usize>,
    rough: Option<usize>,
    slip: Option<usize>,
    power: Option<usize>,
    anchor: Option<usize>,
    rover: Option<usize>,
    time: Option<usize>,
}

impl Columns {
    /// Reads the header on line `line`, refusing one without the required
    /// columns.
    fn parse(line: usize, header: &str) -> Result<Self, SampleError> {
        let err = |reason: String| SampleError::Csv { line, reason };
        let names: Vec<String> = split_record(header.trim_start_matches('\u{feff}'))
            .map_err(err)?
            .into_iter()
            .map(|n| n.trim().to_string())
            .collect();
        if let Some(unknown) = names.iter().find(|n| !COLUMNS.contains(&n.as_str())) {
            return Err(err(unknown_column(unknown)));
        }
        if let Some((i, repeated)) = names
            .iter()
            .enumerate()
            .find(|&(i, n)| names[..i].contains(n))
        {
            let first = names.iter().position(|n| n == repeated).unwrap_or(0);
            return Err(err(format!(
                "column `{repeated}` appears twice (columns {} and {})",
                first + 1,
                i + 1
            )));
        }
        let col = |name: &str| names.iter().position(|n| n == name);
        if let Some(required) = REQUIRED.iter().find(|r| col(r).is_none()) {
            return Err(err(format!(
                "header lacks required column {required:?} (needs {})",
                REQUIRED.join(",")
            )));
        }
        if col("slip").is_none() && col("power_w").is_none() {
            return Err(err("header has neither a slip nor a power_w column".into()));
        }
        Ok(Self {
            width: names.len(),
            domain: col("domain"),
            pitch: col("pitch_deg"),
            roll: col("roll_deg"),
            rough: col("roughness_m"),
            slip: col("slip"),
            power: col("power_w"),
            anchor: col("anchor"),
            rover: col("rover"),
            time: col("time"),
        })
    }

    /// The sample on line `line_no`.
    fn sample(&self, line_no: usize, line: &str) -> Result<Sample, SampleError> {
        let err = |reason: String| SampleError::Csv {
            line: line_no,
            reason,
        };
        let fields = split_record(line.trim_end_matches('\r')).map_err(err)?;
        if fields.len() != self.width {
            return Err(err(format!(
                "{} fields, header has {}",
                fields.len(),
                self.width
            )));
        }
        let cell = |c: Option<usize>| c.map(|c| fields[c].trim()).filter(|s| !s.is_empty());
        let number = |c: Option<usize>, name: &str| -> Result<Option<f64>, SampleError> {
            match cell(c) {
                None => Ok(None),
                Some(s) => match s.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(Some(v)),
                    _ => Err(err(format!("{name} {s:?} is not a finite number"))),
                },
            }
        };
        let sample = Sample {
            domain: cell(self.domain).unwrap_or_default().to_string(),
            pitch_deg: number(self.pitch, "pitch_deg")?
                .ok_or_else(|| err("pitch_deg is empty".into()))?,
            roll_deg: number(self.roll, "roll_deg")?,
            roughness_m: number(self.rough, "roughness_m")?,
            slip: number(self.slip, "slip")?,
            power_w: number(self.power, "power_w")?,
            anchor: match cell(self.anchor) {
                None | Some("0") | Some("false") => false,
                Some("1") | Some("true") => true,
                Some(s) => {
                    return Err(err(format!("anchor {s:?} is not one of 0, 1, true, false")));
                }
            },
            rover: cell(self.rover).map(str::to_string),
            time: cell(self.time).map(str::to_string),
        };
        sample.validate_values().map_err(|e| err(e.to_string()))?;
        Ok(sample)
    }
}

/// Parses a whole CSV document into samples, all or nothing.
pub fn parse_samples(text: &str) -> Result<Vec<Sample>, SampleError> {
    parse_samples_at_most(text, usize::MAX)
}

/// [`parse_samples`] that stops at the first row past `max` rows, so what
/// it holds is bounded by `max`, not by the document.
pub fn parse_samples_at_most(text: &str, max: usize) -> Result<Vec<Sample>, SampleError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (header_idx, header) = lines.next().ok_or(SampleError::Csv {
        line: 1,
        reason: "empty document: expected a header line".into(),
    })?;
    let columns = Columns::parse(header_idx + 1, header)?;
    let mut samples = Vec::new();
    for (i, line) in lines {
        if samples.len() == max {
            return Err(SampleError::TooMany { line: i + 1, max });
        }
        samples.push(columns.sample(i + 1, line)?);
    }
    Ok(samples)
}

/// The header line [`write_samples`] writes: every column of the format.
pub const CSV_HEADER: &str =
    "domain,pitch_deg,roll_deg,roughness_m,slip,power_w,anchor,rover,time\n";

/// Writes samples as CSV with every column of the format.
pub fn write_samples(samples: &[Sample]) -> String {
    let mut s = String::from(CSV_HEADER);
    s.push_str(&write_rows(samples));
    s
}

/// The CSV rows of `samples`, without the header (for a CSV written in
/// pages).
pub fn write_rows(samples: &[Sample]) -> String {
    let mut s = String::new();
    let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
    let text = |v: &Option<String>| v.as_deref().map(quote).unwrap_or_default();
    for x in samples {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{}\n",
            quote(&x.domain),
            x.pitch_deg,
            opt(x.roll_deg),
            opt(x.roughness_m),
            opt(x.slip),
            opt(x.power_w),
            u8::from(x.anchor),
            text(&x.rover),
            text(&x.time)
        ));
    }
    s
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_required_and_optional_columns_in_any_order() {
        let text = "time,domain,pitch_deg,slip,power_w,rover\n\
                    t1,loose_sand,5.5,0.12,30.5,r1\n\
                    t2,\"sand, wet\",0,0,,\n";
        let s = parse_samples(text).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].domain, "loose_sand");
        assert_eq!(s[0].power_w, Some(30.5));
        assert_eq!(s[0].rover.as_deref(), Some("r1"));
        assert_eq!(s[1].domain, "sand, wet");
        assert_eq!(s[1].power_w, None);
        assert_eq!(s[1].time.as_deref(), Some("t2"));
    }

    #[test]
    fn unknown_and_repeated_columns_are_refused_naming_the_nearest() {
        let refused = |header: &str| match parse_samples(&format!("{header}\n3,0.1,20\n")) {
            Err(SampleError::Csv { line: 1, reason }) => reason,
            other => panic!("{header}: {other:?}"),
        };
        assert_eq!(
            refused("pitch_deg,slip,powr_w"),
            "unknown column `powr_w`; did you mean `power_w`?"
        );
        assert_eq!(
            refused("pitch_deg,slip,power"),
            "unknown column `power`; did you mean `power_w`?"
        );
        assert_eq!(
            refused("pitch_deg,slip,tme"),
            "unknown column `tme`; did you mean `time`?"
        );
        assert_eq!(
            refused("pitch_deg,slip,colour"),
            "unknown column `colour` (known: domain, pitch_deg, roll_deg, roughness_m, \
             slip, power_w, anchor, rover, time)"
        );
        assert_eq!(
            refused("pitch_deg,slip,slip"),
            "column `slip` appears twice (columns 2 and 3)"
        );
        assert_eq!(CSV_HEADER.trim_end(), COLUMNS.join(","));
    }

    #[test]
    fn edit_distance_counts_insertions_deletions_and_substitutions() {
        assert_eq!(edit_distance("", ""), 0);
        assert_eq!(edit_distance("slip", "slip"), 0);
        assert_eq!(edit_distance("tme", "time"), 1);
        assert_eq!(edit_distance("power", "power_w"), 2);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "roll_deg"), 8);
    }

    #[test]
    fn malformed_rows_name_their_line() {
        let text = "domain,pitch_deg,slip,power_w\ngravel,3,0.1,20\ngravel,abc,0.1,20\n";
        assert_eq!(
            parse_samples(text).unwrap_err(),
            SampleError::Csv {
                line: 3,
                reason: "pitch_deg \"abc\" is not a finite number".into()
            }
        );
        let text = "domain,pitch_deg,slip,power_w\ngravel,3,0.1\n";
        assert!(matches!(
            parse_samples(text),
            Err(SampleError::Csv { line: 2, .. })
        ));
        let text = "domain,pitch_deg,slip,power_w\ngravel,3,NaN,1\n";
        assert!(matches!(
            parse_samples(text),
            Err(SampleError::Csv { line: 2, .. })
        ));
        let text = "domain,pitch_deg,slip\ngravel,3,0.1\n";
        assert_eq!(
            parse_samples(text).unwrap()[0].slip,
            Some(0.1),
            "power_w may be absent"
        );
        let text = "domain,pitch_deg,roll_deg\ngravel,3,0.1\n";
        assert!(matches!(
            parse_samples(text),
            Err(SampleError::Csv { line: 1, .. })
        ));
        let text = "domain,pitch_deg,slip,power_w\ngravel,3,,\n";
        assert!(matches!(
            parse_samples(text),
            Err(SampleError::Csv { line: 2, .. })
        ));
    }

    #[test]
    fn write_then_parse_round_trips() {
        let text = "domain,pitch_deg,slip,power_w,anchor,roll_deg\nbedrock,0,0,,1,\nbedrock,12.25,0.0625,41.5,0,1.5\n";
        let s = parse_samples(text).unwrap();
        assert!(s[0].anchor && !s[1].anchor);
        assert_eq!(parse_samples(&write_samples(&s)).unwrap(), s);
    }
}
