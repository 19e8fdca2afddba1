//! fvp: the particle method with finite-volume techniques of Hibi, Yabushita & Tsutsui for incompressible
//! free-surface flow, and the measurement statistics used to validate it.
//!
//! - [`engine`]: the scene, neighbours, method, solver and time step; it knows nothing of TOML, HDF5 or plots.
//! - [`case`]: the case files (TOML schema) and their validation.
//! - [`check`] and [`format`]: the range checks every validator shares, and numbers written for people.
//! - [`probes`]: pressure sensors, water-level gauges and the surge front, measured on the particles.
//! - [`io`]: HDF5 archives, growable series and their XDMF description.
//! - [`stages`]: relax, simulate and the pipeline that runs every stage in order.
//! - [`analysis`], [`plot`], [`report`], [`bench`]: what is made of a run.
pub mod analysis;
pub mod bench;
pub mod case;
pub mod check;
pub mod disjoint_sets;
pub mod engine;
pub mod format;
pub mod io;
pub mod plot;
pub mod probes;
pub mod report;
pub mod stages;
