//! Car-following control: the IDM ([`idm`]); Bayesian calibration and interaction-aware
//! switching build on it.

pub mod idm;
