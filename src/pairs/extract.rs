//! Options of pair extraction, shared by every input format (highD, pair tables, fleet logs).

/// Which pair-extraction rules to apply to highD.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rules {
    /// The authors' corrected 2026 pipeline.
    #[default]
    Corrected,
    /// The published (2023) loader, its quirks included.
    Historical,
}

impl Rules {
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Rules::Corrected => "corrected",
            Rules::Historical => "historical",
        }
    }
}

/// Options of pair extraction shared by every input format.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExtractOptions {
    pub rules: Rules,
    /// Shortest pair kept, s.
    pub min_duration_s: f64,
    /// Vehicle classes kept as followers (lowercase, e.g. `car`, `truck`); empty = all.
    pub classes: Vec<String>,
    /// Output sample rate, Hz.
    pub rate_hz: f64,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        ExtractOptions {
            rules: Rules::Corrected,
            min_duration_s: 20.0,
            classes: Vec::new(),
            rate_hz: 5.0,
        }
    }
}
