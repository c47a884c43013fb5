//! The read stage: inputs → pairs, one input at a time (memory holds one input, not a dataset),
//! with the one rule for inputs that cannot be read.

use crate::ingest::pair_table::ColumnCheck;
use crate::ingest::{IngestOptions, Input, read_input};
use crate::pairs::{Pair, SourceSummary};
use crate::{Error, Result};

use super::Progress;

/// What to do with an input that cannot be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BadInput {
    /// A fleet holds the odd broken or unrelated log: a fleet log (MCAP) that cannot be read is
    /// recorded (see [`Outcome::Failed`]) and the others are read; any other input is an error.
    SkipFleetLogs,
    /// Every input that cannot be read is an error.
    Fail,
}

/// What reading one input gave.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// Read; its pairs went to the sink.
    Read {
        summary: SourceSummary,
        /// Consistency checks of the file's own dv/spacing columns (pair tables).
        checks: Vec<ColumnCheck>,
        /// Pairs handed to the sink.
        pairs: usize,
        /// Samples (frame-table rows) of those pairs.
        rows: usize,
    },
    /// Could not be read (only under [`BadInput::SkipFleetLogs`]): the error's message.
    Failed(String),
}

/// One input of a scan: its index in the whole run's resolved input list, its main file and what
/// reading it gave.
#[derive(Debug, Clone)]
pub struct InputRead {
    pub index: usize,
    pub path: String,
    pub outcome: Outcome,
}

impl InputRead {
    /// Pairs read from the input (0 if it failed).
    pub fn pairs(&self) -> usize {
        match self.outcome {
            Outcome::Read { pairs, .. } => pairs,
            Outcome::Failed(_) => 0,
        }
    }
}

/// Reads `inputs` (each with its index in the whole run's input list) in order and hands each
/// one's pairs to `sink`; returns what each input gave, in the same order.
pub fn read_inputs(
    inputs: &[(usize, &Input)],
    opts: &IngestOptions,
    bad: BadInput,
    progress: &dyn Progress,
    mut sink: impl FnMut(&[Pair]) -> Result<()>,
) -> Result<Vec<InputRead>> {
    let mut out = Vec::with_capacity(inputs.len());
    // Every input as it was when the run began: one that is removed, truncated or rewritten
    // before or while it is read is an error naming it, not a quietly shorter dataset.
    let stamps: Vec<_> = inputs.iter().map(|(_, i)| i.stamp()).collect();
    progress.start("pairs", inputs.len() as u64);
    for (&(index, input), stamp) in inputs.iter().zip(&stamps) {
        let path = input.path().display().to_string();
        let read = read_input(input, opts).and_then(|r| match input.changed_since(stamp) {
            Some(why) => Err(Error::input(input.path(), why)),
            None => Ok(r),
        });
        let outcome = match read {
            Ok(r) => {
                sink(&r.pairs)?;
                Outcome::Read {
                    summary: r.summary,
                    checks: r.checks,
                    pairs: r.pairs.len(),
                    rows: r.pairs.iter().map(|p| p.samples.len()).sum(),
                }
            }
            Err(e) if bad == BadInput::SkipFleetLogs && matches!(input, Input::Mcap(_)) => {
                Outcome::Failed(e.to_string())
            }
            Err(e) => return Err(e),
        };
        out.push(InputRead {
            index,
            path,
            outcome,
        });
        progress.inc(1);
    }
    progress.finish();
    Ok(out)
}
