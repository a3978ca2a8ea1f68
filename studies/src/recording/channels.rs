//! The channels of a saarti MCAP file: their topics, the JSON messages of the channels for viewers with
//! their JSON schemas (one definition per message: the struct and its schema come from the same table),
//! and the raw channels that carry the pipeline's payloads bit for bit.
//!
//! JSON has no NaN: a float field that is NaN (a value a tick does not have, such as the plan margins of a
//! tick without a plan) is `null`, and every float field's schema admits `null`.

use serde::Serialize;
use serde_json::{Value, json};

/// Topics of the channels, `/saarti/...`.
pub mod topic {
    /// The scenario (TOML) and the run's options, once, at log time 0.
    pub const SCENARIO: &str = "/saarti/scenario";
    /// Per tick: the state at the start of the tick and what the road delivered over it.
    pub const STATE: &str = "/saarti/state";
    /// Per tick: the command the plant applied and the friction the controller assumed.
    pub const COMMAND: &str = "/saarti/command";
    /// Per tick: the checker's warm start.
    pub const WARM_START: &str = "/saarti/warm_start";
    /// Per tick: the optimizer's plan.
    pub const PLAN: &str = "/saarti/plan";
    /// Per tick: the checker's candidate counts.
    pub const CANDIDATES: &str = "/saarti/candidates";
    /// Per tick: the stages' compute times and the cycle.
    pub const TIMING: &str = "/saarti/timing";
    /// Once, at log time 0: `foxglove.SceneUpdate` of the road's edges and centre line.
    pub const ROAD: &str = "/saarti/road";
    /// Per tick: `foxglove.SceneUpdate` of the obstacles, footprint, path driven, warm start and plan.
    pub const SCENE: &str = "/saarti/scene";
    /// Raw payloads (`#[repr(C)]` bytes as in shared memory), one channel per service.
    pub const RAW_STATE: &str = "/saarti/raw/plant/state";
    pub const RAW_SCENE: &str = "/saarti/raw/scene";
    pub const RAW_WARM_START: &str = "/saarti/raw/checker/warm_start";
    pub const RAW_PLAN: &str = "/saarti/raw/optimizer/plan";

    /// The JSON channels written once per tick.
    pub const PER_TICK: [&str; 7] = [STATE, COMMAND, WARM_START, PLAN, CANDIDATES, TIMING, SCENE];
    /// The raw channels.
    pub const RAW: [&str; 4] = [RAW_STATE, RAW_SCENE, RAW_WARM_START, RAW_PLAN];
}

/// Message encoding of the raw channels, and schema encoding of their schemas (a text describing the
/// layout): the payload's bytes in the byte order the channel's `endianness` metadata names.
pub const RAW_ENCODING: &str = "saarti-repr-c";

/// The JSON schema of a field's type.
pub trait FieldSchema {
    fn schema() -> Value;
}

impl FieldSchema for f64 {
    fn schema() -> Value {
        json!({ "type": ["number", "null"] })
    }
}

impl FieldSchema for u64 {
    fn schema() -> Value {
        json!({ "type": "integer", "minimum": 0 })
    }
}

impl FieldSchema for u32 {
    fn schema() -> Value {
        json!({ "type": "integer", "minimum": 0, "maximum": u32::MAX })
    }
}

impl FieldSchema for bool {
    fn schema() -> Value {
        json!({ "type": "boolean" })
    }
}

impl FieldSchema for String {
    fn schema() -> Value {
        json!({ "type": "string" })
    }
}

impl<const N: usize> FieldSchema for Vec<[f64; N]> {
    fn schema() -> Value {
        json!({
            "type": "array",
            "items": {
                "type": "array",
                "items": { "type": ["number", "null"] },
                "minItems": N,
                "maxItems": N,
            },
        })
    }
}

