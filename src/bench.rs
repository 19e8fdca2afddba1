//! `fvp bench`: run time against error over resolutions and time policies (placeholder).
