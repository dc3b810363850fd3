//! Instruction-count probe: `valgrind --tool=callgrind` on this gives counts per call
//! that do not depend on machine load.
use std::hint::black_box;
use teleop_core::kinematics::crs::Crs;
use teleop_core::kinematics::trig::sin_cos;
fn main() {
    let which = std::env::args().nth(1).unwrap_or_default();
    let crs = Crs::default();
    let n = 100_000u64;
    let mut acc = 0.0;
    for i in 0..n {
        let x = i as f64 * 1e-5;
        match which.as_str() {
            "sincos" => {
                let (s, c) = sin_cos(black_box(x));
                acc += s + c;
            }
            "fk" => {
                acc += black_box(crs.fk(black_box(&[x, 0.2, 0.3, 0.4, 0.5, 0.6])))
                    .translation
                    .vector
                    .x
            }
            "ik" => {
                acc += black_box(crs.ik(black_box(&crs.fk(&[x, 0.2, 0.3, 0.4, 0.5, 0.6])), None))
                    .map(|s| s.len())
                    .unwrap_or(0) as f64
            }
            _ => acc += x,
        }
    }
    println!("{acc}");
}
