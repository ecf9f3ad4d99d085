//! A sample's time stamp: RFC 3339 or Unix seconds on the wire, one
//! normalised form (RFC 3339 in UTC) in the store and in every answer.

use serde::Serialize;

use super::field::FieldError;

/// A time stamp in UTC, kept as its canonical RFC 3339 text
/// (`2026-12-16T05:57:22.5Z`): whole seconds plus the fraction given,
/// without trailing zeros.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(transparent)]
pub struct SampleTime(String);

const FORMS: &str =
    "RFC 3339 (2026-12-16T05:57:22Z, with an offset or Z) or Unix seconds (1797400642.5)";

/// What [`SampleTime::parse`] takes, as a regular expression for API
/// documents (a test checks the two agree): Unix seconds of at most 11
/// digits, or an RFC 3339 date-time of a real date in the written years
/// 1970-9999 (29 February only in leap years).
pub const TIME_PATTERN: &str = concat!(
    "^([0-9]{1,11}(\\.[0-9]{0,9})?",
    "|(((19[7-9][0-9]|[2-9][0-9]{3})-",
    "((0[13578]|1[02])-(0[1-9]|[12][0-9]|3[01])|(0[469]|11)-(0[1-9]|[12][0-9]|30)|02-(0[1-9]|1[0-9]|2[0-8]))",
    "|(19(7[26]|8[048]|9[26])|[2-9][0-9](0[48]|[2468][048]|[13579][26])|([2468][048]|[3579][26])00)-02-29)",
    "[Tt ]([01][0-9]|2[0-3]):[0-5][0-9]:[0-5][0-9](\\.[0-9]{1,9})?([Zz]|[+-][0-9]{2}:[0-9]{2})))$"
);

impl utoipa::PartialSchema for SampleTime {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        utoipa::openapi::ObjectBuilder::new()
            .schema_type(utoipa::openapi::Type::String)
            .pattern(Some(TIME_PATTERN))
            .description(Some(
                "RFC 3339 (with Z or an offset) or Unix seconds; stored and answered as RFC 3339 in UTC (2026-12-16T05:57:22.5Z).",
            ))
            .into()
    }
}

impl utoipa::ToSchema for SampleTime {}

impl SampleTime {
    /// Parses RFC 3339 or (non-negative, decimal) Unix seconds, exactly as
    /// sent (a CSV cell is trimmed before). The year range applies to the
    /// year written, so the rule is one a schema can state.
    pub fn parse(field: &str, s: &str) -> Result<Self, FieldError> {
        let bad = |why: &str| FieldError::new(field, format!("{s:?} {why}; expected {FORMS}"));
        let (seconds, fraction) = if s.bytes().all(|b| b.is_ascii_digit() || b == b'.') {
            unix_seconds(s).ok_or_else(|| bad("is not a number of seconds"))?
        } else {
            if !s
                .get(..4)
                .and_then(|y| y.parse::<i64>().ok())
                .is_some_and(|y| (1970..=9999).contains(&y))
            {
                return Err(bad("is outside the years 1970-9999"));
            }
            rfc3339(s).map_err(bad)?
        };
        let days = seconds.div_euclid(86_400);
        let (y, m, d) = civil_from_days(days);
        let secs = seconds.rem_euclid(86_400);
        let fraction = fraction.trim_end_matches('0');
        let dot = if fraction.is_empty() { "" } else { "." };
        Ok(Self(format!(
            "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}{dot}{fraction}Z",
            secs / 3600,
            secs / 60 % 60,
            secs % 60
        )))
    }

    /// The canonical text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Seconds since the Unix epoch, with the fraction written.
    pub fn unix_seconds(&self) -> f64 {
        // The canonical text is RFC 3339 in UTC, which parse wrote itself.
        rfc3339(&self.0).map_or(0.0, |(whole, fraction)| {
            let fraction = format!("0.{fraction}").parse::<f64>().unwrap_or(0.0);
            whole as f64 + fraction
        })
    }

    /// The time `seconds` after the Unix epoch, to the millisecond (the
    /// service's own clock readings; 0 for anything before the epoch).
    pub fn from_unix(seconds: f64) -> Self {
        let seconds = if seconds.is_finite() {
            seconds.max(0.0)
        } else {
            0.0
        };
        Self::parse("time", &format!("{seconds:.3}"))
            .unwrap_or_else(|_| Self("1970-01-01T00:00:00Z".into()))
    }
}

/// Serialises Unix seconds as RFC 3339 in UTC: JSON answers carry times a
/// person can read, while the store and gRPC (`*_unix_s`) keep numbers.
pub fn unix_as_rfc3339<S: serde::Serializer>(seconds: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(SampleTime::from_unix(*seconds).as_str())
}

/// [`unix_as_rfc3339`] for an optional time (skip `None` at the field).
pub fn option_unix_as_rfc3339<S: serde::Serializer>(
    seconds: &Option<f64>,
    s: S,
) -> Result<S::Ok, S::Error> {
    match seconds {
        Some(t) => unix_as_rfc3339(t, s),
        None => s.serialize_none(),
    }
}

/// Whole seconds and the fraction's digits of `123.45`.
fn unix_seconds(s: &str) -> Option<(i64, &str)> {
    let (whole, fraction) = s.split_once('.').unwrap_or((s, ""));
    if whole.is_empty() || whole.len() > 11 || fraction.contains('.') || fraction.len() > 9 {
        return None;
    }
    Some((whole.parse().ok()?, fraction))
}

