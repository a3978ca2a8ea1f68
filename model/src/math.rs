//! The elementary function the controller model's step needs, `sin_cos`, written so that it is the same
//! function, bit for bit, in every build on every CPU and in every lane of a vector (and the lanes' helpers
//! [`each`], [`larger`], [`smaller`], [`sign_of`]):
//!
//! - only IEEE-754 double additions, subtractions and multiplications (each correctly rounded, never
//!   contracted into a fused multiply-add: Rust does not contract, and none is written), plus exact bit
//!   operations on the result; no library call, no table, no branch, no runtime choice of instructions;
//! - [`sin_cos`] for one value and [`sin_cos_lanes`] for `L` values run the very same code (one inlined
//!   function per lane), so a lane's result is the scalar result; the lane version is branch-free so the
//!   compiler turns the `L` copies into vector instructions (two doubles per SSE2 register on x86-64).
//!
//! Why: the sampler rolls out about 1000 candidates per tick through `ControllerModel::step`, four or
//! eight at a time, and must store the model's own next state (DESIGN 5.4); the library's `sin_cos` is one
//! call per value that no compiler vectorises, and its bits may differ between C libraries. The optimizer, the
//! checker's consistency test and the sampler all call the model, so they all use this function.
//!
//! Method (fdlibm's, as in FreeBSD's and musl's `sin`/`cos`): `n = round(a 2/pi)` by adding and removing
//! `1.5 * 2^52`; `a - n pi/2` by Cody-Waite with `pi/2` in three pieces of 33, 33 and 53 bits (fdlibm's
//! `__ieee754_rem_pio2`, its second round always taken), kept as a head and a tail; then fdlibm's kernel
//! polynomials `__kernel_sin` (degree 13) and `__kernel_cos` (degree 14) on `[-pi/4, pi/4]`, and the
//! quadrant `n mod 4` picks and signs them.
//!
//! Accuracy (test `accuracy_against_a_double_double_reference`, 400 000 arguments against a reference in
//! double-double arithmetic): at most 1 ulp (largest error found 0.8 ulp for `|a| <= 2 pi`, the same up to
//! `|a| = 1e5`); exact at 0; `sin` of a tiny `a` is `a`. The reduction is exact for `|a| < 2^20 pi/2`
//! (about 1.6e6 rad); beyond it the result is still deterministic but loses accuracy, and beyond about
//! 7e15 rad it is meaningless (a heading no vehicle state has). A non-finite argument gives NaN.

// The constants are written as fdlibm prints them (17+ digits), so that they can be compared with its
// source; each parses to the double fdlibm gives in hex.
#![allow(clippy::excessive_precision)]

/// `2 / pi`.
const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
/// `1.5 * 2^52`: adding and subtracting it rounds a double below `2^51` in magnitude to the nearest
/// integer (ties to even), and leaves that integer in the low bits of the sum's representation.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// The first 33 bits of `pi/2`: `n * PIO2_1` is exact for `|n| < 2^20`.
const PIO2_1: f64 = 1.570_796_326_734_125_614_17;
/// The next 33 bits of `pi/2`.
const PIO2_2: f64 = 6.077_100_506_303_965_976_60e-11;
/// `pi/2 - (PIO2_1 + PIO2_2)`, rounded.
const PIO2_2T: f64 = 2.022_266_248_795_950_631_54e-21;

// fdlibm's `__kernel_sin` coefficients.
const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;
// fdlibm's `__kernel_cos` coefficients (FreeBSD's version, which needs no branch on |x|).
const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `(sin a, cos a)` of one lane: straight-line code, so `L` copies side by side vectorise.
#[inline(always)]
fn sin_cos_one(a: f64) -> (f64, f64) {
    // n = round(a 2/pi); the integer n sits in the low bits of `t`.
    let t = a * FRAC_2_PI + ROUND;
    let quadrant = t.to_bits();
    let n = t - ROUND;
    // y = a - n pi/2 as head y0 + tail y1. `a - n PIO2_1` is exact (the product is exact and cancels
    // against a); the rest carries the error of each step into the tail.
    let r0 = a - n * PIO2_1;
    let w0 = n * PIO2_2;
    let r1 = r0 - w0;
    let w1 = n * PIO2_2T - ((r0 - r1) - w0);
    let y0 = r1 - w1;
    let y1 = (r1 - y0) - w1;

    let z = y0 * y0;
    let w = z * z;
    // __kernel_sin(y0, y1)
    let rs = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * y0;
    let sin = y0 - ((z * (0.5 * y1 - v * rs) - y1) - v * S1);
    // __kernel_cos(y0, y1)
    let rc = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_minus = 1.0 - hz;
    let cos = one_minus + (((1.0 - one_minus) - hz) + (z * rc - y0 * y1));

    // Quadrant n mod 4: 1 and 3 swap sine and cosine; sin changes sign in 2 and 3, cos in 1 and 2.
    let swap = quadrant & 1 != 0;
    let (s, c) = if swap { (cos, sin) } else { (sin, cos) };
    let sin_sign = (quadrant & 2) << 62;
    let cos_sign = (quadrant.wrapping_add(1) & 2) << 62;
    (
        f64::from_bits(s.to_bits() ^ sin_sign),
        f64::from_bits(c.to_bits() ^ cos_sign),
    )
}

