//! fvp: the particle method with finite-volume techniques of Hibi, Yabushita & Tsutsui for incompressible
//! free-surface flow, and the measurement statistics used to validate it.
pub mod analysis;
pub mod appendable;
pub mod archive;
pub mod bench;
pub mod case;
pub mod method;
pub mod neighbours;
pub mod pipeline;
pub mod plot;
pub mod pool;
pub mod probes;
pub mod relax;
pub mod report;
pub mod scene;
pub mod sim;
pub mod simulate;
pub mod solver;
pub mod xdmf;
