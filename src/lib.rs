//! cf-scan: finds out when a driver is really reacting to the car ahead.
//!
//! The data flow, one module per stage: [`ingest`] reads trajectory data (highD recordings,
//! processed pair tables, frame tables), [`pairs`] holds the canonical frame table of
//! leader/follower pairs and the extraction rules, [`features`] cuts them into windows,
//! [`model`] fits the joint Gaussian mixture, [`intensity`] scores every frame, [`histogram`]
//! and [`sample`] build population histograms and training subsets, [`output`] writes files
//! atomically (Parquet, PNG, rerun recordings), [`scan`] runs the whole job, [`control`] holds
//! the IDM, its Bayesian calibration and closed-loop switching simulation, [`study`] reproduces
//! the study end to end, and [`synth`] generates synthetic highD recordings with ground truth.

// Numeric kernels index several arrays in lockstep; index loops read better there.
#![allow(clippy::needless_range_loop)]

pub mod control;
pub mod error;
pub mod features;
pub mod histogram;
pub mod ingest;
pub mod intensity;
pub mod model;
pub mod output;
pub mod pairs;
pub mod sample;
pub mod scan;
pub mod study;
pub mod synth;

pub use error::{Error, Result};
