//! The scenario set shipped in `scenarios/`, compiled in so that `teleop lab` with
//! no argument runs the chapter 5 set from any directory.

/// (file name as shown in errors, file text) of the chapter 5 set and the internet
/// cases, in table order.
pub const CHAPTER5: &[(&str, &str)] = &[];