/// `(sin a, cos a)`, a in rad; see the module documentation for the accuracy. The same bits as lane `i`
/// of [`sin_cos_lanes`] for `a = a[i]`.
#[inline]
pub fn sin_cos(a: f64) -> (f64, f64) {
    sin_cos_one(a)
}

/// `(sin a[i], cos a[i])` for each lane `i`, each bit for bit [`sin_cos`]`(a[i])`, in vector instructions.
/// Left to the compiler to inline or not: it keeps it out of line in the sampler's portable roll-out, where
/// inlining measured slower (docs/PERFORMANCE.md); see [`sin_cos_lanes_inlined`].
#[inline]
pub fn sin_cos_lanes<const L: usize>(a: [f64; L]) -> ([f64; L], [f64; L]) {
    sin_cos_lanes_inlined(a)
}

/// [`sin_cos_lanes`] always inlined, so that it runs in the caller's instructions: in the AVX2 and AVX-512
/// roll-outs one 256-bit operation per step of the method instead of two SSE2 ones (out of line it is
/// compiled for the build's baseline).
#[inline(always)]
pub fn sin_cos_lanes_inlined<const L: usize>(a: [f64; L]) -> ([f64; L], [f64; L]) {
    let mut sin = [0.0; L];
    let mut cos = [0.0; L];
    for i in 0..L {
        (sin[i], cos[i]) = sin_cos_one(a[i]);
    }
    (sin, cos)
}

/// `a.max(b)` for a non-NaN `a` and a `b` that is not a constant, bit for bit (test
/// `the_selects_are_max_and_min_for_a_non_nan_first_argument`), without `f64::max`'s test of `a` for NaN:
/// a compare and a select, where `f64::max` of a variable takes three vector instructions. A NaN `a` is
/// returned as it is, so a NaN state stays NaN (the checker rejects it as malformed) instead of being
/// replaced by `b`. Of two zeros it gives `a`, as the compiler's general lowering of `f64::max` does. Where
/// `b` is a literal, `f64::max` is one instruction already and gives `b` of two zeros, so those places keep
/// `max` (`(-0.0).max(0.0)` is `+0.0` there, `larger(-0.0, 0.0)` is `-0.0`).
#[inline(always)]
pub fn larger(a: f64, b: f64) -> f64 {
    if b > a { b } else { a }
}

/// `a.min(b)` for a non-NaN `a` and a `b` that is not a constant, as [`larger`] is `max`.
#[inline(always)]
pub fn smaller(a: f64, b: f64) -> f64 {
    if b < a { b } else { a }
}

/// `f64::signum` for a non-NaN `a` (`-1.0` for `-0.0`, as `signum` gives), without its NaN test: `1.0`
/// with the sign bit of `a`.
#[inline(always)]
pub fn sign_of(a: f64) -> f64 {
    1.0f64.copysign(a)
}

