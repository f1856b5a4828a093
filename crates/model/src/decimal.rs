//! Fast fixed-point formatting of `f64` with the bytes of `std`'s `{:.N}`.
//!
//! A scan writes millions of numbers rounded to a few decimals (the rejected rows' path
//! positions, the report's JSON). `std` formats each through Grisu with a Dragon big-number
//! fallback (about 2,000 instructions for `{:.4}`); [`Fixed`] rounds the scaled value in
//! floating point instead and falls back to `std` where that could round differently, so the
//! text is `std`'s byte for byte (tested against `std` on random, tie and edge-case values).
//! (The shortest form `{}` is left to `std`: Ryū's digits were no cheaper on a scan's short
//! coordinates, and differ from std's at ties of 16 or more digits.)

use std::fmt;

/// Most decimals the fast path writes: `10^FAST_DECIMALS_MAX` is exact in `f64`.
const FAST_DECIMALS_MAX: usize = 9;

/// Scaled magnitudes below this (`2^50`) keep a fraction resolution of 1/4 or finer, which the
/// rounding test needs; larger ones take `std`'s path.
const FAST_SCALED_MAX: f64 = (1u64 << 50) as f64;

/// Powers of ten `10^0 ..= 10^FAST_DECIMALS_MAX`, each exact in `f64`.
const POWERS_OF_TEN: [f64; FAST_DECIMALS_MAX + 1] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

/// `f64` shown with a precision (`format!("{:.4}", Fixed(x))`) exactly as `std` shows the bare
/// `f64` with it (`format!("{:.4}", x)`): the same digits, the half-to-even rounding of the exact
/// binary value, the sign of a negative value that rounds to zero, `NaN` and `inf`. Without a
/// precision, or with a width, fill, sign or alternate flag, it is `std`'s formatting unchanged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fixed(pub f64);

impl fmt::Display for Fixed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let plain = f.width().is_none() && !f.sign_plus() && !f.alternate() && !f.sign_aware_zero_pad();
        if let (Some(decimals), true) = (f.precision(), plain) {
            if let Some((units, fraction)) = rounded_parts(self.0, decimals) {
                if self.0.is_sign_negative() {
                    f.write_str("-")?;
                }
                return if decimals == 0 {
                    write!(f, "{units}")
                } else {
                    write!(f, "{units}.{fraction:0decimals$}")
                };
            }
        }
        fmt::Display::fmt(&self.0, f)
    }
}

/// `|v|` rounded half to even at `decimals` decimals as (integer part, fraction digits as an
/// integer), when floating-point rounding of the scaled value provably gives what rounding the
/// exact value gives; `None` otherwise (non-finite, too large, too many decimals, or within a
/// rounding error of a half).
#[inline]
fn rounded_parts(v: f64, decimals: usize) -> Option<(u64, u64)> {
    let scale = *POWERS_OF_TEN.get(decimals)?;
    let scaled = v.abs() * scale;
    // NaN, infinities and magnitudes past the fraction resolution the test needs: std's path.
    if scaled.is_nan() || scaled >= FAST_SCALED_MAX {
        return None;
    }
    // `scaled` is within half an ulp of the exact |v| 10^d (one rounding of an exact product);
    // its fraction `scaled - floor` is exact (both below 2^50, `floor` within 1 of `scaled`).
    let floor = scaled.floor();
    let fraction = scaled - floor;
    // Away from a half by more than the product's rounding error, the exact value rounds to
    // the same integer as `scaled` (near 0 or 1 both round to the nearest integer anyway).
    let ulp = f64::from_bits(scaled.to_bits() + 1) - scaled;
    if (fraction - 0.5).abs() <= 2.0 * ulp {
        return None;
    }
    let rounded = if fraction > 0.5 { floor + 1.0 } else { floor } as u64;
    let unit = scale as u64;
    Some((rounded / unit, rounded % unit))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::SmallRng, Rng, SeedableRng};

    fn check(v: f64, decimals: usize) {
        assert_eq!(
            format!("{:.*}", decimals, Fixed(v)),
            format!("{:.*}", decimals, v),
            "{v:e} ({:#x}) at {decimals} decimals",
            v.to_bits()
        );
    }

    #[test]
    fn gives_std_bytes_on_random_values_of_every_magnitude() {
        let mut rng = SmallRng::seed_from_u64(14);
        for _ in 0..400_000 {
            let magnitude = 10f64.powf(rng.random_range(-12.0..16.0));
            let v = magnitude * rng.random_range(-1.0..1.0);
            check(v, rng.random_range(0..=FAST_DECIMALS_MAX + 2));
        }
        // Any bit pattern, NaNs and infinities included.
        for _ in 0..200_000 {
            check(f64::from_bits(rng.random()), rng.random_range(0..=12));
        }
    }

    #[test]
    fn gives_std_bytes_at_halves_and_their_neighbours() {
        let mut rng = SmallRng::seed_from_u64(9283);
        for (decimals, &scale) in POWERS_OF_TEN.iter().enumerate() {
            for _ in 0..20_000 {
                // k + 1/2 units of the last decimal: exact ties where representable (0.125 at
                // 2 decimals), else the nearest doubles, and a few ulps either side.
                let k = rng.random_range(0..2_000_000_u64) as f64;
                let half = (k + 0.5) / scale;
                let mut v = half;
                for _ in 0..4 {
                    v = f64::from_bits(v.to_bits() - 1);
                }
                for _ in 0..9 {
                    check(v, decimals);
                    check(-v, decimals);
                    v = f64::from_bits(v.to_bits() + 1);
                }
            }
        }
        for v in [0.125, 0.375, 2.5, 0.5, 1.5, 1e-5, 0.00005, 0.99995, 9.99995, 1e15] {
            for decimals in 0..=6 {
                check(v, decimals);
                check(-v, decimals);
            }
        }
    }

    #[test]
    fn the_fast_paths_are_taken_for_everyday_values() {
        // Not only correct through the fallback: the usual coordinates take the fast path.
        for v in [0.1234567, -1.7, 512.25, 1e-4, 0.0] {
            assert!(rounded_parts(v, 4).is_some(), "{v}");
        }
    }

    #[test]
    fn zeros_signs_and_flags_are_stds() {
        for v in [
            0.0,
            -0.0,
            -1e-9,
            1e-9,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN_POSITIVE,
        ] {
            for decimals in 0..=5 {
                check(v, decimals);
            }
            assert_eq!(format!("{}", Fixed(v)), format!("{v}"));
            assert_eq!(format!("{:9.3}", Fixed(v)), format!("{v:9.3}"));
            assert_eq!(format!("{:+.3}", Fixed(v)), format!("{v:+.3}"));
            assert_eq!(format!("{:<12.2}|", Fixed(v)), format!("{v:<12.2}|"));
        }
    }
}
