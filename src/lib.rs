//! gamenav: a physics-backed testbed for decentralized, communication-free multi-robot
//! navigation through distributed games (Reily, Mott, Zhang).
//!
//! A run reads straight through:
//! world file --[`world::load`]--> [`world::World`] --[`sim::Simulation::builder`]--> run;
//! each control step: [`sensing`] -> [`controller`] -> [`physics`] -> [`metrics`] ->
//! observers ([`record::Recorder`], [`summary::Summary`], [`eval::RowObserver`], yours).
//!
//! Bring your own controller by implementing [`controller::Controller`], your own metric or
//! output by implementing [`sim::Observer`]; `examples/` shows both, and how to evaluate a
//! controller beside the paper's methods ([`eval::Config::custom`]).

// The command line's `bench` (the swarm world and its timing), not a library interface.
#[doc(hidden)]
pub mod bench;
pub mod controller;
pub mod eval;
pub mod files;
pub mod geom;
pub mod kinematics;
pub mod metrics;
pub mod navigation;
pub mod physics;
pub mod record;
pub mod sensing;
pub mod sight;
pub mod sim;
pub mod summary;
pub mod text;
pub mod world;