/// `[f(0), .., f(L - 1)]` by a plain counted loop: with straight-line `f`, the compiler computes the lanes
/// in vector instructions (more reliably than through `std::array::from_fn`).
#[inline(always)]
pub fn each<const L: usize>(f: impl Fn(usize) -> f64) -> [f64; L] {
    let mut out = [0.0; L];
    for (i, slot) in out.iter_mut().enumerate() {
        *slot = f(i);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An unevaluated sum `hi + lo` with `|lo| <= ulp(hi) / 2`: about 106 bits.
    #[derive(Clone, Copy, Debug)]
    struct Dd {
        hi: f64,
        lo: f64,
    }

    fn two_sum(a: f64, b: f64) -> Dd {
        let s = a + b;
        let bb = s - a;
        Dd {
            hi: s,
            lo: (a - (s - bb)) + (b - bb),
        }
    }

    fn two_prod(a: f64, b: f64) -> Dd {
        let p = a * b;
        // f64::mul_add is the correctly rounded fused operation on every platform: exact error of a * b.
        Dd {
            hi: p,
            lo: a.mul_add(b, -p),
        }
    }

    impl Dd {
        fn from(a: f64) -> Self {
            Dd { hi: a, lo: 0.0 }
        }
        fn add(self, o: Dd) -> Dd {
            let s = two_sum(self.hi, o.hi);
            let lo = s.lo + self.lo + o.lo;
            two_sum(s.hi, lo)
        }
        fn neg(self) -> Dd {
            Dd {
                hi: -self.hi,
                lo: -self.lo,
            }
        }
        fn mul(self, o: Dd) -> Dd {
            let p = two_prod(self.hi, o.hi);
            let lo = p.lo + (self.hi * o.lo + self.lo * o.hi);
            two_sum(p.hi, lo)
        }
        /// `self / k` to about 106 bits: the quotient's head, then the exact remainder divided again.
        fn div(self, k: f64) -> Dd {
            let q = self.hi / k;
            let p = two_prod(q, k);
            let rest = (((self.hi - p.hi) - p.lo) + self.lo) / k;
            two_sum(q, rest)
        }
    }

    /// `(sin a, cos a)` in double-double: `a - n pi/2` with pi/2 to about 150 bits, then Taylor series.
    fn reference(a: f64) -> (Dd, Dd) {
        // pi/2 = P1 + P2 + P3 + P3T (fdlibm's pio2_1, pio2_2, pio2_3, pio2_3t)
        const P3: f64 = 2.022_266_248_711_166_455_80e-21;
        const P3T: f64 = 8.478_427_660_368_899_569_97e-32;
        let n = (a * FRAC_2_PI).round();
        let mut r = two_sum(a, -(n * PIO2_1));
        r = r.add(Dd::from(-(n * PIO2_2)));
        r = r.add(Dd::from(-(n * P3)));
        r = r.add(two_prod(n, P3T).neg());
        let r2 = r.mul(r);
        // sin r = r - r^3/3! + ..., cos r = 1 - r^2/2! + ..., to r^27 and r^28 (below 1e-30 for |r| <= pi/4)
        let (mut sin, mut cos) = (Dd::from(0.0), Dd::from(0.0));
        let mut term_s = r;
        let mut term_c = Dd::from(1.0);
        for k in 0..14 {
            sin = sin.add(term_s);
            cos = cos.add(term_c);
            let (ks, kc) = (
                f64::from(2 * k + 2) * f64::from(2 * k + 3),
                f64::from(2 * k + 1) * f64::from(2 * k + 2),
            );
            term_s = term_s.mul(r2).neg().div(ks);
            term_c = term_c.mul(r2).neg().div(kc);
        }
        match (n as i64).rem_euclid(4) {
            0 => (sin, cos),
            1 => (cos, sin.neg()),
            2 => (sin.neg(), cos.neg()),
            _ => (cos.neg(), sin),
        }
    }

    fn ulps(got: f64, want: Dd) -> f64 {
        let err = (got - want.hi) - want.lo;
        let ulp = if want.hi == 0.0 {
            f64::from_bits(1)
        } else {
            let e = ((want.hi.abs().to_bits() >> 52) as i32) - 1075;
            2f64.powi(e.max(-1074))
        };
        (err / ulp).abs()
    }

    /// A deterministic spread of numbers in [lo, hi) (a Weyl sequence; no RNG needed).
    fn spread(i: usize, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (i as f64 * 0.618_033_988_749_895).fract()
    }

    #[test]
    fn accuracy_against_a_double_double_reference() {
        let mut worst = [0.0f64; 2];
        let mut check = |a: f64, bound: f64| {
            let (s, c) = sin_cos(a);
            let (rs, rc) = reference(a);
            let (es, ec) = (ulps(s, rs), ulps(c, rc));
            assert!(
                es <= bound && ec <= bound,
                "a = {a:e}: sin {es} ulp, cos {ec} ulp"
            );
            worst = [worst[0].max(es), worst[1].max(ec)];
        };
        for i in 0..200_000 {
            check(
                spread(i, -2.0 * std::f64::consts::PI, 2.0 * std::f64::consts::PI),
                1.0,
            );
        }
        // small headings, where the model spends its time, and the edges of the kernel's interval
        for i in 0..100_000 {
            check(spread(i, -0.8, 0.8), 1.0);
        }
        for i in 0..100_000 {
            check(spread(i, -1e5, 1e5), 1.0);
        }
        // for comparison: the C library's, and how often the two differ at all
        let (mut libm_worst, mut differ) = (0.0f64, 0);
        for i in 0..200_000 {
            let a = spread(i, -0.8, 0.8);
            let (rs, rc) = reference(a);
            let (s, c) = a.sin_cos();
            libm_worst = libm_worst.max(ulps(s, rs)).max(ulps(c, rc));
            differ += usize::from(sin_cos(a) != (s, c));
        }
        eprintln!(
            "worst errors {worst:?} ulp; library {libm_worst} ulp; differs from it at {differ} of 200000"
        );
        assert!(worst[0] < 0.9 && worst[1] < 0.9, "worst errors {worst:?} ulp");
    }

    #[test]
    fn the_selects_are_max_and_min_for_a_non_nan_first_argument() {
        use std::hint::black_box;
        let mut values = vec![
            0.0,
            -0.0,
            1e-310,
            -1e-310,
            1.0,
            -1.0,
            2.5e7,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        values.extend((0..200).map(|i| spread(i, -20.0, 20.0)));
        let seconds: Vec<f64> = values.iter().copied().chain([f64::NAN]).collect();
        for &a in &values {
            for &b in &seconds {
                let (a, b) = (black_box(a), black_box(b));
                // Of two zeros, which one `f64::max` of two variables gives is the compiler's lowering
                // (on x86-64 the first argument, as `larger` gives everywhere).
                if a == 0.0 && b == 0.0 && !cfg!(target_arch = "x86_64") {
                    continue;
                }
                assert_eq!(larger(a, b).to_bits(), a.max(b).to_bits(), "larger({a:e}, {b:e})");
                assert_eq!(
                    smaller(a, b).to_bits(),
                    a.min(b).to_bits(),
                    "smaller({a:e}, {b:e})"
                );
            }
            assert_eq!(sign_of(a).to_bits(), a.signum().to_bits(), "sign_of({a:e})");
        }
        // A NaN first argument is passed on, not replaced (the difference from `f64::max`).
        assert!(larger(f64::NAN, 1.0).is_nan() && smaller(f64::NAN, 1.0).is_nan());
    }

    #[test]
    fn special_values() {
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(1e-300);
        assert_eq!((s, c), (1e-300, 1.0));
        for a in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(a);
            assert!(s.is_nan() && c.is_nan(), "{a}");
        }
        // odd and even, exactly
        for i in 0..10_000 {
            let a = spread(i, 0.0, 50.0);
            let ((s, c), (sn, cn)) = (sin_cos(a), sin_cos(-a));
            assert_eq!((s.to_bits(), c.to_bits()), ((-sn).to_bits(), cn.to_bits()), "{a}");
        }
    }

    #[test]
    fn lanes_are_the_scalar_function_bit_for_bit() {
        let mut values: Vec<f64> = (0..40_000).map(|i| spread(i, -10.0, 10.0)).collect();
        values.extend((0..4_000).map(|i| spread(i, -1e6, 1e6)));
        values.extend([
            0.0,
            -0.0,
            1e-310,
            std::f64::consts::FRAC_PI_4,
            -std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::PI,
            1e17,
            f64::NAN,
            f64::INFINITY,
        ]);
        while !values.len().is_multiple_of(8) {
            values.push(0.25);
        }
        for chunk in values.chunks_exact(8) {
            let four: [f64; 4] = chunk[..4].try_into().unwrap();
            let eight: [f64; 8] = chunk.try_into().unwrap();
            let (s4, c4) = sin_cos_lanes(four);
            let (s8, c8) = sin_cos_lanes(eight);
            for (i, &a) in chunk.iter().enumerate() {
                let (s, c) = sin_cos(a);
                assert_eq!(
                    (s8[i].to_bits(), c8[i].to_bits()),
                    (s.to_bits(), c.to_bits()),
                    "{a}"
                );
                if i < 4 {
                    assert_eq!(
                        (s4[i].to_bits(), c4[i].to_bits()),
                        (s.to_bits(), c.to_bits()),
                        "{a}"
                    );
                }
            }
        }
    }
}
