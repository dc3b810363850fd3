//! The compressor (1.15) and expander (1.16) of figure 1.9, and the one law behind
//! both: spread a stretch of samples over a number of equal slots with the same
//! energy (or, with the reservoir, with the same integral when energy allows).

use super::reservoir::Reservoir;

/// Value of each of `slots` equal samples that replace a stretch whose integral is
/// `sum` (Σ of samples, wave units × ticks) and whose energy is `energy` (Σ of
/// squares). Without a reservoir the energy is conserved and the sign kept:
/// sgn(sum)·√(energy/slots). This is (1.15) for `slots = 1` and (1.16) for one
/// sample u spread over `slots = m` (sgn(u)·√(u²/m)).
///
/// With a reservoir (DOF `d`), the integral-preserving value sum/slots is used when
/// the reservoir covers its cost sum²/slots − energy (a negative cost is banked);
/// otherwise the reservoir is spent entirely to come as close as energy allows:
/// sgn(sum)·√((energy + reservoir)/slots). Either way slots·value² never exceeds
/// energy plus what the reservoir paid, so the operation is passive.
///
/// `slots` must be ≥ 1; non-finite inputs give 0 (nothing is delivered).
pub fn spread<const N: usize>(
    sum: f64,
    energy: f64,
    slots: usize,
    reservoir: Option<(&mut Reservoir<N>, usize)>,
) -> f64 {
    if !(sum.is_finite() && energy.is_finite()) || slots == 0 || energy <= 0.0 {
        // No energy (or no slot): nothing can be delivered.
        return 0.0;
    }
    let n = slots as f64;
    match reservoir {
        None => {
            if sum == 0.0 {
                0.0
            } else {
                sum.signum() * (energy / n).sqrt()
            }
        }
        Some((r, d)) => {
            let target = sum / n;
            let cost = sum * target - energy;
            if r.pay(d, cost) {
                target
            } else {
                let e = energy + r.drain(d);
                sum.signum() * (e / n).sqrt()
            }
        }
    }
}

/// Compressor (1.15): m samples → one, ū = sgn(Σû)·√(Σû²) (or Σû paid by the
/// reservoir). `sum` and `energy` are per DOF over the compressed samples.
pub fn compress<const N: usize>(
    sum: &[f64; N],
    energy: &[f64; N],
    mut reservoir: Option<&mut Reservoir<N>>,
) -> [f64; N] {
    let mut out = [0.0; N];
    for d in 0..N {
        out[d] = spread(
            sum[d],
            energy[d],
            1,
            reservoir.as_deref_mut().map(|r| (r, d)),
        );
    }
    out
}

/// Expander (1.16): one sample u → m samples sgn(u)·√(u²/m) each (or u/m with the
/// reservoir banking u²(1 − 1/m)). Returns the value of each of the m samples.
pub fn expand<const N: usize>(
    u: &[f64; N],
    m: usize,
    mut reservoir: Option<&mut Reservoir<N>>,
) -> [f64; N] {
    let mut out = [0.0; N];
    for d in 0..N {
        out[d] = spread(
            u[d],
            u[d] * u[d],
            m,
            reservoir.as_deref_mut().map(|r| (r, d)),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compressor_conserves_energy_and_sign() {
        let v = spread::<1>(3.0, 5.0, 1, None);
        assert!((v * v - 5.0).abs() < 1e-12 && v > 0.0);
    }

    #[test]
    fn expander_conserves_energy_and_scales_integral_by_sqrt_m() {
        let v = expand::<1>(&[-2.0], 4, None)[0];
        assert!((4.0 * v * v - 4.0).abs() < 1e-12);
        assert!((4.0 * v - (-4.0)).abs() < 1e-12, "integral ×√m = −4");
    }

    #[test]
    fn reservoir_expansion_keeps_integral_and_banks_the_slack() {
        let mut r = Reservoir::<1>::default();
        let v = expand(&[2.0], 2, Some(&mut r))[0];
        assert_eq!(v, 1.0);
        assert!((r.level(0) - 2.0).abs() < 1e-12, "4·(1 − 1/2)");
        // Compressing 1 + 1 as 2 costs 4 − 2 = 2: exactly what was banked.
        let c = compress(&[2.0], &[2.0], Some(&mut r))[0];
        assert_eq!(c, 2.0);
        assert!(r.level(0).abs() < 1e-12);
        // Now nothing is banked: the compressor falls back to (1.15).
        let c = compress(&[2.0], &[2.0], Some(&mut r))[0];
        assert!((c - 2f64.sqrt()).abs() < 1e-12);
    }
}
