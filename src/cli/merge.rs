//! `cf-scan merge`

use std::path::PathBuf;

use cf_scan::Result;
use cf_scan::scan::merge_parts;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The partial directories of every shard of one run (`cf-scan scan --shard I/N`), in any
    /// order.
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// Output directory (created; must be empty unless --force): the outputs of one scan of
    /// all the shards' inputs.
    #[arg(long, default_value = "cf-scan-out")]
    out: PathBuf,
    /// Also print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Write into a non-empty output directory, replacing cf-scan's outputs there.
    #[arg(long)]
    force: bool,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let bars = super::Bars::new(quiet);
    let report = merge_parts(&a.parts, &a.out, a.force, &bars)?;
    super::scan::finish(&report, &a.out, a.json)
}
