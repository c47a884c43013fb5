//! Processed car-following pair tables (CSV): one long table with a pair-id column, or one pair
//! per file. Two public layouts are recognised from their headers; any other layout takes a
//! column mapping (`schemas/pair-table-mapping.md`).

mod read;

pub use read::read;

use std::collections::HashMap;
use std::path::Path;

use crate::pairs::{Pair, SourceSummary};
use crate::{Error, Result};

/// Where the position columns of a table sit on each vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PositionRef {
    /// x is the front bumper: gap = x_leader − x_follower − leader_length (NGSIM convention).
    #[default]
    Front,
    /// x is the rear bumper: gap = x_leader − x_follower − follower_length (highD convention).
    Rear,
}

/// Length unit of a table's positions, lengths, speeds and accelerations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LengthUnit {
    /// Metres (m, m/s, m/s²).
    #[default]
    M,
    /// International feet (ft, ft/s, ft/s²), converted with 1 ft = 0.3048 m.
    Ft,
}

impl LengthUnit {
    /// Metres per unit.
    pub fn to_m(self) -> f64 {
        match self {
            LengthUnit::M => 1.0,
            LengthUnit::Ft => 0.3048,
        }
    }
}

/// The canonical fields a mapping can name, in documentation order.
pub const FIELDS: [&str; 16] = [
    "pair",
    "recording",
    "follower_id",
    "leader_id",
    "t",
    "frame",
    "x_follower",
    "v_follower",
    "a_follower",
    "x_leader",
    "v_leader",
    "a_leader",
    "follower_length",
    "leader_length",
    "spacing",
    "dv",
];

/// Which source column holds each canonical field, plus the table's conventions.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ColumnMap {
    /// Canonical field (see [`FIELDS`], plus `lane`) → source column name.
    pub columns: HashMap<String, String>,
    /// Rate of the `frame` column when there is no `t` column, Hz.
    #[serde(default)]
    pub frame_rate_hz: Option<f64>,
    #[serde(default)]
    pub position_ref: PositionRef,
    #[serde(default)]
    pub length_unit: LengthUnit,
}

impl ColumnMap {
    fn col(&self, field: &str) -> Option<&str> {
        self.columns.get(field).map(String::as_str)
    }

    /// Reads a mapping file (JSON, see `schemas/pair-table-mapping.md`).
    pub fn from_file(path: &Path) -> Result<ColumnMap> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let m: ColumnMap = serde_json::from_str(&text)
            .map_err(|e| Error::input(path, format!("not a valid mapping file: {e}")))?;
        if let Some(msg) = m.problem() {
            return Err(Error::input(path, msg));
        }
        Ok(m)
    }

    /// Checks that the fields are known and the required ones are present
    /// ([`Error::Setting`] `map` when not).
    pub fn validate(&self) -> Result<()> {
        self.problem()
            .map_or(Ok(()), |m| Err(Error::setting("map", m)))
    }

    /// What is wrong with the mapping, if anything.
    fn problem(&self) -> Option<String> {
        for k in self.columns.keys() {
            if !FIELDS.contains(&k.as_str()) && k != "lane" {
                return Some(format!(
                    "unknown field `{k}` in the column mapping (known: {}, lane)",
                    FIELDS.join(", ")
                ));
            }
        }
        for req in ["v_follower", "v_leader", "a_follower"] {
            if self.col(req).is_none() {
                return Some(format!("the column mapping needs `{req}`"));
            }
        }
        if self.col("t").is_none() && (self.col("frame").is_none() || self.frame_rate_hz.is_none())
        {
            return Some(
                "the column mapping needs `t` (s), or `frame` with `frame_rate_hz`".into(),
            );
        }
        let positions = self.col("x_follower").is_some() && self.col("x_leader").is_some();
        if self.col("spacing").is_none() && !positions {
            return Some(
                "the column mapping needs `spacing`, or `x_follower` and `x_leader`".into(),
            );
        }
        None
    }
}

/// Known layouts, recognised from the header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// The highD pair cache of the Bayesian-IDM repository as a long CSV (5 Hz, 25 Hz frames).
    HighdPairsLong,
    /// One pair per file, `t,x_follower,v_follower,a_follower,x_leader,v_leader,a_leader,
    /// leader_length,spacing,dv` (NGSIM / OpenACC extracts).
    PairPerFile,
    /// Given by a user mapping.
    Mapped,
}

impl Layout {
    pub fn name(self) -> &'static str {
        match self {
            Layout::HighdPairsLong => "highd-pairs-long",
            Layout::PairPerFile => "pair-per-file",
            Layout::Mapped => "mapped",
        }
    }
}

