//! The Fiala brush tyre (DESIGN section 2) and its inverse.
//!
//! With `z = C tan(alpha) / (3 Fmax)` the unsaturated branch factors as
//! `Fy = -sign(alpha) Fmax (1 - (1 - |z|)^3)`, which gives a closed-form inverse and shows that both the
//! force and its slope are continuous at the sliding limit `|z| = 1` (`alpha_sl = atan(3 Fmax / C)`).

/// Lateral tyre force, N, at slip angle `alpha` (rad) for cornering stiffness `c` (N/rad) and capacity
/// `fmax` (N). A capacity of zero or less (the tyre's friction is used up longitudinally) gives no force.
#[inline]
pub fn fiala(alpha: f64, c: f64, fmax: f64) -> f64 {
    if fmax <= 0.0 {
        return 0.0;
    }
    let alpha_sl = (3.0 * fmax / c).atan();
    if alpha.abs() < alpha_sl {
        let t = alpha.tan();
        -c * t + c * c / (3.0 * fmax) * t.abs() * t - c * c * c / (27.0 * fmax * fmax) * t * t * t
    } else {
        -fmax * alpha.signum()
    }
}

/// Fiala force and its partial derivatives `(Fy, dFy/dalpha, dFy/dFmax)`.
#[inline]
pub fn fiala_with_derivatives(alpha: f64, c: f64, fmax: f64) -> (f64, f64, f64) {
    if fmax <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let alpha_sl = (3.0 * fmax / c).atan();
    if alpha.abs() < alpha_sl {
        let t = alpha.tan();
        let sec2 = 1.0 + t * t;
        let z = c * t.abs() / (3.0 * fmax);
        let one_minus_z = 1.0 - z;
        let fy = -c * t + c * c / (3.0 * fmax) * t.abs() * t - c * c * c / (27.0 * fmax * fmax) * t * t * t;
        let dfy_dalpha = -c * one_minus_z * one_minus_z * sec2;
        let dfy_dfmax = -c * c * t.abs() * t / (3.0 * fmax * fmax)
            + 2.0 * c * c * c * t * t * t / (27.0 * fmax * fmax * fmax);
        (fy, dfy_dalpha, dfy_dfmax)
    } else {
        (-fmax * alpha.signum(), 0.0, -alpha.signum())
    }
}

/// The Fiala force as a function of `t = tan(alpha)` instead of `alpha`, N: the same curve (the branch test
/// `|alpha| < alpha_sl` is `|t| < 3 Fmax / C`, `tan` being monotonic), without the `atan`/`tan` round trip.
/// The controller model evaluates its rear tyre this way, where `tan(alpha_r)` is the ratio
/// `(vy - lr psidot) / max(vx, v_min)` it already has.
///
/// Written without branches (both branches are evaluated and one is selected, which gives the same value):
/// the sampler steps several candidates side by side, and straight-line code lets the compiler put their
/// lanes into vector instructions.
#[inline(always)]
pub fn fiala_tan(t: f64, c: f64, fmax: f64) -> f64 {
    let unsaturated =
        -c * t + c * c / (3.0 * fmax) * t.abs() * t - c * c * c / (27.0 * fmax * fmax) * t * t * t;
    let saturated = -fmax * t.signum();
    let force = if t.abs() < 3.0 * fmax / c {
        unsaturated
    } else {
        saturated
    };
    if fmax <= 0.0 { 0.0 } else { force }
}

/// [`fiala_tan`] and its partial derivatives `(Fy, dFy/dt, dFy/dFmax)`.
#[inline]
pub fn fiala_tan_with_derivatives(t: f64, c: f64, fmax: f64) -> (f64, f64, f64) {
    if fmax <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    if t.abs() < 3.0 * fmax / c {
        let z = c * t.abs() / (3.0 * fmax);
        let one_minus_z = 1.0 - z;
        let fy = -c * t + c * c / (3.0 * fmax) * t.abs() * t - c * c * c / (27.0 * fmax * fmax) * t * t * t;
        let dfy_dt = -c * one_minus_z * one_minus_z;
        let dfy_dfmax = -c * c * t.abs() * t / (3.0 * fmax * fmax)
            + 2.0 * c * c * c * t * t * t / (27.0 * fmax * fmax * fmax);
        (fy, dfy_dt, dfy_dfmax)
    } else {
        (-fmax * t.signum(), 0.0, -t.signum())
    }
}

