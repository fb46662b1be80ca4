//! End-to-end tests: the real `roundview` binary on data made by its own simulator, and the
//! files it writes read back by real clients.

mod architecture;
mod bag;
mod clients;
mod dataset;
mod inspect;
mod lanelet2;
mod levelx;
mod model;
mod replay;
mod synth;
mod triage;
mod util;
