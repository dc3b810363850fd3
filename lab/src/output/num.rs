//! Fast number text for the output writers, byte for byte what `format!("{}", v)`
//! writes.
//!
//! Rust's `Display` of an `f64` prints the shortest decimal digits that read back
//! as the same number (round trip), laid out without an exponent: `0.000123`,
//! `1234.5`, `1` (no `.0`), `-0`, `NaN`, `inf`, `-inf`. [`push_f64`] gets the same
//! shortest digits from Ryū (Adams 2018, the `ryu` crate: shortest, and of the
//! shortest the nearest to the exact value, as Rust's Grisu/Dragon4 pick) and lays
//! them out the same way, into a byte buffer without going through `fmt`. The
//! test `push_f64_writes_what_display_writes` compares the two on the special
//! values, on decimal-looking values of every magnitude the lab writes and on
//! random bit patterns.

/// Appends `v` to `out` exactly as `format!("{v}")` would write it.
pub fn push_f64(out: &mut Vec<u8>, v: f64) {
    if !v.is_finite() {
        out.extend_from_slice(if v.is_nan() {
            b"NaN"
        } else if v > 0.0 {
            b"inf"
        } else {
            b"-inf"
        });
        return;
    }
    if v == 0.0 {
        out.extend_from_slice(if v.is_sign_negative() { b"-0" } else { b"0" });
        return;
    }
    let mut buf = ryu::Buffer::new();
    let s = buf.format_finite(v).as_bytes();
    // Fast path: Ryū's plain notation (1e-5 ≤ |v| < 1e16) is Display's but for
    // the `.0` of whole numbers, when no tie can be (a tie needs a binary
    // fraction of at most 26 bits, see [`exact_tie`]).
    if binary_exponent(v) < -26 && !s.contains(&b'e') {
        out.extend_from_slice(s.strip_suffix(b".0").unwrap_or(s));
        return;
    }
    let (neg, s) = match s.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, s),
    };
    // Ryū writes `d.ddd`, `0.000ddd` or `d.ddde±x`: collect the significant
    // digits and the position of the decimal point relative to their start.
    let (mant, exp) = match s.iter().position(|&b| b == b'e') {
        Some(i) => (&s[..i], parse_exp(&s[i + 1..])),
        None => (s, 0),
    };
    let mut digits = [0u8; 32];
    let mut n = 0usize;
    let mut point: i32 = 0;
    let mut seen_point = false;
    let mut leading = true;
    for &b in mant {
        if b == b'.' {
            seen_point = true;
            continue;
        }
        if !seen_point {
            point += 1;
        }
        if leading && b == b'0' {
            point -= 1;
            continue;
        }
        leading = false;
        digits[n] = b;
        n += 1;
    }
    while n > 0 && digits[n - 1] == b'0' {
        n -= 1;
    }
    let point = point + exp;
    // Of two shortest candidates equally near `v`, Ryū keeps the even one and
    // Rust the one above (in magnitude): only an exact tie tells them apart.
    if n > 0 && (digits[n - 1] - b'0').is_multiple_of(2) && exact_tie(v.abs(), &digits[..n], point)
    {
        digits[n - 1] += 1;
    }
    if neg {
        out.push(b'-');
    }
    let digits = &digits[..n];
    if point <= 0 {
        out.extend_from_slice(b"0.");
        out.extend(std::iter::repeat_n(b'0', (-point) as usize));
        out.extend_from_slice(digits);
    } else if point as usize >= n {
        out.extend_from_slice(digits);
        out.extend(std::iter::repeat_n(b'0', point as usize - n));
    } else {
        let p = point as usize;
        out.extend_from_slice(&digits[..p]);
        out.push(b'.');
        out.extend_from_slice(&digits[p..]);
    }
}

