//! The joint Gaussian mixture of the intensity model, its EM fit and its JSON file
//! (`schemas/gmr-model.schema.json`).

pub mod em;
mod estep;
pub mod train;

use std::path::Path;

use crate::features::{Blocks, WindowSpec};
use crate::io::AtomicFile;
use crate::{Error, Result};

pub use crate::error::ModelError;

pub use em::{FitOptions, FitReport, fit, mean_log_likelihood};
pub use train::{PairReservoir, Trial, choose_inputs, parse_components, train};

/// A Gaussian mixture in physical units. Covariances are row-major D×D.
#[derive(Debug, Clone, PartialEq)]
pub struct Gmm {
    pub dim: usize,
    pub weights: Vec<f64>,
    pub means: Vec<Vec<f64>>,
    pub covs: Vec<Vec<f64>>,
}

/// Where the training windows came from.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Provenance {
    pub training_pairs: Vec<String>,
    pub seed: u64,
    pub inputs: Vec<String>,
    pub cf_scan_version: String,
}

/// The model file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GmrModel {
    pub format: String,
    pub version: u32,
    /// Sample spacing of the windows, s.
    pub dt_s: f64,
    pub history_steps: usize,
    pub future_steps: usize,
    pub dims: Vec<String>,
    pub blocks: Blocks,
    pub weights: Vec<f64>,
    pub means: Vec<Vec<f64>>,
    pub covariances: Vec<Vec<Vec<f64>>>,
    #[serde(default)]
    pub fit: Option<FitReport>,
    #[serde(default)]
    pub provenance: Option<Provenance>,
}

pub const FORMAT: &str = "cf-scan/gmr-model";

impl GmrModel {
    pub fn new(g: &Gmm, spec: WindowSpec, dt_s: f64) -> GmrModel {
        let d = g.dim;
        GmrModel {
            format: FORMAT.into(),
            version: 1,
            dt_s,
            history_steps: spec.history,
            future_steps: spec.future,
            dims: spec.dim_names(),
            blocks: spec.blocks(),
            weights: g.weights.clone(),
            means: g.means.clone(),
            covariances: g
                .covs
                .iter()
                .map(|c| c.chunks(d).map(|r| r.to_vec()).collect())
                .collect(),
            fit: None,
            provenance: None,
        }
    }

    pub fn spec(&self) -> WindowSpec {
        WindowSpec {
            history: self.history_steps,
            future: self.future_steps,
        }
    }

    /// Refuses frames at another rate than the model's (`rate_hz` is the ingest rate).
    pub fn check_rate(&self, rate_hz: f64) -> Result<()> {
        if (self.dt_s * rate_hz - 1.0).abs() > 1e-9 {
            return Err(ModelError::RateMismatch {
                model_dt_s: self.dt_s,
                rate_hz,
            }
            .into());
        }
        Ok(())
    }

    /// The mixture, after checking shapes.
    pub fn gmm(&self) -> std::result::Result<Gmm, ModelError> {
        // Windows of more than 1000 samples (200 s at 5 Hz) are no model of car following;
        // the bound keeps every dimension computed from them small.
        const MAX_STEPS: usize = 1000;
        for (name, n) in [
            ("history_steps", self.history_steps),
            ("future_steps", self.future_steps),
        ] {
            if !(1..=MAX_STEPS).contains(&n) {
                return Err(ModelError::Malformed(format!(
                    "{name} must be between 1 and {MAX_STEPS}, found {n}"
                )));
            }
        }
        let spec = self.spec();
        let d = spec.dim();
        let k = self.weights.len();
        if self.format != FORMAT || self.version != 1 {
            return Err(ModelError::Malformed(format!(
                "not a {FORMAT} version 1 file (format `{}`, version {})",
                self.format, self.version
            )));
        }
        if k == 0 || self.means.len() != k || self.covariances.len() != k {
            return Err(ModelError::Malformed(
                "weights, means and covariances must have the same length K >= 1".into(),
            ));
        }
        if self.dims.len() != d || self.blocks != spec.blocks() {
            return Err(ModelError::Malformed(format!(
                "dims/blocks do not match history_steps {} and future_steps {}",
                self.history_steps, self.future_steps
            )));
        }
        if self.dt_s.is_nan() || self.dt_s <= 0.0 {
            return Err(ModelError::Malformed("dt_s must be positive".into()));
        }
        let mut covs = Vec::with_capacity(k);
        for (c, (m, s)) in self.means.iter().zip(&self.covariances).enumerate() {
            if m.len() != d || s.len() != d || s.iter().any(|r| r.len() != d) {
                return Err(ModelError::Malformed(format!(
                    "component {c}: mean or covariance is not of dimension {d}"
                )));
            }
            // Only one triangle is used downstream: an asymmetric matrix is a broken file, not a
            // model (tolerance for round-off of files written elsewhere, relative to the scale).
            for i in 0..d {
                for j in 0..i {
                    let scale = (s[i][i] * s[j][j]).abs().sqrt();
                    if (s[i][j] - s[j][i]).abs() > 1e-8 * scale {
                        return Err(ModelError::Malformed(format!(
                            "component {c}: covariance is not symmetric ([{i}][{j}] = {}, \
                             [{j}][{i}] = {})",
                            s[i][j], s[j][i]
                        )));
                    }
                }
            }
            covs.push(s.iter().flatten().copied().collect::<Vec<f64>>());
        }
        let all_finite = self
            .weights
            .iter()
            .chain(self.means.iter().flatten())
            .chain(covs.iter().flatten())
            .all(|v| v.is_finite());
        if !all_finite || self.weights.iter().any(|w| *w <= 0.0) {
            return Err(ModelError::Malformed(
                "weights must be positive and all numbers finite".into(),
            ));
        }
        let sum: f64 = self.weights.iter().sum();
        Ok(Gmm {
            dim: d,
            weights: self.weights.iter().map(|w| w / sum).collect(),
            means: self.means.clone(),
            covs,
        })
    }

    pub fn read(path: &Path) -> Result<GmrModel> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let m: GmrModel = serde_json::from_str(&text)
            .map_err(|e| Error::input(path, format!("not a model file: {e}")))?;
        m.gmm().map_err(|e| Error::input(path, e.to_string()))?;
        Ok(m)
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let (file, mut handle) = AtomicFile::create(path)?;
        serde_json::to_writer_pretty(&mut handle, self).map_err(|e| Error::output(path, e))?;
        drop(handle);
        file.commit()
    }
}
