//! Traverse samples (method.md §1) as users hand them to travd: validated
//! records, the CSV format, and the selection of a training set for one
//! index and one domain.

pub mod csv;
pub mod selection;

use std::ops::RangeInclusive;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Pitch a sample may have, degrees.
pub const PITCH_RANGE: RangeInclusive<f64> = -90.0..=90.0;
/// Roll a sample may have, degrees.
pub const ROLL_RANGE: RangeInclusive<f64> = -90.0..=90.0;
/// Roughness (a plane fit's residual) a sample may have, metres: never
/// negative, and a metre is beyond any window a wheeled rover drives.
pub const ROUGHNESS_RANGE: RangeInclusive<f64> = 0.0..=1.0;
/// Slip ratio a sample may have: 1 is a wheel spinning in place, below 0
/// a wheel skidding downhill; past these is a unit or sign error.
pub const SLIP_RANGE: RangeInclusive<f64> = -1.0..=1.5;
/// Electric power a sample may have, W: negative is regeneration, and a
/// megawatt is beyond the largest forestry or mining machine (power
/// logged in mW would pass it).
pub const POWER_RANGE: RangeInclusive<f64> = -100_000.0..=1_000_000.0;

/// Each numeric field's physically plausible range, declared once: what
/// intake checks and what the README and the API document list.
pub const FIELD_RANGES: [(&str, RangeInclusive<f64>); 5] = [
    ("pitch_deg", PITCH_RANGE),
    ("roll_deg", ROLL_RANGE),
    ("roughness_m", ROUGHNESS_RANGE),
    ("slip", SLIP_RANGE),
    ("power_w", POWER_RANGE),
];

/// A traversability index: each is a separate model.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Index {
    /// Longitudinal slip ratio (dimensionless).
    Slip,
    /// Total actuator electric power (W).
    Power,
}

impl Index {
    /// Every index, in order.
    pub const ALL: [Index; 2] = [Index::Slip, Index::Power];

    /// Parses `slip` or `power`.
    pub fn parse(s: &str) -> Result<Self, SampleError> {
        match s {
            "slip" => Ok(Self::Slip),
            "power" => Ok(Self::Power),
            other => Err(SampleError::UnknownIndex(other.to_string())),
        }
    }

    /// Name used in files and APIs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Slip => "slip",
            Self::Power => "power",
        }
    }

    /// The kernel travd fits for this index: SE for slip; for power a line
    /// and a smooth departure from it (`linear_se`, method.md §2.1), which
    /// held leave-one-surface-out power coverage at 0.967 where the
    /// paper's line gave 0.924 (docs/evaluation.md, "Leave one surface out").
    pub fn default_kernel(self) -> travd_engine::kernels::kernel::KernelKind {
        match self {
            Self::Slip => travd_engine::kernels::kernel::KernelKind::SquaredExponential,
            Self::Power => travd_engine::kernels::kernel::KernelKind::LinearSe,
        }
    }

    /// The paper's kernel for this index: SE for slip, linear for power
    /// (what evaluations 1-5 reproduce).
    pub fn paper_kernel(self) -> travd_engine::kernels::kernel::KernelKind {
        match self {
            Self::Slip => travd_engine::kernels::kernel::KernelKind::SquaredExponential,
            Self::Power => travd_engine::kernels::kernel::KernelKind::Linear,
        }
    }
}

/// A terrain feature usable as model input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Feature {
    /// Terrain pitch in degrees (always available).
    PitchDeg,
    /// Terrain roll in degrees.
    RollDeg,
    /// Plane-fit residual in metres.
    RoughnessM,
}

impl Feature {
    /// Parses a column name.
    pub fn parse(s: &str) -> Result<Self, SampleError> {
        match s {
            "pitch_deg" => Ok(Self::PitchDeg),
            "roll_deg" => Ok(Self::RollDeg),
            "roughness_m" => Ok(Self::RoughnessM),
            other => Err(SampleError::UnknownFeature(other.to_string())),
        }
    }

    /// Column name.
    pub fn name(self) -> &'static str {
        match self {
            Self::PitchDeg => "pitch_deg",
            Self::RollDeg => "roll_deg",
            Self::RoughnessM => "roughness_m",
        }
    }
}

