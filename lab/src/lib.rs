//! teleop-lab
