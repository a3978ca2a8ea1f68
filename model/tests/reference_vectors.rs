//! The model against values computed independently from DESIGN sections 2-3
//! (`tests/data/reference_vectors.json`, a copy of shared/reference/vectors.json).

use model::{ControllerModel, Input, State, VehicleParams, tyre};
use serde_json::Value;

fn vectors() -> Value {
    serde_json::from_str(include_str!("data/reference_vectors.json")).expect("reference vectors parse")
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(f).collect()
}

fn close(got: f64, want: f64, rel: f64, what: &str) {
    let tol = rel * want.abs().max(1.0);
    assert!((got - want).abs() <= tol, "{what}: got {got}, want {want}");
}

#[test]
fn parameters_and_axle_loads() {
    let v = vectors();
    let p = VehicleParams::default();
    let params = &v["params"];
    close(p.mass, f(&params["m"]), 0.0, "m");
    close(p.yaw_inertia, f(&params["Iz"]), 0.0, "Iz");
    close(p.lf, f(&params["lf"]), 0.0, "lf");
    close(p.lr, f(&params["lr"]), 0.0, "lr");
    close(p.cornering_stiffness_front, f(&params["Caf"]), 0.0, "Caf");
    close(p.cornering_stiffness_rear, f(&params["Car"]), 0.0, "Car");
    close(p.max_steer, f(&params["delta_max"]), 0.0, "delta_max");
    close(p.v_min, f(&params["v_min"]), 0.0, "v_min");
    close(p.fz_front(), f(&v["Fzf"]), 1e-12, "Fzf");
    close(p.fz_rear(), f(&v["Fzr"]), 1e-12, "Fzr");
}

#[test]
fn fiala_matches() {
    for case in vectors()["fiala"].as_array().unwrap() {
        let got = tyre::fiala(f(&case["alpha"]), f(&case["C"]), f(&case["Fmax"]));
        close(got, f(&case["Fy"]), 1e-9, &format!("fiala {case}"));
    }
}

#[test]
fn fiala_inverse_matches() {
    for case in vectors()["fiala_inv"].as_array().unwrap() {
        let got = tyre::fiala_inverse(f(&case["F"]), f(&case["C"]), f(&case["Fmax"]));
        let want = f(&case["alpha"]);
        // slip angles are O(0.1) rad: a relative tolerance on 1e-9 rad absolute floor
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1e-3),
            "fiala_inv {case}: {got}"
        );
    }
}

#[test]
fn controller_model_matches() {
    let model = ControllerModel::new(VehicleParams::default(), 0.1);
    for case in vectors()["f_ctrl"].as_array().unwrap() {
        let x = State::from_vec(vec_of(&case["x"]));
        let u = Input::from_vec(vec_of(&case["u"]));
        let xdot = model.derivative(&x, &u, f(&case["mu"]), f(&case["kappa"]));
        for (i, want) in vec_of(&case["xdot"]).into_iter().enumerate() {
            close(xdot[i], want, 1e-9, &format!("xdot[{i}] of {case}"));
        }
    }
}