/// Whether `a` (> 0, finite) lies exactly halfway between `0.digits × 10^point`
/// and the next decimal of that length above it.
///
/// With a = m·2^e (m odd) and the midpoint mid·10^s (mid = digits·10 + 5, odd
/// times 5), equality needs the powers of two to match, s = e (a's binary
/// fraction ends where the midpoint's decimal one does), and then m·5^−s = mid
/// (s < 0) or m = mid·5^s (s ≥ 0). Nearly every number fails the first test;
/// mid < 10¹⁸ and m < 2⁵³ bound the powers of 5 that can match.
fn exact_tie(a: f64, digits: &[u8], point: i32) -> bool {
    let (m, e) = odd_mantissa(a);
    let s = point - digits.len() as i32 - 1;
    if s != e {
        return false;
    }
    let mid = digits
        .iter()
        .fold(0u128, |x, &d| x * 10 + u128::from(d - b'0'))
        * 10
        + 5;
    let m = u128::from(m);
    if s < 0 {
        -s <= 26 && m * 5u128.pow((-s) as u32) == mid
    } else {
        s <= 23 && mid * 5u128.pow(s as u32) == m
    }
}

/// a = m·2^e with m odd (a finite, ≠ 0; the sign is ignored).
fn odd_mantissa(a: f64) -> (u64, i32) {
    let bits = a.to_bits() & !(1 << 63);
    let (m, e) = match (bits >> 52) as i32 {
        0 => (bits & ((1 << 52) - 1), -1074),
        x => (bits & ((1 << 52) - 1) | (1 << 52), x - 1075),
    };
    let tz = m.trailing_zeros() as i32;
    (m >> tz, e + tz)
}

/// The e of [`odd_mantissa`].
fn binary_exponent(a: f64) -> i32 {
    odd_mantissa(a).1
}

fn parse_exp(s: &[u8]) -> i32 {
    let (neg, s) = match s.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, s),
    };
    let e = s.iter().fold(0i32, |a, &b| a * 10 + i32::from(b - b'0'));
    if neg { -e } else { e }
}

/// Appends a `u8`/`bool`-like small integer.
pub fn push_u64(out: &mut Vec<u8>, mut v: u64) {
    let mut buf = [0u8; 20];
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    out.extend_from_slice(&buf[i..]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ours(v: f64) -> String {
        let mut b = Vec::new();
        push_f64(&mut b, v);
        String::from_utf8(b).unwrap()
    }

    #[test]
    fn push_f64_writes_what_display_writes() {
        let specials = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            0.3,
            0.1 + 0.2,
            1e-7,
            1.5e-300,
            f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            f64::MIN,
            1e15,
            1e16,
            1.2345e16,
            1e21,
            123456789.0,
            f64::EPSILON,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            std::f64::consts::PI,
            9007199254740993.0,
            1_041_579_818_530.781_3,
            -170_661_815_460_699.13,
        ];
        for v in specials {
            assert_eq!(ours(v), format!("{v}"), "{v:e}");
        }
        // Values of every decade, as a simulation produces them.
        let mut rng = teleop_core::rng::Rng::new(3);
        for e in -30..=30 {
            for _ in 0..2000 {
                let v = (rng.uniform() - 0.5) * 10f64.powi(e);
                assert_eq!(ours(v), format!("{v}"), "{v:e}");
                let short = (v * 1e4).round() / 1e4;
                assert_eq!(ours(short), format!("{short}"), "{short:e}");
            }
        }
        for k in 0..100_000u64 {
            let v = k as f64 * 0.001;
            assert_eq!(ours(v), format!("{v}"), "{v:e}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200_000))]
        #[test]
        fn push_f64_matches_display_on_random_bit_patterns(bits in any::<u64>()) {
            let v = f64::from_bits(bits);
            prop_assert_eq!(ours(v), format!("{}", v));
        }
    }

    #[test]
    fn push_u64_writes_decimal() {
        for v in [0u64, 1, 9, 10, 99, 100, 12345, u64::MAX] {
            let mut b = Vec::new();
            push_u64(&mut b, v);
            assert_eq!(String::from_utf8(b).unwrap(), v.to_string());
        }
    }
}
