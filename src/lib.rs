//! cf-scan: finds out when a driver is really reacting to the car ahead.
//!
//! The data flow, one module per stage: [`ingest`] reads trajectory data (highD recordings,
//! processed pair tables, frame tables), [`pairs`] holds the canonical frame table of
//! leader/follower pairs and the extraction rules, [`output`] writes files atomically, and
//! [`synth`] generates synthetic highD recordings with ground truth.

pub mod error;
pub mod ingest;
pub mod output;
pub mod pairs;
pub mod synth;

pub use error::{Error, Result};
