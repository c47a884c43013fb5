//! Car-following control: the IDM ([`idm`]), its Bayesian calibration with NUTS
//! ([`calibrate`]), calibrated policies ([`policy`]) and closed-loop simulation with
//! interaction-aware switching ([`simulate`]).

pub mod calibrate;
pub mod idm;
pub mod policy;
pub mod simulate;

pub use crate::error::ControlError;