/// One 1-second traverse window, or an artificial anchor. Unknown fields
/// are refused: a misspelt `slipp` must not pass as "not measured".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Sample {
    /// Surface domain label (may be left out where the URL names it).
    #[serde(default)]
    pub domain: String,
    /// Terrain pitch, degrees.
    pub pitch_deg: f64,
    /// Terrain roll, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_deg: Option<f64>,
    /// Roughness, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roughness_m: Option<f64>,
    /// Slip ratio.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slip: Option<f64>,
    /// Power, W.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub power_w: Option<f64>,
    /// Artificial anchor point (method.md §1), never a measurement.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub anchor: bool,
    /// Rover that drove it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rover: Option<String>,
    /// Time stamp (provenance only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<crate::domain::time::SampleTime>)]
    pub time: Option<String>,
}

impl Sample {
    /// A measured sample of `domain` at `pitch_deg` with nothing else
    /// recorded yet (set `slip` or `power_w` before it validates).
    pub fn at(domain: &str, pitch_deg: f64) -> Self {
        Self {
            domain: domain.to_string(),
            pitch_deg,
            roll_deg: None,
            roughness_m: None,
            slip: None,
            power_w: None,
            anchor: false,
            rover: None,
            time: None,
        }
    }

    /// The value of `feature`, if recorded.
    pub fn feature(&self, feature: Feature) -> Option<f64> {
        match feature {
            Feature::PitchDeg => Some(self.pitch_deg),
            Feature::RollDeg => self.roll_deg,
            Feature::RoughnessM => self.roughness_m,
        }
    }

    /// The value of `index`, if recorded.
    pub fn value(&self, index: Index) -> Option<f64> {
        match index {
            Index::Slip => self.slip,
            Index::Power => self.power_w,
        }
    }

    /// Checks the sample's own consistency (finite numbers, a domain label).
    pub fn validate(&self) -> Result<(), SampleError> {
        if self.domain.trim().is_empty() {
            return Err(SampleError::Invalid("domain is empty".into()));
        }
        self.validate_values()
    }

    /// Checks the numbers alone (finite, within [`FIELD_RANGES`], a
    /// measurement):
    /// what a file can be checked for before its owner labels it.
    pub fn validate_values(&self) -> Result<(), SampleError> {
        match self.value_error() {
            Some((field, reason)) => Err(SampleError::Invalid(format!("{field}: {reason}"))),
            None => Ok(()),
        }
    }

    /// The first of the sample's numbers that is wrong, as its field and
    /// what is wrong with it; `None` when they are all fine. The one
    /// definition of a valid sample's values, for files and batches alike.
    pub fn value_error(&self) -> Option<(&'static str, String)> {
        let numbers = [
            ("pitch_deg", Some(self.pitch_deg)),
            ("roll_deg", self.roll_deg),
            ("roughness_m", self.roughness_m),
            ("slip", self.slip),
            ("power_w", self.power_w),
        ];
        if let Some((name, v)) = numbers
            .into_iter()
            .find_map(|(name, v)| v.filter(|v| !v.is_finite()).map(|v| (name, v)))
        {
            return Some((name, format!("is not finite ({v})")));
        }
        if let Some((name, v, range)) =
            numbers
                .into_iter()
                .zip(FIELD_RANGES)
                .find_map(|((name, v), (_, range))| {
                    v.filter(|v| !range.contains(v)).map(|v| (name, v, range))
                })
        {
            let reason = format!("{v} is outside [{}, {}]", range.start(), range.end());
            return Some((name, reason));
        }
        if self.slip.is_none() && self.power_w.is_none() {
            return Some(("slip", "neither slip nor power_w is given".into()));
        }
        None
    }
}

/// Why samples were refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SampleError {
    /// A CSV line could not be read.
    #[error("line {line}: {reason}")]
    Csv {
        /// 1-based line number in the file.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A sample is inconsistent.
    #[error("invalid sample: {0}")]
    Invalid(String),
    /// The document holds more rows than the reader takes; reading stopped
    /// at the first row past the limit.
    #[error("line {line}: more than {max} samples: split the batch")]
    TooMany {
        /// The line of the first row past the limit.
        line: usize,
        /// The most rows read.
        max: usize,
    },
    /// Unknown index name.
    #[error("unknown index {0:?} (known: slip, power)")]
    UnknownIndex(String),
    /// Unknown feature name.
    #[error("unknown feature {0:?} (known: pitch_deg, roll_deg, roughness_m)")]
    UnknownFeature(String),
    /// A selection found nothing.
    #[error("no samples: {0}")]
    NoSamples(String),
    /// The engine refused the selected data.
    #[error(transparent)]
    Engine(#[from] travd_engine::base::error::EngineError),
}
