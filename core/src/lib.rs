//! # teleop-core: the pure control core
//!
//! Kinematics of both manipulators, filters, the control schemes, the simulated
//! devices and environments, and energy accounting. Everything is pure: no clocks,
//! no sockets, no threads and no allocation per tick. Time, sensor readings and
//! received samples go in; torques and samples to send come out, so the same code
//! runs in the virtual-time lab and in the real-time sites.
//!
//! Not here: networking, wire formats and the link emulator (`teleop-net`), file
//! formats and plots (`teleop-lab`), threads and Zenoh (the site crates).
//!
//! Units everywhere: centimetres, radians, newtons, newton-metres, seconds; ticks are
//! integers. Both manipulators share the base frame of the CRS A465 (thesis 3.2).

pub mod channel;
pub mod device;
pub mod energy;
pub mod filter;
pub mod kinematics;
pub(crate) mod linalg;
pub mod rng;
pub mod scheme;
pub mod sim;
pub mod wave;
