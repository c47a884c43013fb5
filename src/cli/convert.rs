//! `cf-scan convert`: highD recordings to fleet logs (MCAP), one per vehicle.

use std::path::PathBuf;

use cf_scan::ingest::fleet::ros2_writer::convert_recording_ros2;
use cf_scan::ingest::fleet::writer::{Encoding, LogLayout, convert_recording};
use cf_scan::ingest::highd::Recording;
use cf_scan::ingest::{Input, resolve};
use cf_scan::io::Staging;
use cf_scan::{Error, Result};

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum To {
    Mcap,
}

#[derive(Debug, Clone, Copy, PartialEq, clap::ValueEnum)]
enum FormatArg {
    /// cf-scan's fleet schema (schemas/fleet.md): ego state and objects with net gaps.
    CfScan,
    /// ROS 2 bags (CDR): nav_msgs Odometry, Autoware TrackedObjects in the map frame.
    Ros2,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum EncArg {
    Protobuf,
    Json,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum CompArg {
    Zstd,
    Lz4,
    None,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// highD data/ directories or NN_tracks.csv files.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = To::Mcap)]
    to: To,
    /// Output directory: one `highd-<recording>-<vehicle>.mcap` per vehicle.
    #[arg(long)]
    out: PathBuf,
    /// Message schema: cf-scan's fleet format, or ROS 2 (Odometry, AccelWithCovarianceStamped,
    /// Autoware TrackedObjects; schemas/fleet.md "ROS logs").
    #[arg(long, value_enum, default_value_t = FormatArg::CfScan)]
    format: FormatArg,
    /// Message encoding of the cf-scan format (ROS 2 logs are CDR).
    #[arg(long, value_enum, default_value_t = EncArg::Protobuf)]
    encoding: EncArg,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t = CompArg::Zstd)]
    compression: CompArg,
    /// Write records straight into the data section, without chunks.
    #[arg(long)]
    unchunked: bool,
    /// Uncompressed chunk size, KiB.
    #[arg(long, default_value_t = 256)]
    chunk_kib: u64,
    /// Replace an earlier output directory of cf-scan.
    #[arg(long)]
    force: bool,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let To::Mcap = a.to;
    let layout = LogLayout {
        encoding: match a.encoding {
            EncArg::Protobuf => Encoding::Protobuf,
            EncArg::Json => Encoding::Json,
        },
        compression: match a.compression {
            CompArg::Zstd => Some(mcap::Compression::Zstd),
            CompArg::Lz4 => Some(mcap::Compression::Lz4),
            CompArg::None => None,
        },
        chunked: !a.unchunked,
        chunk_size: a.chunk_kib.max(1) * 1024,
    };
    let resolved = resolve(&a.inputs)?;
    // The logs appear in --out all at once, when every recording is converted.
    let staging = Staging::new(
        &a.out,
        a.force,
        &a.inputs.iter().map(PathBuf::as_path).collect::<Vec<_>>(),
    )?;
    let pb = super::progress(quiet, resolved.inputs.len() as u64, "recordings");
    let mut files = 0usize;
    for input in &resolved.inputs {
        let Input::Highd(rf) = input else {
            return Err(Error::input(
                input.path(),
                "convert reads highD recordings only",
            ));
        };
        let rec = Recording::read(rf)?;
        files += match a.format {
            FormatArg::CfScan => convert_recording(&rec, &staging.dir, layout)?.len(),
            FormatArg::Ros2 => convert_recording_ros2(&rec, &staging.dir, layout)?.len(),
        };
        pb.inc(1);
    }
    staging.commit()?;
    pb.finish_and_clear();
    println!(
        "wrote {files} fleet logs (one per vehicle) to {}; scan them with: cf-scan {}/*.mcap",
        a.out.display(),
        a.out.display()
    );
    Ok(())
}
