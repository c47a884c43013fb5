//! Car-following control: the IDM ([`idm`]) and its Bayesian calibration with NUTS
//! ([`calibrate`]); interaction-aware switching builds on them.

pub mod calibrate;
pub mod idm;
