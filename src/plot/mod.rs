//! PNG plots of a run folder (plotters, bitmap backend, the DejaVu font compiled into the binary).
//!
//! Placeholder: the plots are added in this module; see `plot_dir`.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// What can go wrong while plotting; every message names the file and the remedy.
#[derive(Debug, Error)]
pub enum PlotError {
    #[error("{0}")]
    Input(String),
    #[error("cannot draw {path}: {message}")]
    Draw { path: String, message: String },
}

/// Plot settings.
#[derive(Debug, Clone)]
pub struct PlotOptions {
    /// Image width and height, pixels.
    pub width: u32,
    pub height: u32,
    /// Folder of the experiment manifest's data folders (default: what analysis.json recorded).
    pub data_dir: Option<PathBuf>,
}

impl Default for PlotOptions {
    fn default() -> Self {
        PlotOptions {
            width: 1200,
            height: 800,
            data_dir: None,
        }
    }
}

/// One plot written: its path relative to the run folder, a title and a caption for the report.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PlotFile {
    /// Path relative to the run folder, e.g. `plots/pressure_sensor1.png`.
    pub file: String,
    pub title: String,
    pub caption: String,
    /// Section of the report it belongs to: `pressure`, `still_water`, `front`, `level`,
    /// `confidence`, `snapshots`, `diagnostics`.
    pub group: String,
}

/// Draws every plot the folder's files support into `dir/plots/` and lists them in
/// `dir/plots/index.json`.
pub fn plot_dir(dir: &Path, _opts: &PlotOptions) -> Result<Vec<PlotFile>, PlotError> {
    Err(PlotError::Input(format!(
        "plotting {} is not available in this build",
        dir.display()
    )))
}
