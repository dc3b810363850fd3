//! Fast sine/cosine for joint angles.
//!
//! Forward kinematics of a 6-joint arm needs six sine–cosine pairs per call; the
//! platform `sin` and `cos` cost about as much as the rest of the kinematics
//! together. Joint angles are small (|q| ≲ 2π), so a simple reduction by π/2 in
//! three parts (Cody–Waite) followed by Taylor polynomials of high enough degree on
//! [−π/4, π/4] gives results within a few ulp of the correctly rounded value, at a
//! fraction of the cost; [`sin_cos_n`] does several angles in SIMD lanes. Arguments beyond ±2²⁰ rad fall back to the standard library.
//!
//! The crate-internal lane kernels (`sin_cos_lanes`, `atan2_lanes`) are written
//! branch-free over fixed-size arrays so that the compiler vectorizes them, and are
//! generic over fused multiply–add: the kinematics instantiate them once portably and
//! once inside functions compiled for AVX2 + FMA, chosen at run time (see
//! [`super::crs`]). Portable, they give bit for bit what [`sin_cos`] and [`atan2`]
//! give; fused, they use Estrin's scheme and a two-part reduction and stay within
//! 1e-15 of the standard library (test `fused_lane_kernels_match_std`).

use std::f64::consts::FRAC_2_PI;

// π/2 split into three parts whose products with small integers are exact.
const PIO2_1: f64 = 1.570_796_326_734_125_6; // first 33 bits of π/2
const PIO2_2: f64 = 6.077_100_506_303_966e-11; // next 33 bits
const PIO2_3: f64 = 2.022_266_248_795_951e-21; // the rest
// π/2 as the nearest double and the remainder, for the fused reduction.
const PIO2_HI: f64 = std::f64::consts::FRAC_PI_2;
const PIO2_LO: f64 = 6.123_233_995_736_766e-17;

/// sin and cos of `x` (rad) on the reduced interval |x| ≤ π/4.
#[inline(always)]
fn kernel(x: f64) -> (f64, f64) {
    let z = x * x;
    // sin x = x (1 − z/3! + z²/5! − …), to x¹⁵: the first omitted term is below
    // (π/4)¹⁷/17! ≈ 4.6e-17, under half an ulp of sin on [π/8, π/4].
    let s = x
        * (1.0
            + z * (-1.0 / 6.0
                + z * (1.0 / 120.0
                    + z * (-1.0 / 5040.0
                        + z * (1.0 / 362_880.0
                            + z * (-1.0 / 39_916_800.0
                                + z * (1.0 / 6_227_020_800.0
                                    + z * (-1.0 / 1_307_674_368_000.0))))))));
    // cos x = 1 − z/2! + z²/4! − …, to x¹⁶ (first omitted term < 2e-18).
    let c = 1.0
        + z * (-0.5
            + z * (1.0 / 24.0
                + z * (-1.0 / 720.0
                    + z * (1.0 / 40_320.0
                        + z * (-1.0 / 3_628_800.0
                            + z * (1.0 / 479_001_600.0
                                + z * (-1.0 / 87_178_291_200.0
                                    + z * (1.0 / 20_922_789_888_000.0))))))));
    (s, c)
}

/// Round to nearest (ties to even) for |x| < 2⁵¹, without a library call: adding and
/// subtracting 1.5·2⁵² leaves the integer part in the mantissa. `f64::round` is a
/// function call on baseline x86-64 (no SSE4.1), several times dearer.
#[inline(always)]
pub fn round_small(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    (x + MAGIC) - MAGIC
}

