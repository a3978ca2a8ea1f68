//! The Riccati interior point on its own: infeasibility, refusals, determinism, no allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::{Matrix6, Matrix6x2, Vector2, Vector6};
use optimizer::RiccatiSettings;
use optimizer::riccati::{Ipm, IpmStatus, OcpQp, QpDataError, Row};

/// A small double-integrator-like QP with soft state rows, horizon `n`.
fn small_qp(n: usize) -> OcpQp {
    let mut qp = OcpQp::new(n, 4);
    for k in 0..n {
        let mut a = Matrix6::identity();
        a[(0, 4)] = 0.1;
        qp.a[k] = a;
        let mut b = Matrix6x2::zeros();
        b[(4, 1)] = 0.1;
        b[(5, 0)] = 0.1;
        qp.b[k] = b;
        qp.r[k] = Vector2::new(1.0, 1.0);
        qp.gu[k] = Vector2::new(0.1, -0.2);
    }
    for k in 0..=n {
        qp.q[k] = Vector6::repeat(1.0);
        qp.set_row(k, 0, Row::single(0, -1.0, 1.0, Some(0))).unwrap();
        qp.set_row_count(k, 1).unwrap();
    }
    qp.slack_quadratic = nalgebra::Vector3::repeat(100.0);
    qp.slack_linear = nalgebra::Vector3::repeat(10.0);
    qp.x0 = Vector6::new(0.5, 0.0, 0.0, 0.0, 1.0, 0.0);
    qp
}

#[test]
fn hard_rows_that_contradict_each_other_are_reported_infeasible() {
    let settings = RiccatiSettings::default();
    let mut qp = small_qp(5);
    // Fx <= -5 and Fx >= 5 at stage 2, as two rows (neither is empty on its own).
    qp.set_row(2, 1, Row::single(7, f64::NEG_INFINITY, -5.0, None))
        .unwrap();
    qp.set_row(2, 2, Row::single(7, 5.0, f64::INFINITY, None))
        .unwrap();
    qp.set_row_count(2, 3).unwrap();
    let mut ipm = Ipm::new(5, 4);
    let info = ipm.solve(&qp, &settings);
    assert_eq!(info.status, IpmStatus::Infeasible, "{info:?}");
    // One row with lower > upper needs no iteration.
    let mut qp = small_qp(5);
    qp.set_row(1, 1, Row::single(6, 1.0, -1.0, None)).unwrap();
    qp.set_row_count(1, 2).unwrap();
    let info = ipm.solve(&qp, &settings);
    assert_eq!((info.status, info.iterations), (IpmStatus::Infeasible, 0));
    // The same rows softened are feasible.
    let mut qp = small_qp(5);
    qp.set_row(2, 1, Row::single(7, f64::NEG_INFINITY, -5.0, Some(1)))
        .unwrap();
    qp.set_row(2, 2, Row::single(7, 5.0, f64::INFINITY, Some(1)))
        .unwrap();
    qp.set_row_count(2, 3).unwrap();
    let info = ipm.solve(&qp, &settings);
    assert_eq!(info.status, IpmStatus::Solved, "{info:?}");
    assert!((ipm.sigma[1] - 5.0).abs() < 1e-6, "{}", ipm.sigma[1]);
}

#[test]
fn bad_data_are_refused_and_solves_are_bit_identical() {
    let settings = RiccatiSettings::default();
    let mut ipm = Ipm::new(5, 4);
    let mut qp = small_qp(5);
    qp.a[3][(1, 1)] = f64::NAN;
    assert_eq!(
        ipm.solve(&qp, &settings).status,
        IpmStatus::InvalidInput(QpDataError::NonFinite)
    );
    let mut qp = small_qp(5);
    qp.q[2][3] = -1.0;
    assert_eq!(
        ipm.solve(&qp, &settings).status,
        IpmStatus::InvalidInput(QpDataError::Indefinite)
    );
    assert_eq!(
        Ipm::new(4, 4).solve(&small_qp(5), &settings).status,
        IpmStatus::InvalidInput(QpDataError::Size)
    );
    // A general row in (s, d, dpsi), as a heading-aware obstacle row would be.
    let mut qp = small_qp(5);
    let mut coef = [0.0; 8];
    coef[0] = 0.3;
    coef[1] = 1.0;
    coef[2] = 2.0;
    qp.set_row(3, 1, Row::new(coef, 0.2, f64::INFINITY, Some(1)))
        .unwrap();
    qp.set_row_count(3, 2).unwrap();
    let first = ipm.solve(&qp, &settings);
    assert_eq!(first.status, IpmStatus::Solved);
    let (x, u, s) = (ipm.x.clone(), ipm.u.clone(), ipm.sigma);
    let second = ipm.solve(&qp, &settings);
    assert_eq!(
        (first.iterations, first.objective.to_bits()),
        (second.iterations, second.objective.to_bits())
    );
    assert_eq!((x, u, s), (ipm.x.clone(), ipm.u.clone(), ipm.sigma));
    let row = 0.3 * ipm.x[3][0] + ipm.x[3][1] + 2.0 * ipm.x[3][2];
    assert!(row >= 0.2 - ipm.sigma[1] - 1e-7, "{row}");
}

thread_local! {
    /// Allocations made by this thread (the test harness runs tests on several threads).
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting allocations per thread.
struct Counting;

// SAFETY: forwards to the system allocator; the count is a thread-local cell with a const initialiser,
// which never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, passed on.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

#[test]
fn a_solve_allocates_nothing() {
    let mut qp = small_qp(8);
    // Rows of every kind: an input row (with the step-limit-like box on Fx), a general row in (s, d, dpsi).
    let mut coef = [0.0; 8];
    coef[6] = 0.5;
    coef[7] = 1.0;
    qp.set_row(3, 1, Row::new(coef, f64::NEG_INFINITY, 0.3, None))
        .unwrap();
    qp.set_row(3, 2, Row::single(7, -0.2, 0.2, None)).unwrap();
    let mut coef = [0.0; 8];
    coef[0] = 0.3;
    coef[1] = 1.0;
    coef[2] = 2.0;
    qp.set_row(3, 3, Row::new(coef, 0.2, f64::INFINITY, Some(1)))
        .unwrap();
    qp.set_row_count(3, 4).unwrap();
    let mut ipm = Ipm::new(8, 4);
    // The counter counts.
    let before = ALLOCATIONS.with(Cell::get);
    let probe = std::hint::black_box(vec![1u8; 16]);
    assert!(ALLOCATIONS.with(Cell::get) > before && probe.len() == 16);
    for polish in [false, true] {
        let settings = optimizer::riccati::IpmSettings {
            polish,
            ..RiccatiSettings::default()
        };
        // (The first solve reads the trace switch from the environment once per process.)
        assert_eq!(ipm.solve(&qp, &settings).status, IpmStatus::Solved);
        let before = ALLOCATIONS.with(Cell::get);
        let info = ipm.solve(&qp, &settings);
        let after = ALLOCATIONS.with(Cell::get);
        assert_eq!(info.status, IpmStatus::Solved);
        assert_eq!(
            after - before,
            0,
            "polish {polish}: {} allocations",
            after - before
        );
    }
}