/// Slip angle `alpha` (rad) that makes the Fiala tyre produce `fy` (N); saturates at the sliding limit
/// `-sign(fy) alpha_sl` when `|fy| >= fmax`. Returns 0 when the capacity is zero or less.
#[inline]
pub fn fiala_inverse(fy: f64, c: f64, fmax: f64) -> f64 {
    if fmax <= 0.0 {
        return 0.0;
    }
    let ratio = (fy.abs() / fmax).min(1.0);
    // 1 - (1 - z)^3 = |Fy| / Fmax  =>  z = 1 - cbrt(1 - |Fy| / Fmax)
    let z = 1.0 - (1.0 - ratio).cbrt();
    -fy.signum() * (3.0 * fmax * z / c).atan()
}

#[cfg(test)]
mod tests {
    use super::*;

    const C: f64 = 160_000.0;
    const FMAX: f64 = 5_000.0;

    #[test]
    fn continuous_at_the_sliding_limit() {
        let alpha_sl = (3.0 * FMAX / C).atan();
        for sign in [-1.0, 1.0] {
            let below = fiala(sign * alpha_sl * (1.0 - 1e-12), C, FMAX);
            let at = fiala(sign * alpha_sl, C, FMAX);
            let above = fiala(sign * alpha_sl * (1.0 + 1e-12), C, FMAX);
            assert!((below - at).abs() < 1e-6, "{below} vs {at}");
            assert!((above - at).abs() < 1e-9);
            assert!((at + sign * FMAX).abs() < 1e-9);
        }
    }

    #[test]
    fn slope_is_continuous_at_the_sliding_limit() {
        let alpha_sl = (3.0 * FMAX / C).atan();
        let (_, slope_below, _) = fiala_with_derivatives(alpha_sl * (1.0 - 1e-9), C, FMAX);
        assert!(slope_below.abs() < 1e-3, "{slope_below}");
    }

    #[test]
    fn odd_in_alpha() {
        for i in 0..200 {
            let alpha = -0.4 + 0.8 * f64::from(i) / 199.0;
            assert_eq!(fiala(alpha, C, FMAX), -fiala(-alpha, C, FMAX));
        }
    }

    #[test]
    fn linear_near_zero_slip() {
        let alpha = 1e-7;
        assert!((fiala(alpha, C, FMAX) / alpha + C).abs() / C < 1e-5);
    }

    #[test]
    fn inverse_round_trips_below_saturation() {
        for i in 0..=400 {
            let fy = -0.999 * FMAX + 1.998 * FMAX * f64::from(i) / 400.0;
            let alpha = fiala_inverse(fy, C, FMAX);
            let back = fiala(alpha, C, FMAX);
            assert!(
                (back - fy).abs() <= 1e-9 * FMAX,
                "fy {fy} -> alpha {alpha} -> {back}"
            );
        }
    }

    #[test]
    fn inverse_saturates_at_the_sliding_angle() {
        let alpha_sl = (3.0 * FMAX / C).atan();
        assert!((fiala_inverse(2.0 * FMAX, C, FMAX) + alpha_sl).abs() < 1e-15);
        assert!((fiala_inverse(-2.0 * FMAX, C, FMAX) - alpha_sl).abs() < 1e-15);
        assert_eq!(fiala_inverse(100.0, C, 0.0), 0.0);
    }

    #[test]
    fn the_tangent_form_is_the_same_curve() {
        for i in 0..=2000 {
            let alpha = -0.5 + f64::from(i) / 2000.0;
            let (a, b) = (fiala(alpha, C, FMAX), fiala_tan(alpha.tan(), C, FMAX));
            assert!((a - b).abs() <= 1e-9 * FMAX, "alpha {alpha}: {a} vs {b}");
            let (_, da, dfa) = fiala_with_derivatives(alpha, C, FMAX);
            let (_, dt, dft) = fiala_tan_with_derivatives(alpha.tan(), C, FMAX);
            // dFy/dalpha = dFy/dt * sec^2(alpha)
            let sec2 = 1.0 + alpha.tan().powi(2);
            assert!((da - dt * sec2).abs() <= 1e-6 * C, "alpha {alpha}");
            assert!((dfa - dft).abs() <= 1e-9);
        }
        assert_eq!(fiala_tan(0.3, C, 0.0), 0.0);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        for i in 0..100 {
            let alpha = -0.2 + 0.4 * (f64::from(i) + 0.5) / 100.0;
            let (_, da, df) = fiala_with_derivatives(alpha, C, FMAX);
            let h = 1e-7;
            let fd_a = (fiala(alpha + h, C, FMAX) - fiala(alpha - h, C, FMAX)) / (2.0 * h);
            let hf = 1e-3;
            let fd_f = (fiala(alpha, C, FMAX + hf) - fiala(alpha, C, FMAX - hf)) / (2.0 * hf);
            assert!(
                (da - fd_a).abs() <= 1e-5 * C.max(da.abs()),
                "alpha {alpha}: {da} vs {fd_a}"
            );
            assert!((df - fd_f).abs() <= 1e-5, "alpha {alpha}: {df} vs {fd_f}");
        }
    }
}
