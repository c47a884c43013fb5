//! Why a pair is in the review, and the order of its tab.

/// Why a pair is reviewed; the recording orders its tabs by this.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Why {
    /// Rank `rank` (1 = highest) by the pair's mean sampling score `mean`.
    MostInteractive { rank: usize, mean: f64 },
    /// The `rank`-th of the pairs drawn at random (in pair order), mean sampling score `mean`.
    Random { rank: usize, mean: f64 },
    /// Every pair is reviewed; rank by mean sampling score.
    All { rank: usize, mean: f64 },
}

impl Why {
    /// Tab order: most interactive by rank, then random by rank (then all by rank).
    pub fn order(&self) -> (u8, usize) {
        match *self {
            Why::MostInteractive { rank, .. } => (0, rank),
            Why::Random { rank, .. } => (1, rank),
            Why::All { rank, .. } => (2, rank),
        }
    }

    /// The pair's mean sampling score.
    pub fn mean(&self) -> f64 {
        match *self {
            Why::MostInteractive { mean, .. }
            | Why::Random { mean, .. }
            | Why::All { mean, .. } => mean,
        }
    }

    /// The short tag that starts the pair's tab name: `#3`, `R3`, or `3`.
    pub fn tag(&self) -> String {
        match *self {
            Why::MostInteractive { rank, .. } => format!("#{rank}"),
            Why::Random { rank, .. } => format!("R{rank}"),
            Why::All { rank, .. } => format!("{rank}"),
        }
    }

    /// E.g. `most interactive #1 (mean 0.0964)`.
    pub fn describe(&self) -> String {
        match *self {
            Why::MostInteractive { rank, mean } => {
                format!("most interactive #{rank} (mean {mean:.4})")
            }
            Why::Random { rank, mean } => format!("random #{rank} (mean {mean:.4})"),
            Why::All { rank, mean } => format!("all pairs, #{rank} by mean (mean {mean:.4})"),
        }
    }
}
