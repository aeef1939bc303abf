//! Workspace root: hosts examples and integration tests.
