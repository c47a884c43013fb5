//! `cf-scan synth`

use std::path::PathBuf;

use cf_scan::Result;
use cf_scan::io::Staging;
use cf_scan::synth::{Interaction, SynthOptions, generate};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory (a highD-style data/ directory).
    #[arg(long)]
    out: PathBuf,
    /// Number of recordings.
    #[arg(long, default_value_t = 1)]
    recordings: usize,
    /// Minutes per recording (highD recordings are about 15).
    #[arg(long, default_value_t = 15.0)]
    minutes: f64,
    #[command(flatten)]
    seed: super::flags::SeedArg,
    /// Lanes per carriageway.
    #[arg(long, default_value_t = 3)]
    lanes: usize,
    /// How drivers respond to their leaders: `normal` (reacting and drifting spells), or a
    /// control: `none` (nobody reacts; free flow at each lane's pace) or `strong` (everybody
    /// reacts all the time).
    #[arg(long, value_enum, default_value_t = World::Normal)]
    interaction: World,
    /// Replace an earlier output directory of cf-scan.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum World {
    Normal,
    None,
    Strong,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let opts = SynthOptions {
        recordings: a.recordings,
        minutes: a.minutes,
        seed: a.seed.seed,
        lanes: a.lanes,
        interaction: match a.interaction {
            World::Normal => Interaction::Normal,
            World::None => Interaction::None,
            World::Strong => Interaction::Strong,
        },
    };
    let pb = super::progress(quiet, a.recordings as u64, "recordings");
    // The recordings appear in --out all at once, when every one is written.
    let staging = Staging::new(&a.out, a.force, &[])?;
    let mut recs = generate(&staging.dir, &opts, |i| pb.set_position(i as u64))?;
    staging.commit()?;
    for r in &mut recs {
        if let Some(name) = r.tracks.file_name() {
            r.tracks = a.out.join(name);
        }
    }
    pb.finish_and_clear();
    for r in &recs {
        let modes: Vec<String> = r
            .mode_frames
            .iter()
            .map(|(m, n)| format!("{m} {n}"))
            .collect();
        println!(
            "recording {}: {} vehicles, {} track rows ({}), ground truth frames: {}",
            r.number,
            r.vehicles,
            r.rows,
            r.tracks.display(),
            modes.join(", ")
        );
    }
    println!(
        "wrote {} recording(s) to {}; next: cf-scan pairs {} --out frames.parquet",
        recs.len(),
        a.out.display(),
        a.out.display()
    );
    Ok(())
}
