//! cf-scan: finds out when a driver is really reacting to the car ahead.
//!
//! Layers, each importing only from those before it (`docs/architecture.md`):
//!
//! 1. [`error`], [`stats`] (quantiles, ranks, ROC AUC), [`linalg`] (Cholesky, triangular
//!    solve), [`simd`] (which vector build of the hot loops runs), [`io`] (atomic files,
//!    staged output directories, Parquet, rerun files).
//! 2. [`pairs`]: the canonical frame table of leader/follower pairs, in memory and on disk.
//! 3. [`ingest`]: each input format with its extraction rules (highD, pair tables, frame
//!    tables, fleet logs: the fleet format's schema, reader and writer in [`ingest::fleet`]).
//! 4. [`features`] (windows), [`model`] (the joint Gaussian mixture), [`intensity`] (the
//!    per-frame scores), [`histogram`] and [`sample`] (population histograms, subsets).
//! 5. [`control`]: the IDM, its Bayesian calibration and closed-loop switching simulation.
//! 6. [`synth`]: synthetic highD recordings with ground truth (its drivers use
//!    [`control::idm`]).
//! 7. [`report`]: review recordings, figures and tables for people.
//! 8. [`scan`]: the main job as stages (read → train → score → summarise → merge → sample and
//!    statistics → write), and [`study`], the study end to end.
//! 9. [`fuzzing`]: the fuzz targets over every reader of untrusted bytes (`fuzz/`).

// Numeric kernels index several arrays in lockstep; index loops read better there.
#![allow(clippy::needless_range_loop)]

pub mod control;
pub mod error;
pub mod features;
pub mod fuzzing;
pub mod histogram;
pub mod ingest;
pub mod intensity;
pub mod io;
pub mod linalg;
pub mod model;
pub mod pairs;
pub mod report;
pub mod sample;
pub mod scan;
pub mod simd;
pub mod stats;
pub mod study;
pub mod synth;

pub use error::{Error, Result};