/// A JSON schema of an object whose every field is required and which has no other field.
pub fn object_schema(title: &str, description: &str, fields: &[(&str, Value, &str)]) -> Value {
    let properties: serde_json::Map<String, Value> = fields
        .iter()
        .map(|(name, schema, doc)| {
            let mut schema = schema.clone();
            if let Value::Object(map) = &mut schema {
                map.insert("description".into(), Value::String((*doc).to_string()));
            }
            ((*name).to_string(), schema)
        })
        .collect();
    let required: Vec<&str> = fields.iter().map(|(name, _, _)| *name).collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

/// A JSON channel message: the struct, and its schema from the same field list.
macro_rules! channel_message {
    (
        $(#[doc = $doc:literal])*
        $name:ident as $title:literal {
            $( $(#[doc = $fdoc:literal])+ $field:ident : $ty:ty, )+
        }
    ) => {
        $(#[doc = $doc])*
        #[derive(Debug, Clone, PartialEq, Serialize)]
        pub struct $name {
            $( $(#[doc = $fdoc])+ pub $field: $ty, )+
        }

        impl $name {
            /// The schema's name in the file.
            pub const SCHEMA_NAME: &'static str = $title;

            /// The JSON schema (draft 2020-12): every field required, no other field.
            pub fn schema() -> Value {
                let description = [$($doc),*].map(str::trim).join(" ");
                object_schema(
                    $title,
                    &description,
                    &[$((
                        stringify!($field),
                        <$ty as FieldSchema>::schema(),
                        &[$($fdoc),+].map(str::trim).join(" "),
                    )),+],
                )
            }
        }
    };
}

channel_message! {
    /// The scenario of the run (the TOML text a replay builds the stages from) and the run's options.
    ScenarioMessage as "saarti.Scenario" {
        /// The resolved scenario as TOML (`saarti scenario` prints the same format).
        scenario_toml: String,
        /// `saa-rti`, `non-adaptive` or `sss-mpc`.
        strategy: String,
        /// `inproc` or `ipc`.
        mode: String,
        /// `lockstep` or `realtime`.
        clock: String,
        /// The iceoryx2 namespace of the services (ipc).
        namespace: String,
        /// What wrote the file: `saarti run` or `saarti record`.
        source: String,
        /// `msg::LAYOUT_VERSION` of the raw channels.
        layout_version: u32,
        /// The saarti version that wrote the file.
        saarti_version: String,
    }
}

channel_message! {
    /// The vehicle at the start of a tick and what the road delivered over the tick (the plant's ground
    /// truth, road frame).
    StateMessage as "saarti.State" {
        /// Control tick.
        tick: u64,
        /// Time at the start of the tick, s.
        time: f64,
        /// Arc length along the reference line, m.
        s: f64,
        /// Lateral offset, m, positive left.
        d: f64,
        /// Heading relative to the reference line, rad.
        dpsi: f64,
        /// Yaw rate, rad/s.
        psidot: f64,
        /// Longitudinal speed, m/s.
        vx: f64,
        /// Lateral speed, m/s.
        vy: f64,
        /// Body sideslip, rad.
        sideslip: f64,
        /// True friction under the vehicle.
        mu_act: f64,
        /// Delivered front lateral force over the tick, N.
        fyf_act: f64,
        /// Delivered rear lateral force, N.
        fyr_act: f64,
        /// Delivered front longitudinal force, N.
        fxf_act: f64,
        /// Delivered rear longitudinal force, N.
        fxr_act: f64,
        /// Steering angle the actuator held, rad.
        steer: f64,
        /// Smallest footprint margin inside the road over the tick, m (negative: off the road).
        road_margin: f64,
        /// Smallest footprint clearance from the obstacles over the tick, m (negative: overlap).
        obstacle_clearance: f64,
        /// The footprint touched an obstacle during the tick.
        collision: bool,
        /// The footprint left the road during the tick.
        off_road: bool,
    }
}

channel_message! {
    /// The command the plant applied over a tick and the friction the controller assumed.
    CommandMessage as "saarti.Command" {
        /// Control tick.
        tick: u64,
        /// Commanded front lateral force, N.
        fyf_cmd: f64,
        /// Commanded total longitudinal force, N.
        fx_cmd: f64,
        /// Friction the controller assumed, mu_t (null when the tick had no plan).
        mu_t: f64,
        /// Where the command came from, msg::CommandSource: 0 the tick's plan, 1 a late tick's newest plan, 2 the held command.
        command_source: u32,
        /// `plan`, `previous-plan` or `held`.
        command_source_name: String,
        /// Commanded by anything but the tick's own plan.
        degraded: bool,
    }
}

channel_message! {
    /// The checker's warm start of a tick: the cheapest feasible candidate (or the least violating one).
    WarmStartMessage as "saarti.WarmStart" {
        /// Control tick.
        tick: u64,
        /// Index of the candidate in the tick's set.
        warm_start_index: u32,
        /// The candidate is the previous plan re-rolled.
        warm_start_previous_plan: bool,
        /// The candidate is feasible.
        warm_start_feasible: bool,
        /// J of the candidate.
        warm_start_cost: f64,
        /// Lateral target d_T of the candidate's manoeuvre, m.
        lateral_target: f64,
        /// Duration T of its lateral manoeuvre, s.
        duration: f64,
        /// Its longitudinal acceleration, m/s^2.
        acceleration: f64,
        /// Smallest footprint-obstacle clearance along it, m.
        min_clearance: f64,
        /// States [s, d, dpsi, psidot, vx, vy] (m, m, rad, rad/s, m/s, m/s), N + 1 of them.
        states: Vec<[f64; 6]>,
        /// Inputs [Fyf, Fx] (N), N of them.
        inputs: Vec<[f64; 2]>,
    }
}

channel_message! {
    /// The optimizer's plan of a tick: the input to apply, X*, the QP's outcome.
    PlanMessage as "saarti.Plan" {
        /// Control tick.
        tick: u64,
        /// u*_0: front lateral force to apply, N.
        fyf: f64,
        /// u*_0: total longitudinal force to apply, N.
        fx: f64,
        /// Friction the plan assumed, mu_t.
        mu_t: f64,
        /// QP outcome, msg::QpStatusCode (0 solved).
        solver_status: u32,
        /// Its name (`solved`, `almost-solved`, ...).
        solver_status_name: String,
        /// QP solver, msg::QpSolverCode (0 clarabel, 1 riccati).
        qp_solver: u32,
        /// Its name.
        qp_solver_name: String,
        /// Interior-point iterations.
        solver_iterations: u32,
        /// The warm start's input was applied because the solver failed.
        fallback: bool,
        /// J(X*) of the plan.
        plan_cost: f64,
        /// Slack of the s bounds, m.
        slack_s: f64,
        /// Slack of the d bounds, m.
        slack_d: f64,
        /// Slack of the vx bounds, m/s.
        slack_vx: f64,
        /// Predicted states [s, d, dpsi, psidot, vx, vy], N + 1 of them.
        states: Vec<[f64; 6]>,
        /// Planned inputs [Fyf, Fx] (N), N of them.
        inputs: Vec<[f64; 2]>,
    }
}

channel_message! {
    /// The checker's counts over a tick's candidates (a candidate counts under every reason it fails).
    CandidatesMessage as "saarti.Candidates" {
        /// Control tick.
        tick: u64,
        /// Candidates checked.
        candidates: u32,
        /// Feasible candidates.
        feasible: u32,
        /// Pruned: an input outside the friction polygon U1(mu_t).
        pruned_friction: u32,
        /// Pruned: an input outside the actuator box U2.
        pruned_actuator: u32,
        /// Pruned: a footprint pose off the road.
        pruned_off_road: u32,
        /// Pruned: a footprint pose touching an obstacle.
        pruned_collision: u32,
        /// Pruned: a negative speed.
        pruned_reverse: u32,
    }
}

channel_message! {
    /// Wall-clock compute time of each stage for a tick, and the whole tick (not reproducible).
    TimingMessage as "saarti.Timing" {
        /// Control tick.
        tick: u64,
        /// Publisher, µs.
        publisher_us: f64,
        /// Sampler, µs.
        sampler_us: f64,
        /// Checker, µs.
        checker_us: f64,
        /// Optimizer, µs.
        optimizer_us: f64,
        /// From the state's publication to the plan's (or the deadline), µs.
        cycle_us: f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(value: &Value) -> Vec<String> {
        let mut keys: Vec<String> = value.as_object().unwrap().keys().cloned().collect();
        keys.sort();
        keys
    }

    #[test]
    fn a_schema_lists_every_field_of_its_message_with_its_description() {
        let message = TimingMessage {
            tick: 3,
            publisher_us: 1.0,
            sampler_us: f64::NAN,
            checker_us: 2.0,
            optimizer_us: 3.0,
            cycle_us: 4.0,
        };
        let value = serde_json::to_value(&message).unwrap();
        let schema = TimingMessage::schema();
        assert_eq!(keys(&value), keys(&schema["properties"]));
        assert_eq!(schema["required"].as_array().unwrap().len(), 6);
        assert_eq!(schema["title"], "saarti.Timing");
        assert_eq!(
            schema["properties"]["cycle_us"]["description"],
            "From the state's publication to the plan's (or the deadline), µs."
        );
        // NaN travels as null, which the float fields admit
        assert_eq!(value["sampler_us"], Value::Null);
        assert_eq!(
            schema["properties"]["sampler_us"]["type"],
            json!(["number", "null"])
        );
    }
}