fn digits(s: &str, at: usize, n: usize) -> Result<i64, &'static str> {
    s.get(at..at + n)
        .filter(|d| d.bytes().all(|b| b.is_ascii_digit()))
        .and_then(|d| d.parse().ok())
        .ok_or("is not RFC 3339")
}

/// Seconds since the epoch (UTC) and the fraction's digits of an RFC 3339
/// date-time.
fn rfc3339(s: &str) -> Result<(i64, &str), &'static str> {
    let sep = |at: usize, allowed: &[u8]| {
        s.as_bytes()
            .get(at)
            .filter(|b| allowed.contains(b))
            .map(|_| ())
            .ok_or("is not RFC 3339")
    };
    let (y, mo, d) = (digits(s, 0, 4)?, digits(s, 5, 2)?, digits(s, 8, 2)?);
    sep(4, b"-")?;
    sep(7, b"-")?;
    sep(10, b"Tt ")?;
    let (h, mi, se) = (digits(s, 11, 2)?, digits(s, 14, 2)?, digits(s, 17, 2)?);
    sep(13, b":")?;
    sep(16, b":")?;
    let mut rest = &s[19..];
    let mut fraction = "";
    if let Some(after) = rest.strip_prefix('.') {
        let n = after.bytes().take_while(u8::is_ascii_digit).count();
        if n == 0 || n > 9 {
            return Err("has a fraction of seconds of 1-9 digits expected");
        }
        (fraction, rest) = after.split_at(n);
    }
    let offset = match rest {
        "Z" | "z" => 0,
        _ if rest.len() == 6
            && matches!(rest.as_bytes()[0], b'+' | b'-')
            && rest.as_bytes()[3] == b':' =>
        {
            let minutes = digits(rest, 1, 2)? * 60 + digits(rest, 4, 2)?;
            if rest.starts_with('-') {
                -minutes
            } else {
                minutes
            }
        }
        _ => return Err("lacks its UTC offset (Z or +HH:MM)"),
    };
    let days_in_month = match mo {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        2 => 28,
        _ => return Err("has no such month"),
    };
    if !(1..=days_in_month).contains(&d) || h > 23 || mi > 59 || se > 59 {
        return Err("is not a real date and time");
    }
    let seconds = days_from_civil(y, mo, d) * 86_400 + h * 3600 + mi * 60 + se - offset * 60;
    Ok((seconds, fraction))
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's
/// algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * ((m + 9) % 12) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The date of a day count since 1970-01-01 (inverse of [`days_from_civil`]).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (
        if m <= 2 {
            yoe + era * 400 + 1
        } else {
            yoe + era * 400
        },
        m,
        d,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: &str) -> String {
        SampleTime::parse("time", s).unwrap().0
    }

    #[test]
    fn clock_readings_become_rfc3339_to_the_millisecond() {
        assert_eq!(
            SampleTime::from_unix(1_797_400_642.5).as_str(),
            "2026-12-16T05:57:22.5Z"
        );
        assert_eq!(
            SampleTime::from_unix(1_797_400_642.0).as_str(),
            "2026-12-16T05:57:22Z"
        );
        assert_eq!(
            SampleTime::from_unix(0.0012).as_str(),
            "1970-01-01T00:00:00.001Z"
        );
        assert_eq!(SampleTime::from_unix(-5.0).as_str(), "1970-01-01T00:00:00Z");
        assert_eq!(
            SampleTime::from_unix(f64::NAN).as_str(),
            "1970-01-01T00:00:00Z"
        );
    }

    #[test]
    fn a_time_reads_back_as_the_unix_seconds_it_names() {
        let seconds = |s: &str| SampleTime::parse("time", s).unwrap().unix_seconds();
        // 1797814800 s = 2026-12-21T01:00:00Z (date -u -d @1797814800).
        assert_eq!(seconds("2026-12-21T01:00:00Z"), 1_797_814_800.0);
        assert_eq!(seconds("2026-12-21T03:00:00.25+02:00"), 1_797_814_800.25);
        assert_eq!(seconds("1797814800.5"), 1_797_814_800.5);
        assert_eq!(seconds("2000-01-01T00:00:00Z"), 946_684_800.0);
    }

    #[test]
    fn both_forms_normalise_to_utc_rfc3339() {
        // 1797400642 s = 2026-12-16T05:57:22Z (date -u -d @1797400642).
        assert_eq!(t("1797400642"), "2026-12-16T05:57:22Z");
        assert_eq!(t("1797400642.50"), "2026-12-16T05:57:22.5Z");
        assert_eq!(t("2026-12-16T07:57:22.500+02:00"), "2026-12-16T05:57:22.5Z");
        assert_eq!(t("2026-12-16 05:57:22z"), "2026-12-16T05:57:22Z");
        assert_eq!(t("2024-02-29T23:30:00-01:00"), "2024-03-01T00:30:00Z");
        assert_eq!(t("0"), "1970-01-01T00:00:00Z");
    }

    #[test]
    fn malformed_or_impossible_times_are_refused_naming_the_field() {
        for bad in [
            "",
            "yesterday",
            "2026-13-01T00:00:00Z",
            "2025-02-29T00:00:00Z",
            "2026-12-16T24:00:00Z",
            "2026-12-16T05:57:22",
            "2026-12-16T05:57:22.Z",
            "1.2.3",
            "-5",
            "1e9",
        ] {
            let e = SampleTime::parse("samples[2].time", bad).unwrap_err();
            assert_eq!(e.field, "samples[2].time", "{bad:?}");
        }
    }
}
