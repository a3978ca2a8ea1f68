//! Two `f64` lanes: SSE2 on x86-64 (part of the baseline instruction set of every x86-64 CPU, so chosen at
//! compile time: no runtime dispatch), two scalars elsewhere. Only additions, subtractions and
//! multiplications, never fused: each lane rounds exactly as the scalar expression would, so a solve's
//! bits do not depend on which of the two implementations, or which CPU, runs it.
//!
//! The Riccati kernels keep their stage matrices as columns of `F2` (a 6-vector is `[F2; 3]`, an
//! 8-vector `[F2; 4]`): the compiler's auto-vectorisation left most of those products scalar.

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
mod imp {
    use core::arch::x86_64::{
        __m128d, _mm_add_pd, _mm_andnot_pd, _mm_cvtsd_f64, _mm_div_pd, _mm_max_pd, _mm_mul_pd, _mm_set_pd,
        _mm_set1_pd, _mm_setzero_pd, _mm_sub_pd, _mm_unpackhi_pd, _mm_unpacklo_pd,
    };

    #[derive(Debug, Clone, Copy)]
    #[repr(transparent)]
    pub struct F2(__m128d);

    impl F2 {
        #[inline(always)]
        pub fn zero() -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_setzero_pd()) }
        }
        #[inline(always)]
        pub fn new(lo: f64, hi: f64) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_set_pd(hi, lo)) }
        }
        #[inline(always)]
        pub fn splat(v: f64) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_set1_pd(v)) }
        }
        #[inline(always)]
        pub fn lo(self) -> f64 {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { _mm_cvtsd_f64(self.0) }
        }
        #[inline(always)]
        pub fn hi(self) -> f64 {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { _mm_cvtsd_f64(_mm_unpackhi_pd(self.0, self.0)) }
        }
        /// Both lanes set to the low lane.
        #[inline(always)]
        pub fn dup_lo(self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_unpacklo_pd(self.0, self.0)) }
        }
        /// Both lanes set to the high lane.
        #[inline(always)]
        pub fn dup_hi(self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_unpackhi_pd(self.0, self.0)) }
        }
        /// `[self.lo, o.lo]`.
        #[inline(always)]
        pub fn join_lo(self, o: Self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_unpacklo_pd(self.0, o.0)) }
        }
        /// `[self.hi, o.hi]`.
        #[inline(always)]
        pub fn join_hi(self, o: Self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_unpackhi_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn add(self, o: Self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_add_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn sub(self, o: Self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_sub_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn mul(self, o: Self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_mul_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn div(self, o: Self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_div_pd(self.0, o.0)) }
        }
        /// Lane by lane `if self > o { self } else { o }` (`maxpd`: the second operand when unordered).
        #[inline(always)]
        pub fn max(self, o: Self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_max_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn abs(self) -> Self {
            // SAFETY: SSE2 is enabled at compile time (`cfg` above; every x86-64 CPU has it).
            unsafe { F2(_mm_andnot_pd(_mm_set1_pd(-0.0), self.0)) }
        }
    }
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
mod imp {
    #[derive(Debug, Clone, Copy)]
    #[repr(C, align(16))]
    pub struct F2([f64; 2]);

    impl F2 {
        #[inline(always)]
        pub fn zero() -> Self {
            F2([0.0; 2])
        }
        #[inline(always)]
        pub fn new(lo: f64, hi: f64) -> Self {
            F2([lo, hi])
        }
        #[inline(always)]
        pub fn splat(v: f64) -> Self {
            F2([v, v])
        }
        #[inline(always)]
        pub fn lo(self) -> f64 {
            self.0[0]
        }
        #[inline(always)]
        pub fn hi(self) -> f64 {
            self.0[1]
        }
        #[inline(always)]
        pub fn dup_lo(self) -> Self {
            F2([self.0[0]; 2])
        }
        #[inline(always)]
        pub fn dup_hi(self) -> Self {
            F2([self.0[1]; 2])
        }
        #[inline(always)]
        pub fn join_lo(self, o: Self) -> Self {
            F2([self.0[0], o.0[0]])
        }
        #[inline(always)]
        pub fn join_hi(self, o: Self) -> Self {
            F2([self.0[1], o.0[1]])
        }
        #[inline(always)]
        pub fn add(self, o: Self) -> Self {
            F2([self.0[0] + o.0[0], self.0[1] + o.0[1]])
        }
        #[inline(always)]
        pub fn sub(self, o: Self) -> Self {
            F2([self.0[0] - o.0[0], self.0[1] - o.0[1]])
        }
        #[inline(always)]
        pub fn mul(self, o: Self) -> Self {
            F2([self.0[0] * o.0[0], self.0[1] * o.0[1]])
        }
        #[inline(always)]
        pub fn div(self, o: Self) -> Self {
            F2([self.0[0] / o.0[0], self.0[1] / o.0[1]])
        }
        #[inline(always)]
        pub fn max(self, o: Self) -> Self {
            let m = |a: f64, b: f64| if a > b { a } else { b };
            F2([m(self.0[0], o.0[0]), m(self.0[1], o.0[1])])
        }
        #[inline(always)]
        pub fn abs(self) -> Self {
            F2([self.0[0].abs(), self.0[1].abs()])
        }
    }
}

pub use imp::F2;

impl Default for F2 {
    #[inline(always)]
    fn default() -> Self {
        F2::zero()
    }
}

impl From<[f64; 2]> for F2 {
    #[inline(always)]
    fn from(v: [f64; 2]) -> Self {
        F2::new(v[0], v[1])
    }
}

impl From<F2> for [f64; 2] {
    #[inline(always)]
    fn from(v: F2) -> Self {
        [v.lo(), v.hi()]
    }
}

/// The sum of both lanes.
#[inline(always)]
pub fn sum(v: F2) -> f64 {
    v.lo() + v.hi()
}

/// A column of `2 N` numbers.
pub type Col<const N: usize> = [F2; N];

/// `y + a x` lane by lane (`a` in both lanes).
#[inline(always)]
pub fn axpy<const N: usize>(y: &mut Col<N>, a: F2, x: &Col<N>) {
    for i in 0..N {
        y[i] = y[i].add(a.mul(x[i]));
    }
}

/// The column as numbers.
#[inline(always)]
pub fn to_array<const N: usize, const M: usize>(c: &Col<N>) -> [f64; M] {
    let mut out = [0.0; M];
    for i in 0..N {
        out[2 * i] = c[i].lo();
        out[2 * i + 1] = c[i].hi();
    }
    out
}

/// Numbers as a column.
#[inline(always)]
pub fn from_array<const N: usize, const M: usize>(v: &[f64; M]) -> Col<N> {
    let mut out = [F2::zero(); N];
    for i in 0..N {
        out[i] = F2::new(v[2 * i], v[2 * i + 1]);
    }
    out
}

/// Entry `i` of a column in both lanes.
#[inline(always)]
pub fn broadcast<const N: usize>(c: &Col<N>, i: usize) -> F2 {
    let v = c[i / 2];
    if i.is_multiple_of(2) {
        v.dup_lo()
    } else {
        v.dup_hi()
    }
}

/// `sum_i a_i b_i` (lane-wise products summed per lane, then the two lanes).
#[inline(always)]
pub fn dot<const N: usize>(a: &Col<N>, b: &Col<N>) -> f64 {
    let mut acc = a[0].mul(b[0]);
    for i in 1..N {
        acc = acc.add(a[i].mul(b[i]));
    }
    acc.lo() + acc.hi()
}
