//! End-to-end tests of fvp's stages, one submodule per concern.
mod analysis;
