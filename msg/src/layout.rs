//! The byte layout of every payload and of the structs inside them, as a reader in another language needs
//! it: offset, size, C type and meaning (with units) of each field, computed from the Rust types themselves
//! (`offset_of!`, `size_of`), so the table docs/PIPELINE.md shows ([`layouts_markdown`]; a test keeps the two
//! equal) cannot drift from the code. Bytes between fields are padding (written as zero).

use core::mem::{align_of, offset_of, size_of, size_of_val};

use model::polytope::MAX_POLYTOPE_ROWS;
use model::road::{MAX_ROAD_SEGMENTS, RoadSegment};
use model::{
    Candidate, CheckCounts, InputPolytope, MAX_HORIZON, MAX_OBSTACLES, Obstacle, Road, Scene, Trajectory,
};

use crate::zero_copy::ZeroCopySend;
use crate::{
    CandidateBatchHeader, MAX_BATCHES_PER_TICK, MsgHeader, PlanMsg, PlantStateMsg, SceneMsg, TelemetryMsg,
    Topic, WarmStartMsg,
};

/// One field of a `#[repr(C)]` struct.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldLayout {
    pub name: &'static str,
    /// Byte offset from the start of the struct.
    pub offset: usize,
    /// Bytes.
    pub size: usize,
    /// The C declaration of the field's type (`double[6]`, `uint32_t`, a struct of this table).
    pub c_type: String,
    /// What it holds, with units.
    pub meaning: &'static str,
}

/// One `#[repr(C)]` struct: a payload or a struct inside one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StructLayout {
    /// The Rust path of the type.
    pub rust_name: &'static str,
    /// The iceoryx2 type name of a payload (what a reader must declare), empty for a nested struct.
    pub type_name: &'static str,
    /// Bytes.
    pub size: usize,
    /// Bytes.
    pub align: usize,
    pub fields: Vec<FieldLayout>,
}

impl StructLayout {
    /// The gaps between fields and at the end (padding), as `(offset, bytes)`.
    pub fn padding(&self) -> Vec<(usize, usize)> {
        let mut gaps = Vec::new();
        let mut end = 0;
        for f in &self.fields {
            if f.offset > end {
                gaps.push((end, f.offset - end));
            }
            end = end.max(f.offset + f.size);
        }
        if self.size > end {
            gaps.push((end, self.size - end));
        }
        gaps
    }
}

/// A field row: `field!(value, Type, name, "c type", "meaning")`. `value` is an instance of `Type` whose field
/// gives the size (every payload and model struct here is plain numbers, so a zeroed one is valid).
macro_rules! field {
    ($value:expr, $t:ty, $f:ident, $c:expr, $m:expr) => {
        FieldLayout {
            name: stringify!($f),
            offset: offset_of!($t, $f),
            size: size_of_val(&$value.$f),
            c_type: String::from($c),
            meaning: $m,
        }
    };
}

fn payload_type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` only returns the `#[type_name]` string of the derive; it has no preconditions
    // beyond the trait's own contract, which the payloads fulfil (crate documentation).
    unsafe { <T as ZeroCopySend>::type_name() }
}

fn layout<T>(rust_name: &'static str, type_name: &'static str, fields: Vec<FieldLayout>) -> StructLayout {
    StructLayout {
        rust_name,
        type_name,
        size: size_of::<T>(),
        align: align_of::<T>(),
        fields,
    }
}

