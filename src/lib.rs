//! The workspace's root package: it hosts the examples and the integration tests, and the
//! demo's logic ([`demo`]) so that headless tests can drive it.

pub mod demo;

/// The README's Rust blocks, compiled (and the `ffd_core` one run) as doctests so that
/// they cannot drift from the API.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
