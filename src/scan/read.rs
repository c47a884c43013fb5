//! The read stage: inputs → pairs, one input at a time and one ahead of what consumes them
//! (memory holds two inputs, not a dataset), with the one rule for inputs that cannot be read.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;

use crate::ingest::pair_table::ColumnCheck;
use crate::ingest::{IngestOptions, Input, InputResult, Stamp, read_input};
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
///
/// Reading is one input ahead of the sink: a reader thread reads input i + 1 while `sink`
/// handles input i on the calling thread (writes it, or scores it), and waits with it until
/// the sink is done, so memory holds at most two inputs' pairs and one input's parse. The
/// outcome does not depend on the timing: inputs reach the sink in order, and an error (of an
/// input, or returned by the sink) stops the reading after the input in hand.
pub fn read_inputs(
    inputs: &[(usize, &Input)],
    opts: &IngestOptions,
    bad: BadInput,
    progress: &dyn Progress,
    mut sink: impl FnMut(&[Pair]) -> Result<()>,
) -> Result<Vec<InputRead>> {
    // Every input as it was when the run began: one that is removed, truncated or rewritten
    // before or while it is read is an error naming it, not a quietly shorter dataset.
    let stamps: Vec<_> = inputs.iter().map(|(_, i)| i.stamp()).collect();
    let stop = AtomicBool::new(false);
    progress.start("pairs", inputs.len() as u64);
    let out = std::thread::scope(|scope| {
        // Rendezvous: the reader hands over an input only when the sink asks for the next.
        let (tx, rx) = mpsc::sync_channel(0);
        let stop = &stop;
        let stamps = &stamps;
        let reader = std::thread::Builder::new()
            .name("cf-scan-read".into())
            // The main thread's stack: the readers' recursion is bounded, but not by 2 MiB.
            .stack_size(8 << 20)
            .spawn_scoped(scope, move || {
                for (&(_, input), stamp) in inputs.iter().zip(stamps) {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let read = unchanged(input, stamp, read_input(input, opts));
                    if tx.send(read).is_err() {
                        return;
                    }
                }
            })
            .map_err(|e| Error::Data(format!("cannot start the reader thread: {e}")))?;
        let res = (|| {
            let mut out = Vec::with_capacity(inputs.len());
            for (&(index, input), stamp) in inputs.iter().zip(stamps) {
                let path = input.path().display().to_string();
                let Ok(read) = rx.recv() else {
                    // The reader ended early: it panicked (the scope passes the panic on).
                    break;
                };
                // Again as the input is handed on: the reader is one input ahead, so an input
                // changed after the one before it was consumed may have been read and checked
                // before the change.
                let read = unchanged(input, stamp, read);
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
            Ok(out)
        })();
        // Stop the reader after the input in hand (dropping the receiver ends a waiting send).
        stop.store(true, Ordering::Relaxed);
        drop(rx);
        if let Err(panic) = reader.join() {
            std::panic::resume_unwind(panic);
        }
        res
    })?;
    progress.finish();
    Ok(out)
}

/// `read`, or the error that `input` changed since `stamp` (also where the read failed: a
/// file truncated mid-line fails to parse, and the change is the better message).
fn unchanged(input: &Input, stamp: &Stamp, read: Result<InputResult>) -> Result<InputResult> {
    match input.changed_since(stamp) {
        Some(why) => Err(Error::input(input.path(), why)),
        None => read,
    }
}