/// Every payload of the pipeline and every struct inside one, payloads first in [`Topic::ALL`] order.
pub fn struct_layouts() -> Vec<StructLayout> {
    let n1 = MAX_HORIZON + 1;
    let header = MsgHeader::default();
    let state = <PlantStateMsg as crate::Payload>::zeroed();
    let scene_msg = <SceneMsg as crate::Payload>::zeroed();
    let batch = CandidateBatchHeader::default();
    let warm = <WarmStartMsg as crate::Payload>::zeroed();
    let plan = <PlanMsg as crate::Payload>::zeroed();
    let telemetry = <TelemetryMsg as crate::Payload>::zeroed();
    let trajectory = Trajectory::zeroed();
    let candidate = warm.candidate;
    let scene = scene_msg.scene;
    let road = scene.road;
    let segment = road.segments[0];
    let obstacle = scene.obstacles[0];
    let polytope = scene_msg.input_set;
    let counts = CheckCounts::default();
    vec![
        layout::<PlantStateMsg>(
            "msg::PlantStateMsg",
            payload_type_name::<PlantStateMsg>(),
            vec![
                field!(
                    state,
                    PlantStateMsg,
                    header,
                    "MsgHeader",
                    "header.tick: the tick this state starts"
                ),
                field!(state, PlantStateMsg, time, "double", "simulation time, s"),
                field!(
                    state,
                    PlantStateMsg,
                    state,
                    "double[6]",
                    "[s m, d m, dpsi rad, psidot rad/s, vx m/s, vy m/s]"
                ),
                field!(
                    state,
                    PlantStateMsg,
                    last_command,
                    "double[2]",
                    "command applied over the last tick: [Fyf N, Fx N]"
                ),
                field!(
                    state,
                    PlantStateMsg,
                    actual_forces,
                    "double[4]",
                    "tyre forces delivered: [Fyf, Fyr, Fxf, Fxr] N"
                ),
                field!(state, PlantStateMsg, steer, "double", "steering angle held, rad"),
                field!(
                    state,
                    PlantStateMsg,
                    min_road_margin,
                    "double",
                    "smallest footprint margin inside the road over the tick, m"
                ),
                field!(
                    state,
                    PlantStateMsg,
                    min_obstacle_clearance,
                    "double",
                    "smallest footprint clearance from the obstacles, m"
                ),
                field!(
                    state,
                    PlantStateMsg,
                    mu_act,
                    "double",
                    "true friction under the vehicle, 1"
                ),
                field!(
                    state,
                    PlantStateMsg,
                    command_mu,
                    "double",
                    "friction the applied command's plan assumed, 1"
                ),
                field!(
                    state,
                    PlantStateMsg,
                    command_plan_tick,
                    "uint64_t",
                    "tick of the plan the command came from"
                ),
                field!(
                    state,
                    PlantStateMsg,
                    command_source,
                    "uint32_t",
                    "0 plan, 1 previous plan, 2 held, 3 controlled stop"
                ),
                field!(
                    state,
                    PlantStateMsg,
                    accident,
                    "uint32_t",
                    "bit 0 collision, bit 1 off road"
                ),
            ],
        ),
        layout::<SceneMsg>(
            "msg::SceneMsg",
            payload_type_name::<SceneMsg>(),
            vec![
                field!(
                    scene_msg,
                    SceneMsg,
                    header,
                    "MsgHeader",
                    "header.tick: the tick the scene is for"
                ),
                field!(
                    scene_msg,
                    SceneMsg,
                    scene,
                    "Scene",
                    "road, obstacles and the friction the controller assumes"
                ),
                field!(
                    scene_msg,
                    SceneMsg,
                    input_set,
                    "InputPolytope",
                    "U(mu_t): H u <= h"
                ),
            ],
        ),
        layout::<CandidateBatchHeader>(
            "msg::CandidateBatchHeader (user header; the payload is a slice of Candidate)",
            payload_type_name::<CandidateBatchHeader>(),
            vec![
                field!(
                    batch,
                    CandidateBatchHeader,
                    header,
                    "MsgHeader",
                    "header.tick: the tick of the batch"
                ),
                field!(
                    batch,
                    CandidateBatchHeader,
                    batch,
                    "uint32_t",
                    "index of this batch in the tick"
                ),
                field!(
                    batch,
                    CandidateBatchHeader,
                    batch_count,
                    "uint32_t",
                    "batches of the tick"
                ),
                field!(
                    batch,
                    CandidateBatchHeader,
                    first_index,
                    "uint32_t",
                    "tick-wide index of the slice's first candidate"
                ),
                field!(
                    batch,
                    CandidateBatchHeader,
                    total_candidates,
                    "uint32_t",
                    "candidates of the whole tick"
                ),
            ],
        ),
        layout::<WarmStartMsg>(
            "msg::WarmStartMsg",
            payload_type_name::<WarmStartMsg>(),
            vec![
                field!(warm, WarmStartMsg, header, "MsgHeader", ""),
                field!(warm, WarmStartMsg, candidate, "Candidate", "the warm start X^"),
                field!(warm, WarmStartMsg, cost, "double", "its cost J, 1"),
                field!(
                    warm,
                    WarmStartMsg,
                    feasible,
                    "uint32_t",
                    "1 feasible, 0 least violating"
                ),
                field!(warm, WarmStartMsg, _pad, "uint32_t", "zero"),
                field!(
                    warm,
                    WarmStartMsg,
                    min_clearance,
                    "double",
                    "smallest footprint-obstacle clearance along it, m"
                ),
                field!(
                    warm,
                    WarmStartMsg,
                    counts,
                    "CheckCounts",
                    "the checker's counts over the tick"
                ),
            ],
        ),
        layout::<PlanMsg>(
            "msg::PlanMsg",
            payload_type_name::<PlanMsg>(),
            vec![
                field!(plan, PlanMsg, header, "MsgHeader", ""),
                field!(
                    plan,
                    PlanMsg,
                    input,
                    "double[2]",
                    "input to apply now: [Fyf N, Fx N]"
                ),
                field!(plan, PlanMsg, mu, "double", "friction the plan assumed, 1"),
                field!(plan, PlanMsg, trajectory, "Trajectory", "the plan"),
                field!(
                    plan,
                    PlanMsg,
                    status,
                    "uint32_t",
                    "QP status: 0 solved, 1 almost solved, 2 max iterations, 3 max time, 4 infeasible, 5 numerical error, 6 invalid input, 7 setup failed"
                ),
                field!(plan, PlanMsg, iterations, "uint32_t", "interior-point iterations"),
                field!(
                    plan,
                    PlanMsg,
                    fallback,
                    "uint32_t",
                    "1 when the warm start's input was applied"
                ),
                field!(plan, PlanMsg, qp_solver, "uint32_t", "0 Clarabel, 1 Riccati"),
                field!(
                    plan,
                    PlanMsg,
                    slack,
                    "double[3]",
                    "[sigma_s m, sigma_d m, sigma_vx m/s]"
                ),
                field!(plan, PlanMsg, cost, "double", "QP objective, 1"),
            ],
        ),
        layout::<TelemetryMsg>(
            "msg::TelemetryMsg",
            payload_type_name::<TelemetryMsg>(),
            vec![
                field!(
                    telemetry,
                    TelemetryMsg,
                    header,
                    "MsgHeader",
                    "header.compute_time_ns: the stage's compute time"
                ),
                field!(
                    telemetry,
                    TelemetryMsg,
                    stage,
                    "uint32_t",
                    "0 plant, 1 publisher, 2 sampler, 3 checker, 4 optimizer"
                ),
                field!(
                    telemetry,
                    TelemetryMsg,
                    batches,
                    "uint32_t",
                    "entries of batch_hops_ns in use"
                ),
                field!(
                    telemetry,
                    TelemetryMsg,
                    hops_ns,
                    "uint64_t[6]",
                    "one-way latency of each topic's input, ns, by topic index"
                ),
                field!(
                    telemetry,
                    TelemetryMsg,
                    batch_hops_ns,
                    format!("uint64_t[{MAX_BATCHES_PER_TICK}]"),
                    "one-way latency of each candidate batch, ns"
                ),
                field!(
                    telemetry,
                    TelemetryMsg,
                    cycle_ns,
                    "uint64_t",
                    "the tick as the plant saw it, ns (plant only)"
                ),
                field!(
                    telemetry,
                    TelemetryMsg,
                    refused,
                    "uint32_t",
                    "messages refused so far"
                ),
                field!(telemetry, TelemetryMsg, _pad, "uint32_t", "zero"),
            ],
        ),
        layout::<MsgHeader>(
            "msg::MsgHeader",
            "",
            vec![
                field!(
                    header,
                    MsgHeader,
                    tick,
                    "uint64_t",
                    "control tick (0 at the detection)"
                ),
                field!(
                    header,
                    MsgHeader,
                    publish_time_ns,
                    "uint64_t",
                    "CLOCK_MONOTONIC at publication, ns"
                ),
                field!(
                    header,
                    MsgHeader,
                    compute_time_ns,
                    "uint64_t",
                    "the writer's compute time, ns"
                ),
                field!(
                    header,
                    MsgHeader,
                    layout_version,
                    "uint32_t",
                    "msg::LAYOUT_VERSION of the writer"
                ),
                field!(header, MsgHeader, flags, "uint32_t", "bit 0: the run is over"),
            ],
        ),
        layout::<Trajectory>(
            "model::Trajectory",
            "",
            vec![
                field!(trajectory, Trajectory, len, "uint32_t", "steps N in use"),
                field!(
                    trajectory,
                    Trajectory,
                    states,
                    format!("double[{n1}][6]"),
                    "states 0..=N, as PlantStateMsg.state"
                ),
                field!(
                    trajectory,
                    Trajectory,
                    inputs,
                    format!("double[{MAX_HORIZON}][2]"),
                    "inputs 0..N: [Fyf N, Fx N]"
                ),
            ],
        ),
        layout::<Candidate>(
            "model::Candidate (the element of the candidate slices)",
            payload_type_name::<Candidate>(),
            vec![
                field!(
                    candidate,
                    Candidate,
                    index,
                    "uint32_t",
                    "position in the tick's set"
                ),
                field!(
                    candidate,
                    Candidate,
                    origin,
                    "uint32_t",
                    "0 sampled, 1 previous plan, 2 sampled fallback (ranks after every other feasible)"
                ),
                field!(
                    candidate,
                    Candidate,
                    lateral_target,
                    "double",
                    "lateral target d_T, m (NaN: previous plan; 0: fallback)"
                ),
                field!(
                    candidate,
                    Candidate,
                    duration,
                    "double",
                    "lateral manoeuvre duration T, s (NaN: previous plan; 0: fallback)"
                ),
                field!(
                    candidate,
                    Candidate,
                    acceleration,
                    "double",
                    "speed profile's acceleration, m/s^2 (NaN: previous plan)"
                ),
                field!(candidate, Candidate, trajectory, "Trajectory", "its roll-out"),
            ],
        ),
        layout::<Scene>(
            "model::Scene",
            "",
            vec![
                field!(scene, Scene, mu, "double", "friction the controller assumes, 1"),
                field!(scene, Scene, s_ref, "double", "arc length at the detection, m"),
                field!(scene, Scene, road, "Road", ""),
                field!(scene, Scene, obstacle_count, "uint32_t", "obstacles in use"),
                field!(scene, Scene, obstacles, format!("Obstacle[{MAX_OBSTACLES}]"), ""),
            ],
        ),
        layout::<Road>(
            "model::Road",
            "",
            vec![
                field!(road, Road, d_min, "double", "right edge of the drivable band, m"),
                field!(road, Road, d_max, "double", "left edge, m"),
                field!(
                    road,
                    Road,
                    segment_count,
                    "uint32_t",
                    "pieces in use (the last extends without end)"
                ),
                field!(
                    road,
                    Road,
                    segments,
                    format!("RoadSegment[{MAX_ROAD_SEGMENTS}]"),
                    ""
                ),
            ],
        ),
        layout::<RoadSegment>(
            "model::RoadSegment",
            "",
            vec![
                field!(
                    segment,
                    RoadSegment,
                    s_start,
                    "double",
                    "arc length of the start, m"
                ),
                field!(
                    segment,
                    RoadSegment,
                    curvature,
                    "double",
                    "curvature, 1/m (> 0 left)"
                ),
                field!(
                    segment,
                    RoadSegment,
                    x_start,
                    "double",
                    "Cartesian x of the start, m"
                ),
                field!(
                    segment,
                    RoadSegment,
                    y_start,
                    "double",
                    "Cartesian y of the start, m"
                ),
                field!(
                    segment,
                    RoadSegment,
                    heading_start,
                    "double",
                    "heading at the start, rad"
                ),
            ],
        ),
        layout::<Obstacle>(
            "model::Obstacle",
            "",
            vec![
                field!(obstacle, Obstacle, s, "double", "arc length of the centre, m"),
                field!(obstacle, Obstacle, d, "double", "lateral offset of the centre, m"),
                field!(obstacle, Obstacle, radius, "double", "radius, m"),
            ],
        ),
        layout::<InputPolytope>(
            "model::InputPolytope",
            "",
            vec![
                field!(
                    polytope,
                    InputPolytope,
                    mu,
                    "double",
                    "friction it was computed for, 1"
                ),
                field!(
                    polytope,
                    InputPolytope,
                    semi_axis_fyf,
                    "double",
                    "ellipse semi-axis along Fyf, N"
                ),
                field!(
                    polytope,
                    InputPolytope,
                    semi_axis_fx,
                    "double",
                    "ellipse semi-axis along Fx, N"
                ),
                field!(
                    polytope,
                    InputPolytope,
                    friction_rows,
                    "uint32_t",
                    "friction facets; 4 actuator-box rows follow"
                ),
                field!(
                    polytope,
                    InputPolytope,
                    normals,
                    format!("double[{MAX_POLYTOPE_ROWS}][2]"),
                    "unit outward normals [n_Fyf, n_Fx]"
                ),
                field!(
                    polytope,
                    InputPolytope,
                    offsets,
                    format!("double[{MAX_POLYTOPE_ROWS}]"),
                    "offsets h, N"
                ),
            ],
        ),
        layout::<CheckCounts>(
            "model::CheckCounts",
            "",
            vec![
                field!(counts, CheckCounts, total, "uint32_t", "candidates checked"),
                field!(counts, CheckCounts, feasible, "uint32_t", ""),
                field!(
                    counts,
                    CheckCounts,
                    friction,
                    "uint32_t",
                    "pruned first by U1(mu)"
                ),
                field!(counts, CheckCounts, actuator, "uint32_t", "by the actuator box"),
                field!(counts, CheckCounts, off_road, "uint32_t", "by the road"),
                field!(counts, CheckCounts, collision, "uint32_t", "by an obstacle"),
                field!(counts, CheckCounts, negative_speed, "uint32_t", "by vx < 0"),
                field!(counts, CheckCounts, malformed, "uint32_t", "not assessable"),
            ],
        ),
    ]
}

