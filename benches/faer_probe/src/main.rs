//! faer against nalgebra at small dense sizes: the Cholesky factorisation and solve of an `n x n` SPD
//! block (`n = 6 + 2 M`: the condensed Hessian of `M` stages' inputs and the block's initial state), and the
//! product `P [A B]` (6 x 6 times 6 x (6 + 2 M)) that dominates a Riccati stage. Median of repeated runs.

use std::hint::black_box;
use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{LltRegularization, cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::cholesky::llt::solve::solve_in_place;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use nalgebra::{SMatrix, SVector};

/// Repetitions per sample (`PROBE_REPS`, default 20000; a few hundred under callgrind).
fn reps() -> usize {
    std::env::var("PROBE_REPS").ok().and_then(|v| v.parse().ok()).unwrap_or(20_000)
}

fn spd(n: usize) -> Vec<f64> {
    // A' A + n I with a fixed pseudo-random A.
    let mut a = vec![0.0; n * n];
    let mut x = 0.5_f64;
    for v in &mut a {
        x = (x * 3.7 + 0.13).fract();
        *v = x - 0.5;
    }
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let mut s = 0.0;
            for k in 0..n {
                s += a[k * n + i] * a[k * n + j];
            }
            m[j * n + i] = s + if i == j { n as f64 } else { 0.0 };
        }
    }
    m
}

fn median(mut t: Vec<f64>) -> f64 {
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn time(mut f: impl FnMut()) -> f64 {
    let reps = reps();
    let mut samples = Vec::new();
    for _ in 0..15 {
        let started = Instant::now();
        for _ in 0..reps {
            f();
        }
        samples.push(started.elapsed().as_secs_f64() * 1e9 / reps as f64);
    }
    median(samples)
}

#[inline(never)]
fn faer_llt(n: usize) -> f64 {
    let template = spd(n);
    let src = Mat::<f64>::from_fn(n, n, |i, j| template[j * n + i]);
    let mut a = Mat::<f64>::zeros(n, n);
    let mut rhs = Mat::<f64>::from_fn(n, 1, |i, _| i as f64);
    let mut buf = MemBuffer::new(cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default()));
    time(|| {
        a.copy_from(&src);
        let stack = MemStack::new(&mut buf);
        let _ = cholesky_in_place(
            a.as_mut(),
            LltRegularization::default(),
            Par::Seq,
            stack,
            Default::default(),
        );
        let stack = MemStack::new(&mut buf);
        solve_in_place(a.as_ref(), rhs.as_mut(), Par::Seq, stack);
        black_box(&rhs);
    })
}

#[inline(never)]
fn nalgebra_llt<const N: usize>() -> f64 {
    let template = spd(N);
    let src = SMatrix::<f64, N, N>::from_column_slice(&template);
    let rhs = SVector::<f64, N>::from_fn(|i, _| i as f64);
    time(|| {
        let l = black_box(src).cholesky().expect("SPD");
        black_box(l.solve(&rhs));
    })
}

#[inline(never)]
fn faer_product(cols: usize) -> f64 {
    let p = Mat::<f64>::from_fn(6, 6, |i, j| (i + j) as f64 * 0.1);
    let ab = Mat::<f64>::from_fn(6, cols, |i, j| (i * j) as f64 * 0.01 + 1.0);
    let mut out = Mat::<f64>::zeros(6, cols);
    time(|| {
        matmul(out.as_mut(), Accum::Replace, p.as_ref(), ab.as_ref(), 1.0, Par::Seq);
        black_box(&out);
    })
}

#[inline(never)]
fn nalgebra_product<const C: usize>() -> f64 {
    let p = SMatrix::<f64, 6, 6>::from_fn(|i, j| (i + j) as f64 * 0.1);
    let ab = SMatrix::<f64, 6, C>::from_fn(|i, j| (i * j) as f64 * 0.01 + 1.0);
    time(|| {
        black_box(black_box(p) * black_box(ab));
    })
}

fn main() {
    println!("n (stages M)   faer LLT+solve   nalgebra LLT+solve   |   P[A B] cols   faer   nalgebra   (ns)");
    let rows = [
        (8, 1, faer_llt(8), nalgebra_llt::<8>(), faer_product(8), nalgebra_product::<8>()),
        (10, 2, faer_llt(10), nalgebra_llt::<10>(), faer_product(10), nalgebra_product::<10>()),
        (12, 3, faer_llt(12), nalgebra_llt::<12>(), faer_product(12), nalgebra_product::<12>()),
        (14, 4, faer_llt(14), nalgebra_llt::<14>(), faer_product(14), nalgebra_product::<14>()),
        (16, 5, faer_llt(16), nalgebra_llt::<16>(), faer_product(16), nalgebra_product::<16>()),
    ];
    for (n, m, fl, nl, fp, np) in rows {
        println!("{n:2} ({m})          {fl:8.1}          {nl:8.1}            |   {n:2}            {fp:6.1}   {np:6.1}");
    }
}
