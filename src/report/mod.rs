//! Reports for people: the scan's review recording and histogram figures, and the study's and
//! simulation's tables and recordings. Above [`crate::control`], below the jobs that write them.

pub mod claims;
pub mod plot;
pub mod review;
pub mod sim_review;
pub mod simulation;
pub mod table;
