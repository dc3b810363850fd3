//! Twin-pantograph haptic master (thesis chapter 3). Being written.