/// The service of each payload and its units, for the services' attributes: `(topic, payload type name,
/// payload size, payload alignment)`. The candidates service's payload is a slice of [`Candidate`].
pub fn topic_payload(topic: Topic) -> (&'static str, usize, usize) {
    match topic {
        Topic::PlantState => payload_of::<PlantStateMsg>(),
        Topic::Scene => payload_of::<SceneMsg>(),
        Topic::Candidates => payload_of::<Candidate>(),
        Topic::WarmStart => payload_of::<WarmStartMsg>(),
        Topic::Plan => payload_of::<PlanMsg>(),
        Topic::Telemetry => payload_of::<TelemetryMsg>(),
    }
}

fn payload_of<T: ZeroCopySend>() -> (&'static str, usize, usize) {
    (payload_type_name::<T>(), size_of::<T>(), align_of::<T>())
}

/// The tables of docs/PIPELINE.md's "Payload layouts": one per struct.
pub fn layouts_markdown() -> String {
    let mut out = String::new();
    for s in struct_layouts() {
        let name = if s.type_name.is_empty() {
            format!("`{}`", s.rust_name)
        } else {
            format!("`{}`, type name `{}`", s.rust_name, s.type_name)
        };
        out += &format!("**{name}**: {} B, alignment {}\n\n", s.size, s.align);
        out += "| offset | bytes | field | C type | meaning |\n|---:|---:|---|---|---|\n";
        let padding = s.padding();
        let mut rows: Vec<(usize, String)> = s
            .fields
            .iter()
            .map(|f| {
                (
                    f.offset,
                    format!(
                        "| {} | {} | `{}` | `{}` | {} |\n",
                        f.offset, f.size, f.name, f.c_type, f.meaning
                    ),
                )
            })
            .collect();
        rows.extend(
            padding
                .iter()
                .map(|&(offset, bytes)| (offset, format!("| {offset} | {bytes} | (padding) | | zero |\n"))),
        );
        rows.sort_by_key(|r| r.0);
        for (_, row) in rows {
            out += &row;
        }
        out += "\n";
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every byte of every struct is a listed field or padding shorter than the next field's alignment:
    /// a field left out of the table (anything of 8 bytes or more) shows up as a gap too large to be padding.
    #[test]
    fn the_tables_cover_every_byte() {
        for s in struct_layouts() {
            for (offset, bytes) in s.padding() {
                assert!(bytes < 8, "{}: {bytes} unlisted bytes at {offset}", s.rust_name);
            }
            for pair in s.fields.windows(2) {
                assert!(
                    pair[0].offset + pair[0].size <= pair[1].offset,
                    "{}: fields out of order",
                    s.rust_name
                );
            }
            assert!(s.fields.last().is_some_and(|f| f.offset + f.size <= s.size));
        }
    }

    #[test]
    fn payload_type_names_carry_the_layout_version() {
        for topic in Topic::ALL {
            let (name, size, align) = topic_payload(topic);
            assert!(name.starts_with("saarti::"), "{name}");
            assert!(size > 0 && align == 8, "{name}: {size} B, align {align}");
        }
        let suffix = format!("::v{}", crate::LAYOUT_VERSION);
        for s in struct_layouts().iter().filter(|s| !s.type_name.is_empty()) {
            assert!(s.type_name.ends_with(&suffix), "{}", s.type_name);
        }
    }
}