/// (sin x, cos x) for an angle in radians; non-finite input gives NaN like `f64::sin_cos`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= 1_048_576.0 {
        return x.sin_cos();
    }
    let n = round_small(x * FRAC_2_PI);
    let r = ((x - n * PIO2_1) - n * PIO2_2) - n * PIO2_3;
    let (s, c) = kernel(r);
    match (n as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// sin and cos of several angles at once (rad), each |x| < 2²⁰ (larger or
/// non-finite entries fall back to [`sin_cos`] one by one). The reduction and the
/// polynomials run in lockstep over the array, which the compiler turns into SIMD
/// lanes: six joint angles cost little more than two scalar calls.
#[inline]
pub fn sin_cos_n<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    if !in_fast_range(x) {
        let mut s = [0.0; N];
        let mut c = [0.0; N];
        for i in 0..N {
            (s[i], c[i]) = sin_cos(x[i]);
        }
        return (s, c);
    }
    sin_cos_lanes::<N, false>(x)
}

/// tan(kπ/16), k = 0…4: centres of the argument reduction of [`atan2`].
const TAN_K_PI_16: [f64; 5] = [
    0.0,
    0.198_912_367_379_658,
    0.414_213_562_373_095_03,
    0.668_178_637_919_298_9,
    1.0,
];

/// atan of t ∈ [0, 1] (rad): t is moved to the nearest centre c = tan(kπ/16) by
/// atan t = kπ/16 + atan((t − c)/(1 + t·c)), leaving |z| ≤ tan(π/32) ≈ 0.0985, where
/// the Taylor series to z¹⁵ is exact to below 1e-17.
#[inline(always)]
fn atan_unit(t: f64) -> f64 {
    // k = how many of the midpoints tan((2j+1)π/32) lie below t.
    let ki = (t > 0.098_491_403_357_164_25) as usize
        + (t > 0.303_346_683_607_342_4) as usize
        + (t > 0.534_511_135_950_791_6) as usize
        + (t > 0.820_678_790_828_660_3) as usize;
    let k = ki as f64;
    let c = TAN_K_PI_16[ki];
    let z = (t - c) / (1.0 + t * c);
    let w = z * z;
    let series = z
        * (1.0
            + w * (-1.0 / 3.0
                + w * (1.0 / 5.0
                    + w * (-1.0 / 7.0
                        + w * (1.0 / 9.0
                            + w * (-1.0 / 11.0 + w * (1.0 / 13.0 + w * (-1.0 / 15.0))))))));
    // atan(fl(tan(kπ/16))) differs from kπ/16 by well under 1e-16.
    k * (std::f64::consts::PI / 16.0) + series
}

/// Four-quadrant arctangent of y/x (rad, in [−π, π]) for finite arguments, several
/// times cheaper than the platform's; within 1e-15 of `f64::atan2`. Non-finite
/// arguments and (0, 0) are passed to `f64::atan2`.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    if !(ax.is_finite() && ay.is_finite()) || (ax == 0.0 && ay == 0.0) {
        return y.atan2(x);
    }
    // First octant angle, then unfold by symmetry.
    let a = if ay <= ax {
        atan_unit(ay / ax)
    } else {
        FRAC_PI_2 - atan_unit(ax / ay)
    };
    let a = if x < 0.0 { PI - a } else { a };
    if y < 0.0 || (y == 0.0 && y.is_sign_negative()) {
        -a
    } else {
        a
    }
}

// ---------------------------------------------------------------------------
// Lane kernels for the kinematics. Each is generic over `F`: `false` is plain
// IEEE multiply-then-add (bit-identical to the scalar functions above), `true`
// fuses a·b + c into one FMA and must only be instantiated inside a function
// compiled with `#[target_feature(enable = "avx2,fma")]` (elsewhere `mul_add` is
// a slow library call). The loops run in lockstep over the lanes, so the compiler
// turns them into SSE2 (2 lanes) or AVX2 (4 lanes) vector code.

/// a·b + c, one fused rounding when `F` (see the note above the lane kernels).
#[inline(always)]
pub(crate) fn madd<const F: bool>(a: f64, b: f64, c: f64) -> f64 {
    if F { a.mul_add(b, c) } else { a * b + c }
}