const HIGHD_LONG: [&str; 14] = [
    "recording",
    "pair_No",
    "id_Foll",
    "frame",
    "precedingId",
    "xFoll",
    "vFoll",
    "aFoll",
    "lenFoll",
    "xLeader",
    "vLeader",
    "aLeader",
    "dv",
    "s",
];
const PER_FILE: [&str; 10] = [
    "t",
    "x_follower",
    "v_follower",
    "a_follower",
    "x_leader",
    "v_leader",
    "a_leader",
    "leader_length",
    "spacing",
    "dv",
];

/// Recognises a known layout from the header, with its column mapping.
pub fn detect(header: &[String]) -> Option<(Layout, ColumnMap)> {
    let has = |names: &[&str]| names.iter().all(|n| header.iter().any(|h| h == n));
    let map = |pairs: &[(&str, &str)]| -> HashMap<String, String> {
        pairs
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect()
    };
    if has(&HIGHD_LONG) {
        let columns = map(&[
            ("pair", "pair_No"),
            ("recording", "recording"),
            ("follower_id", "id_Foll"),
            ("leader_id", "precedingId"),
            ("frame", "frame"),
            ("x_follower", "xFoll"),
            ("v_follower", "vFoll"),
            ("a_follower", "aFoll"),
            ("follower_length", "lenFoll"),
            ("x_leader", "xLeader"),
            ("v_leader", "vLeader"),
            ("a_leader", "aLeader"),
            ("dv", "dv"),
            ("spacing", "s"),
        ]);
        return Some((
            Layout::HighdPairsLong,
            ColumnMap {
                columns,
                frame_rate_hz: Some(25.0),
                position_ref: PositionRef::Rear,
                length_unit: LengthUnit::M,
            },
        ));
    }
    if has(&PER_FILE) {
        let columns = PER_FILE
            .iter()
            .map(|c| (c.to_string(), c.to_string()))
            .collect();
        return Some((
            Layout::PairPerFile,
            ColumnMap {
                columns,
                frame_rate_hz: None,
                position_ref: PositionRef::Front,
                length_unit: LengthUnit::M,
            },
        ));
    }
    None
}

/// Whether `header` looks like a pair table this module can read without a mapping.
pub fn is_known_layout(header: &[String]) -> bool {
    detect(header).is_some()
}

/// Agreement of a file's own column with the value derived by cf-scan.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ColumnCheck {
    /// The file's column (canonical name).
    pub column: String,
    /// What it was compared with.
    pub derived_from: String,
    pub samples: usize,
    /// Largest absolute difference, in SI units.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub max_abs_diff: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub mean_abs_diff: f64,
    /// Samples whose difference exceeds the tolerance.
    pub over_tolerance: usize,
    /// Tolerance used, SI units.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub tolerance: f64,
}

impl ColumnCheck {
    fn new(column: &str, derived_from: &str, tol: f64) -> Self {
        ColumnCheck {
            column: column.into(),
            derived_from: derived_from.into(),
            samples: 0,
            max_abs_diff: 0.0,
            mean_abs_diff: 0.0,
            over_tolerance: 0,
            tolerance: tol,
        }
    }
    fn add(&mut self, file: f64, derived: f64) {
        let d = (file - derived).abs();
        if !d.is_finite() {
            return;
        }
        self.samples += 1;
        self.max_abs_diff = self.max_abs_diff.max(d);
        self.mean_abs_diff += d;
        if d > self.tolerance {
            self.over_tolerance += 1;
        }
    }
    fn finish(&mut self) {
        if self.samples > 0 {
            self.mean_abs_diff /= self.samples as f64;
        }
    }
    fn note(&self) -> String {
        format!(
            "{} vs {}: max |diff| {:.3e}, mean {:.3e}, {} of {} samples over {}",
            self.column,
            self.derived_from,
            self.max_abs_diff,
            self.mean_abs_diff,
            self.over_tolerance,
            self.samples,
            self.tolerance
        )
    }
}

/// Tolerances of the consistency checks: m/s for dv, m for spacing.
pub const DV_TOLERANCE: f64 = 0.01;
pub const SPACING_TOLERANCE: f64 = 0.05;

/// Everything read from one pair table.
#[derive(Debug, Clone)]
pub struct PairTableResult {
    pub pairs: Vec<Pair>,
    pub summary: SourceSummary,
    pub checks: Vec<ColumnCheck>,
}
