//! The figures of `docs/theory.md`: a raster [`canvas`] and the guide's worked examples
//! ([`scenes`]), one source for the pictures (`src/main.rs`) and for the checks of the
//! numbers the guide quotes (`tests/theory.rs`).

pub mod canvas;
pub mod curves;
pub mod scenes;