/// True when the host has AVX2 and FMA, i.e. the kinematics may take their
/// `#[target_feature(enable = "avx2,fma")]` instantiation. The standard library
/// caches the CPUID answer, so this is a load and a test after the first call.
#[inline(always)]
pub(crate) fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`kernel`] with [`madd`]. Portable (`F = false`): the same Horner scheme, bit for
/// bit. With FMA: the same polynomials by Estrin's scheme (powers z², z⁴ formed
/// alongside the coefficient pairs), which halves the dependency chain; rounding
/// differs from Horner's by an ulp at most.
#[inline(always)]
fn kernel_f<const F: bool>(x: f64) -> (f64, f64) {
    let z = x * x;
    if F {
        let z2 = z * z;
        let z4 = z2 * z2;
        // sin x = x + x·z·(s0 + s1 z + … + s6 z⁶)
        let s01 = madd::<F>(z, 1.0 / 120.0, -1.0 / 6.0);
        let s23 = madd::<F>(z, 1.0 / 362_880.0, -1.0 / 5040.0);
        let s45 = madd::<F>(z, 1.0 / 6_227_020_800.0, -1.0 / 39_916_800.0);
        let s6 = -1.0 / 1_307_674_368_000.0;
        let lo = madd::<F>(z2, s23, s01);
        let hi = madd::<F>(z2, s6, s45);
        let ps = madd::<F>(z4, hi, lo);
        let s = madd::<F>(x * z, ps, x);
        // cos x = 1 + z·(c0 + c1 z + … + c7 z⁷)
        let c01 = madd::<F>(z, 1.0 / 24.0, -0.5);
        let c23 = madd::<F>(z, 1.0 / 40_320.0, -1.0 / 720.0);
        let c45 = madd::<F>(z, 1.0 / 479_001_600.0, -1.0 / 3_628_800.0);
        let c67 = madd::<F>(z, 1.0 / 20_922_789_888_000.0, -1.0 / 87_178_291_200.0);
        let lo = madd::<F>(z2, c23, c01);
        let hi = madd::<F>(z2, c67, c45);
        let pc = madd::<F>(z4, hi, lo);
        let c = madd::<F>(z, pc, 1.0);
        return (s, c);
    }
    let ps = madd::<F>(z, -1.0 / 1_307_674_368_000.0, 1.0 / 6_227_020_800.0);
    let ps = madd::<F>(z, ps, -1.0 / 39_916_800.0);
    let ps = madd::<F>(z, ps, 1.0 / 362_880.0);
    let ps = madd::<F>(z, ps, -1.0 / 5040.0);
    let ps = madd::<F>(z, ps, 1.0 / 120.0);
    let ps = madd::<F>(z, ps, -1.0 / 6.0);
    let s = x * madd::<F>(z, ps, 1.0);
    let pc = madd::<F>(z, 1.0 / 20_922_789_888_000.0, -1.0 / 87_178_291_200.0);
    let pc = madd::<F>(z, pc, 1.0 / 479_001_600.0);
    let pc = madd::<F>(z, pc, -1.0 / 3_628_800.0);
    let pc = madd::<F>(z, pc, 1.0 / 40_320.0);
    let pc = madd::<F>(z, pc, -1.0 / 720.0);
    let pc = madd::<F>(z, pc, 1.0 / 24.0);
    let pc = madd::<F>(z, pc, -0.5);
    let c = madd::<F>(z, pc, 1.0);
    (s, c)
}

/// Largest |x| (rad) the lane kernels reduce themselves: n·PIO2_1 stays exact.
const FAST_RANGE: f64 = 1_048_576.0;

/// True if every lane is within the range [`sin_cos_lanes`] handles (|x| < 2²⁰,
/// not NaN). Branch-free over the lanes.
#[inline(always)]
pub(crate) fn in_fast_range<const N: usize>(x: &[f64; N]) -> bool {
    let mut ok = true;
    for v in x {
        ok &= v.abs() < FAST_RANGE;
    }
    ok
}

