//! The ego's dimensions (Autoware's vehicle_info parameters): from the log's `vehicle_info`
//! metadata record, a `vehicle_info.param.yaml` file, or flags.

use std::collections::BTreeMap;
use std::path::Path;

use crate::{Error, Result};

/// The ego's longitudinal dimensions, m (Autoware names; `base_link` is the rear axle).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct VehicleInfo {
    pub wheel_base: f64,
    pub front_overhang: f64,
    pub rear_overhang: f64,
    /// Where they came from: `log`, the file's path, `flags` or `default`.
    pub source: String,
}

impl VehicleInfo {
    /// Autoware's `sample_vehicle` (a mid-size car), when nothing else says.
    pub fn fallback() -> VehicleInfo {
        VehicleInfo {
            wheel_base: 2.79,
            front_overhang: 0.96,
            rear_overhang: 1.02,
            source: "default (Autoware sample_vehicle)".into(),
        }
    }

    /// From flags: `length` and the distance `front` from base_link to the front bumper.
    pub fn from_flags(length: f64, front: f64) -> std::result::Result<VehicleInfo, String> {
        if !(length.is_finite() && front.is_finite() && length > 0.0 && front > 0.0)
            || front > length
        {
            return Err(format!(
                "ego length {length} m and front {front} m: need 0 < front <= length"
            ));
        }
        Ok(VehicleInfo {
            wheel_base: front,
            front_overhang: 0.0,
            rear_overhang: length - front,
            source: "flags".into(),
        })
    }

    /// From Autoware parameter names and values (metres, as text).
    pub fn from_params(
        p: &BTreeMap<String, String>,
        source: &str,
    ) -> std::result::Result<VehicleInfo, String> {
        let get = |k: &str| -> std::result::Result<f64, String> {
            let v = p
                .get(k)
                .ok_or_else(|| format!("no `{k}` (has {})", keys(p)))?;
            let x: f64 = v
                .trim()
                .parse()
                .map_err(|_| format!("`{k}` is `{v}`, not a number of metres"))?;
            if !(x.is_finite() && (0.0..=30.0).contains(&x)) {
                return Err(format!("`{k}` = {x} m is not a vehicle dimension"));
            }
            Ok(x)
        };
        let v = VehicleInfo {
            wheel_base: get("wheel_base")?,
            front_overhang: get("front_overhang")?,
            rear_overhang: get("rear_overhang")?,
            source: source.into(),
        };
        if v.length() <= 0.0 {
            return Err("the vehicle has no length".into());
        }
        Ok(v)
    }

    /// Reads Autoware's `vehicle_info.param.yaml` (`/**: ros__parameters: wheel_base: 2.79 ...`):
    /// every `name: number` line under `ros__parameters`.
    pub fn from_file(path: &Path) -> Result<VehicleInfo> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut p = BTreeMap::new();
        let mut inside = false;
        for line in text.lines() {
            let l = line.split('#').next().unwrap_or("").trim_end();
            if l.trim() == "ros__parameters:" {
                inside = true;
                continue;
            }
            if !inside {
                continue;
            }
            if let Some((k, v)) = l.trim().split_once(':')
                && !v.trim().is_empty()
            {
                p.insert(k.trim().to_string(), v.trim().to_string());
            }
        }
        if !inside {
            return Err(Error::input(
                path,
                "not a vehicle_info.param.yaml: no `ros__parameters:`",
            ));
        }
        VehicleInfo::from_params(&p, &path.display().to_string())
            .map_err(|e| Error::input(path, format!("vehicle info: {e}")))
    }

    /// From base_link to the front bumper, m.
    pub fn front(&self) -> f64 {
        self.wheel_base + self.front_overhang
    }
    /// Bumper to bumper, m.
    pub fn length(&self) -> f64 {
        self.front_overhang + self.wheel_base + self.rear_overhang
    }
}

fn keys(p: &BTreeMap<String, String>) -> String {
    if p.is_empty() {
        "no parameters".into()
    } else {
        p.keys().cloned().collect::<Vec<_>>().join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_autoware_param_yaml_and_refuses_bad_values() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("vehicle_info.param.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    wheel_base: 2.79 # between front wheel center and rear wheel center\n    wheel_tread: 1.64\n    front_overhang: 1.0\n    rear_overhang: 1.1\n    vehicle_height: 2.5\n",
        )
        .unwrap();
        let v = VehicleInfo::from_file(&f).unwrap();
        assert!((v.front() - 3.79).abs() < 1e-12 && (v.length() - 4.89).abs() < 1e-12);
        std::fs::write(&f, "/**:\n  ros__parameters:\n    wheel_base: two\n").unwrap();
        let e = VehicleInfo::from_file(&f).unwrap_err().to_string();
        assert!(
            e.contains("wheel_base") && e.contains("vehicle_info.param.yaml"),
            "{e}"
        );
        std::fs::write(&f, "wheel_base: 2\n").unwrap();
        assert!(VehicleInfo::from_file(&f).is_err());
        assert!(VehicleInfo::from_flags(4.5, 5.0).is_err());
    }
}
