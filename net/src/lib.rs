//! # teleop-net: the link, without I/O
//!
//! What the two sites exchange and how it survives the internet: the wire format,
//! Communication Signal Management, wave-integral transmission with its energy
//! filter, the channel energy observer, a deterministic link emulator, and the
//! sending and receiving endpoints that join a scheme's samples to datagrams.
//!
//! Everything here is sans-IO (quinn-proto is the model): time is an argument, no
//! function reads a clock or a socket, and all randomness comes from a seed. The
//! site crates wrap these state machines with Zenoh and real clocks; the lab runs
//! them in virtual time.
//!
//! Not here: anything about robots (this crate moves vectors of wave values), and
//! sockets or Zenoh sessions (the sites' transport shells).

pub mod csm;
pub mod emulator;
pub mod endpoint;
pub mod energy;
pub mod fixed;
pub mod wave_integral;
pub mod wire;