/// (sin, cos) of every lane (rad); every |x| < 2²⁰ (check with [`in_fast_range`]).
/// Branch-free: the quadrant comes from the low bits of the rounding sum, the
/// swap is a select and the signs are XORed in.
#[inline(always)]
pub(crate) fn sin_cos_lanes<const N: usize, const F: bool>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let mut s = [0.0; N];
    let mut c = [0.0; N];
    for i in 0..N {
        // t = n + 1.5·2⁵² holds n in its low mantissa bits.
        let t = madd::<F>(x[i], FRAC_2_PI, MAGIC);
        let n = t - MAGIC;
        let r = if F {
            // Fused: x − n·(π/2)_hi is exact before its one rounding, so two parts
            // of π/2 suffice (the third would add < 1e-30 for |n| < 2²⁰).
            (-n).mul_add(PIO2_LO, (-n).mul_add(PIO2_HI, x[i]))
        } else {
            ((x[i] - n * PIO2_1) - n * PIO2_2) - n * PIO2_3
        };
        let (ks, kc) = kernel_f::<F>(r);
        let q = t.to_bits();
        let swap = q & 1 != 0;
        let (a, b) = if swap { (kc, ks) } else { (ks, kc) };
        s[i] = f64::from_bits(a.to_bits() ^ ((q & 2) << 62));
        c[i] = f64::from_bits(b.to_bits() ^ ((q.wrapping_add(1) & 2) << 62));
    }
    (s, c)
}

/// atan of t ∈ [0, 1] as [`atan_unit`], branch-free for lanes.
#[inline(always)]
fn atan_unit_f<const F: bool>(t: f64) -> f64 {
    let (k, c) = if t > 0.820_678_790_828_660_3 {
        (4.0, TAN_K_PI_16[4])
    } else if t > 0.534_511_135_950_791_6 {
        (3.0, TAN_K_PI_16[3])
    } else if t > 0.303_346_683_607_342_4 {
        (2.0, TAN_K_PI_16[2])
    } else if t > 0.098_491_403_357_164_25 {
        (1.0, TAN_K_PI_16[1])
    } else {
        (0.0, TAN_K_PI_16[0])
    };
    let z = (t - c) / madd::<F>(t, c, 1.0);
    let w = z * z;
    let p = madd::<F>(w, -1.0 / 15.0, 1.0 / 13.0);
    let p = madd::<F>(w, p, -1.0 / 11.0);
    let p = madd::<F>(w, p, 1.0 / 9.0);
    let p = madd::<F>(w, p, -1.0 / 7.0);
    let p = madd::<F>(w, p, 1.0 / 5.0);
    let p = madd::<F>(w, p, -1.0 / 3.0);
    let series = z * madd::<F>(w, p, 1.0);
    madd::<F>(k, std::f64::consts::PI / 16.0, series)
}

/// [`atan2`] of every lane pair (rad). Lanes with a non-finite argument or (0, 0)
/// are redone by `f64::atan2`.
#[inline(always)]
pub(crate) fn atan2_lanes<const N: usize, const F: bool>(y: &[f64; N], x: &[f64; N]) -> [f64; N] {
    use std::f64::consts::{FRAC_PI_2, PI};
    let mut out = [0.0; N];
    let mut bad = false;
    for i in 0..N {
        let (ax, ay) = (x[i].abs(), y[i].abs());
        bad |= !(ax < f64::INFINITY && ay < f64::INFINITY) | (ax == 0.0 && ay == 0.0);
        let swap = ay > ax;
        let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
        let a = atan_unit_f::<F>(num / den);
        let a = if swap { FRAC_PI_2 - a } else { a };
        let a = if x[i] < 0.0 { PI - a } else { a };
        out[i] = a.copysign(y[i]);
    }
    if bad {
        atan2_fix(y, x, &mut out);
    }
    out
}

