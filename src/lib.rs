//! The workspace's root package: it hosts the examples and the integration tests, and the
//! demo's logic ([`demo`]) so that headless tests can drive it.

pub mod demo;
