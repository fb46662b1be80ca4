//! roundview: RounD recordings, the maneuver-anchor trajectory predictor of Hasan et al.
//! (2021), MCAP conversion, replay into Rerun recordings, and failure-case triage.
//!
//! The modules follow the data flow: [`round`] (the RounD format) and [`site`] (the
//! roundabout as data) are the foundation; [`synth`] simulates recordings in the RounD
//! format; [`summary`] describes a recording; [`config`] holds the method's constants.
#![deny(missing_docs)]

pub mod bag;
pub mod config;
pub mod dataset;
pub mod fsio;
pub mod levelx;
pub mod metrics;
pub mod model;
pub mod process;
pub mod replay;
pub mod round;
pub mod shipped;
pub mod site;
pub mod style;
pub mod summary;
pub mod synth;
pub mod triage;
pub mod video;
pub mod viz;