#[cold]
#[inline(never)]
fn atan2_fix<const N: usize>(y: &[f64; N], x: &[f64; N], out: &mut [f64; N]) {
    for i in 0..N {
        out[i] = atan2(y[i], x[i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atan2_matches_std_in_every_quadrant() {
        let mut worst: f64 = 0.0;
        for i in 0..20_000 {
            let t = i as f64 * 0.000_314_159_3 * 1.000_7;
            for r in [1e-9, 0.3, 1.0, 70.0] {
                let (y, x) = (r * t.sin(), r * t.cos());
                for (yy, xx) in [(y, x), (-y, x), (y, -x), (-y, -x)] {
                    worst = worst.max((atan2(yy, xx) - yy.atan2(xx)).abs());
                }
            }
        }
        assert!(worst < 1e-15, "worst error {worst:e}");
        assert_eq!(atan2(0.0, -1.0), std::f64::consts::PI);
        assert_eq!(atan2(-0.0, -1.0), -std::f64::consts::PI);
        assert_eq!(atan2(0.0, 0.0), 0.0);
        assert!(atan2(f64::NAN, 1.0).is_nan());
        assert_eq!(atan2(1.0, f64::INFINITY), 0.0);
    }

    #[test]
    fn sin_cos_matches_std_within_a_few_ulp() {
        let mut worst: f64 = 0.0;
        let n = 200_000;
        for i in 0..=n {
            let x = -40.0 + 80.0 * i as f64 / n as f64;
            let (s, c) = sin_cos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        }
        assert!(worst < 1e-15, "worst absolute error {worst:e}");
        assert!(sin_cos(f64::NAN).0.is_nan());
        for x in [0.5, 1.5, 2.5, -0.5, -2.4, 3.6, 1e6 + 0.3] {
            let r = round_small(x);
            assert!((r - x).abs() <= 0.5 && r.fract() == 0.0, "{x} → {r}");
        }
        let xs = [0.3, -2.0, 7.5, -11.0, 1.6, 3.2];
        let (s6, c6) = sin_cos_n(&xs);
        for i in 0..6 {
            assert_eq!((s6[i], c6[i]), sin_cos(xs[i]));
        }
        let (s2, _) = sin_cos_n(&[1e9, 0.5]);
        assert_eq!(s2[0], 1e9_f64.sin());
        let big = 1e7_f64;
        assert_eq!(sin_cos(big), big.sin_cos());
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn fused_sin_cos(x: &[f64; 8]) -> ([f64; 8], [f64; 8]) {
        sin_cos_lanes::<8, true>(x)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn fused_atan2(y: &[f64; 8], x: &[f64; 8]) -> [f64; 8] {
        atan2_lanes::<8, true>(y, x)
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn fused_lane_kernels_match_std() {
        if !has_avx2_fma() {
            return;
        }
        let (mut worst_sc, mut worst_at): (f64, f64) = (0.0, 0.0);
        for i in 0..25_000 {
            let x: [f64; 8] =
                std::array::from_fn(|k| -40.0 + 80.0 * (8 * i + k) as f64 / 200_000.0);
            // SAFETY: the host has AVX2 and FMA (checked above).
            let (s, c) = unsafe { fused_sin_cos(&x) };
            let (ys, xs): ([f64; 8], [f64; 8]) = (s.map(|v| v * 3.0), c.map(|v| v * 3.0));
            // SAFETY: as above.
            let a = unsafe { fused_atan2(&ys, &xs) };
            for k in 0..8 {
                worst_sc = worst_sc
                    .max((s[k] - x[k].sin()).abs())
                    .max((c[k] - x[k].cos()).abs());
                worst_at = worst_at.max((a[k] - ys[k].atan2(xs[k])).abs());
            }
        }
        assert!(worst_sc < 1e-15, "sin/cos worst error {worst_sc:e}");
        assert!(worst_at < 1e-15, "atan2 worst error {worst_at:e}");
        // Special lanes: (0, 0), ±0, non-finite go to the standard library.
        let y = [0.0, -0.0, 1.0, f64::NAN, 0.0, -1.0, f64::INFINITY, 2.0];
        let x = [0.0, -1.0, 0.0, 1.0, -0.0, -1e-300, 1.0, f64::NEG_INFINITY];
        // SAFETY: as above.
        let a = unsafe { fused_atan2(&y, &x) };
        for k in 0..8 {
            let want = y[k].atan2(x[k]);
            assert!(
                a[k] == want || (a[k].is_nan() && want.is_nan()),
                "lane {k}: {} vs {want}",
                a[k]
            );
        }
    }
}
