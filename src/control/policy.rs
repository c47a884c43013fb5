//! A calibrated policy as the simulator uses it: the posterior draws of a policy file
//! (`schemas/idm-policy.md`) as IDM parameter sets.

use std::path::Path;

use super::calibrate::{Calibration, NAMES, Sampling};
use super::idm::Idm;
use crate::stats::quantile_sorted;
use crate::{Error, Result};

/// Posterior draws of one calibrated IDM policy.
#[derive(Debug, Clone)]
pub struct Policy {
    /// Where the policy came from (a file, or a calibration in memory).
    pub source: String,
    /// One IDM per kept draw, chains concatenated.
    pub draws: Vec<Idm>,
    /// Acceleration noise sd of each draw, m/s².
    pub sigma: Vec<f64>,
    /// How the calibration subset was sampled (the switching threshold comes from here).
    pub sampling: Option<Sampling>,
}

impl Policy {
    /// The draws of a calibration made in memory; `delta` as in the calibration (4).
    pub fn from_calibration(c: &Calibration, source: &str, sampling: Option<Sampling>) -> Policy {
        let n = c.draws[0].len();
        Policy {
            source: source.to_string(),
            draws: (0..n)
                .map(|i| Idm::new([0, 1, 2, 3, 4].map(|q| c.draws[q][i])))
                .collect(),
            sigma: c.draws[5].clone(),
            sampling,
        }
    }

    /// Reads a policy file written by `cf-scan calibrate` or `cf-scan study`.
    pub fn read(path: &Path) -> Result<Policy> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| Error::input(path, format!("not a JSON policy file: {e}")))?;
        if v.get("format").and_then(|f| f.as_str()) != Some("cf-scan/idm-policy") {
            return Err(Error::input(
                path,
                "not a cf-scan policy file (`format` is not \"cf-scan/idm-policy\")",
            ));
        }
        let delta = v.get("delta").and_then(|d| d.as_f64()).unwrap_or(4.0);
        let draws = v
            .get("draws")
            .ok_or_else(|| Error::input(path, "no `draws`"))?;
        let mut cols: Vec<Vec<f64>> = Vec::with_capacity(6);
        for name in NAMES {
            let col = draws
                .get(name)
                .and_then(|c| c.as_array())
                .ok_or_else(|| Error::input(path, format!("no draws of `{name}`")))?;
            let vals: Option<Vec<f64>> = col.iter().map(|x| x.as_f64()).collect();
            let vals = vals.ok_or_else(|| {
                Error::input(path, format!("draws of `{name}` are not all numbers"))
            })?;
            if let Some(i) = vals.iter().position(|x| !(x.is_finite() && *x > 0.0)) {
                return Err(Error::input(
                    path,
                    format!(
                        "draw {i} of `{name}` is {} (parameters must be positive)",
                        vals[i]
                    ),
                ));
            }
            cols.push(vals);
        }
        let n = cols[0].len();
        if n == 0 || cols.iter().any(|c| c.len() != n) {
            return Err(Error::input(
                path,
                "`draws` must hold the same, non-zero number of values per parameter",
            ));
        }
        let sampling = match v.get("sampling") {
            None | Some(serde_json::Value::Null) => None,
            Some(s) => Some(
                serde_json::from_value(s.clone())
                    .map_err(|e| Error::input(path, format!("`sampling`: {e}")))?,
            ),
        };
        Ok(Policy {
            source: path.display().to_string(),
            draws: (0..n)
                .map(|i| {
                    let mut m = Idm::new([0, 1, 2, 3, 4].map(|q| cols[q][i]));
                    m.delta = delta;
                    m
                })
                .collect(),
            sigma: cols[5].clone(),
            sampling,
        })
    }

    /// Posterior median of each of `[v0, s0, T, a_max, b]`.
    pub fn medians(&self) -> [f64; 5] {
        [0, 1, 2, 3, 4].map(|q| {
            let mut v: Vec<f64> = self.draws.iter().map(|m| m.params()[q]).collect();
            v.sort_by(f64::total_cmp);
            quantile_sorted(&v, 0.5)
        })
    }
}
