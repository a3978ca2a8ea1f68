//! `saarti`: until the closed loop lands, a plant-only demo: full braking in steady cornering on the
//! R = 100 m curve at 15 m/s on a wet road, printing the stopping distance.

use model::{Input, Road, RoadConfig, VehicleParams, idx};
use plant::{FrictionMap, Plant, steady_cornering};

fn main() -> std::process::ExitCode {
    let vehicle = VehicleParams::default();
    let (speed, curvature, mu) = (15.0, 0.01, 0.55);
    let trim = match steady_cornering(&vehicle, speed, curvature, mu) {
        Ok(trim) => trim,
        Err(e) => {
            eprintln!("saarti: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let road = Road::new(&RoadConfig::constant_curvature(curvature));
    let mut plant = Plant::new(vehicle, road, FrictionMap::uniform(mu), &[], trim.state);
    let brake = Input::new(trim.command[idx::FYF], -vehicle.weight());
    let mut time = 0.0;
    while plant.state()[idx::VX] > 0.0 && time < 20.0 {
        plant.advance(&brake, mu, 0.1);
        time += 0.1;
    }
    let x = plant.state();
    println!(
        "full braking from {speed} m/s on R = {} m, mu = {mu}: stopped after {:.2} m in {time:.1} s, d = {:.2} m (ideal straight-line distance {:.2} m)",
        1.0 / curvature,
        x[idx::S],
        x[idx::D],
        speed * speed / (2.0 * mu * vehicle.gravity)
    );
    std::process::ExitCode::SUCCESS
}
