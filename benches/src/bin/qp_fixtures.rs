//! Writes the QP fixtures of `optimizer/tests/agreement.rs`: the optimizer's step inputs (measured state,
//! warm start, scene, objective) of real closed-loop ticks, for every initial condition, wet and dry, and the
//! three strategies (adaptive and non-adaptive SAA-RTI, SSS-MPC). The closed loops run on Clarabel, the
//! reference, so the data do not depend on the solver under test.
//!
//! Run: `cargo run --release -p benches --bin qp_fixtures [-- OUT]` (default
//! `optimizer/tests/data/qp_fixtures.bin`).

use model::Road;
use optimizer::fixtures::QpFixture;
use runtime::scenario::{MU_DRY, MU_WET, Preset, Scenario};
use runtime::{RunOptions, Strategy};

/// The runs: the presets' obstacle 15 m ahead on the line (every other tick; most of these runs end early in
/// an accident), and one 30 m ahead at d = 1.5 m that the vehicle can brake or evade for, down to low speed
/// (every fourth tick).
const OBSTACLES: [(f64, f64, u64); 2] = [(15.0, 0.0, 2), (30.0, 1.5, 4)];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../optimizer/tests/data/qp_fixtures.bin"
        )
        .into()
    });
    let mut fixtures = Vec::new();
    for (ds, d, stride) in OBSTACLES {
        for (ic, preset) in Preset::ALL.into_iter().enumerate() {
            for mu_act in [MU_WET, MU_DRY] {
                for (si, &strategy) in Strategy::ALL.iter().enumerate() {
                    let mut scenario = Scenario::preset(preset);
                    scenario.obstacles[0].ds = ds;
                    scenario.obstacles[0].d = d;
                    scenario.friction = plant::FrictionMap::uniform(mu_act);
                    scenario.optimizer.qp_solver = optimizer::QpSolverKind::Clarabel;
                    // the run's messages, as the recorder read them: each tick's state, scene and warm start
                    let outcome = runtime::run(&scenario, &RunOptions::inproc(strategy))?;
                    let m = &outcome.messages;
                    let mut kept = 0;
                    for (tick, warm) in m.warm_starts.iter().enumerate() {
                        let tick = tick as u64;
                        let state = m.states.iter().find(|s| s.header.tick == tick).ok_or("a state")?;
                        let scene = &m
                            .scenes
                            .iter()
                            .find(|s| s.header.tick == tick)
                            .ok_or("a scene")?
                            .scene;
                        let fixture = QpFixture {
                            initial_condition: ic as u8,
                            mu_act,
                            strategy: si as u8,
                            tick: tick as u32,
                            objective: strategy.objective(),
                            x0: state.state,
                            warm: warm.candidate.trajectory,
                            road: scenario.road.clone(),
                            obstacles: scene.obstacles().to_vec(),
                            mu: scene.mu,
                            s_ref: scene.s_ref,
                        };
                        // The scene must be rebuilt exactly from what is stored.
                        let rebuilt = fixture.scene();
                        if rebuilt != *scene || Road::new(&scenario.road) != scene.road {
                            return Err(format!(
                                "{} tick {tick}: the scene does not round-trip",
                                preset.name()
                            )
                            .into());
                        }
                        if tick.is_multiple_of(stride) {
                            fixtures.push(fixture);
                            kept += 1;
                        }
                    }
                    eprintln!(
                        "{} mu {mu_act} {} obstacle ({ds}, {d}): {kept} QPs",
                        preset.name(),
                        strategy.name()
                    );
                }
            }
        }
    }
    let bytes = QpFixture::encode(&fixtures);
    if QpFixture::decode(&bytes)? != fixtures {
        return Err("the fixtures do not round-trip".into());
    }
    std::fs::write(&out, &bytes)?;
    eprintln!("{} QPs, {} bytes -> {out}", fixtures.len(), bytes.len());
    Ok(())
}
