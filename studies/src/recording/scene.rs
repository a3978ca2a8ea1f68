//! The 3D view of a run as `foxglove.SceneUpdate`s (Foxglove's 3D panel draws them): the road's edges and
//! centre line once, and per tick the obstacles, the vehicle's footprint, the path driven so far, the warm
//! start and the plan, all in the road's Cartesian frame (`frame_id` [`FRAME`]: x along the road's start, y to the left, z up,
//! m), as `model::Road::to_cartesian` maps the road frame.
//!
//! The messages follow Foxglove's published message definition (`foxglove.SceneUpdate` and the types it
//! holds). The schema stored with them ([`scene_update_schema`]) is written here from that definition for
//! the fields this module writes: every field a type has in the definition, with its JSON type, each
//! required and none other allowed, so a misspelt or missing field fails validation.

use model::{Obstacle, Road, VehicleParams};
use serde::Serialize;
use serde_json::{Value, json};

/// The frame every entity is in: the road's Cartesian frame.
pub const FRAME: &str = "road";

/// Name of the schema in the file (Foxglove recognises the 3D panel's topics by it).
pub const SCHEMA_NAME: &str = "foxglove.SceneUpdate";

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Duration {
    pub sec: i32,
    pub nsec: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        position: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        },
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        },
    };

    /// At `(x, y, z)`, turned by `heading` about z.
    pub fn planar(x: f64, y: f64, z: f64, heading: f64) -> Self {
        let (sin, cos) = (0.5 * heading).sin_cos();
        Self {
            position: Vector3 { x, y, z },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: sin,
                w: cos,
            },
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// `foxglove.LineType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineType {
    Strip = 0,
    Loop = 1,
    List = 2,
}

impl Serialize for LineType {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_u8(*self as u8)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinePrimitive {
    #[serde(rename = "type")]
    pub kind: LineType,
    pub pose: Pose,
    pub thickness: f64,
    pub scale_invariant: bool,
    pub points: Vec<Vector3>,
    pub color: Color,
    pub colors: Vec<Color>,
    pub indices: Vec<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CubePrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub color: Color,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CylinderPrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub bottom_scale: f64,
    pub top_scale: f64,
    pub color: Color,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TextPrimitive {
    pub pose: Pose,
    pub billboard: bool,
    pub font_size: f64,
    pub scale_invariant: bool,
    pub color: Color,
    pub text: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeyValuePair {
    pub key: String,
    pub value: String,
}

/// `foxglove.SceneEntity`: the primitive kinds this module draws are filled, the others are empty.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneEntity {
    pub timestamp: Time,
    pub frame_id: String,
    pub id: String,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValuePair>,
    pub arrows: Vec<Value>,
    pub cubes: Vec<CubePrimitive>,
    pub spheres: Vec<Value>,
    pub cylinders: Vec<CylinderPrimitive>,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Vec<Value>,
    pub texts: Vec<TextPrimitive>,
    pub models: Vec<Value>,
}

impl SceneEntity {
    fn new(id: &str, timestamp: Time, tick: u64) -> Self {
        Self {
            timestamp,
            frame_id: FRAME.to_string(),
            id: id.to_string(),
            // zero: shown until an entity of the same id replaces it
            lifetime: Duration { sec: 0, nsec: 0 },
            frame_locked: false,
            metadata: vec![KeyValuePair {
                key: "tick".into(),
                value: tick.to_string(),
            }],
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// `foxglove.SceneUpdate`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneUpdate {
    pub deletions: Vec<Value>,
    pub entities: Vec<SceneEntity>,
}

const ROAD_EDGE: Color = rgba(0.92, 0.92, 0.92, 1.0);
const CENTRE_LINE: Color = rgba(0.6, 0.6, 0.6, 1.0);
const OBSTACLE: Color = rgba(0.85, 0.12, 0.12, 0.9);
const VEHICLE: Color = rgba(0.2, 0.45, 0.95, 0.55);
const FOOTPRINT: Color = rgba(0.2, 0.45, 0.95, 1.0);
const DRIVEN: Color = rgba(0.45, 0.7, 1.0, 1.0);
const WARM_START: Color = rgba(1.0, 0.6, 0.1, 1.0);
const PLAN: Color = rgba(0.15, 0.85, 0.3, 1.0);
const LABEL: Color = rgba(1.0, 1.0, 1.0, 1.0);

/// Height of the drawn vehicle body and obstacles, m (the model is planar).
const BODY_HEIGHT: f64 = 1.4;
const OBSTACLE_HEIGHT: f64 = 1.0;

fn line(kind: LineType, points: Vec<Vector3>, thickness: f64, color: Color) -> LinePrimitive {
    LinePrimitive {
        kind,
        pose: Pose::IDENTITY,
        thickness,
        scale_invariant: false,
        points,
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// What a tick's view shows, in the road frame.
pub struct TickView<'a> {
    pub tick: u64,
    /// Log time of the tick, ns.
    pub time_ns: u64,
    /// The state `(s, d, dpsi)` at the start of the tick.
    pub pose: (f64, f64, f64),
    /// The poses driven so far, the tick's included.
    pub driven: &'a [(f64, f64, f64)],
    /// The warm start's and the plan's positions `(s, d)`, empty when the tick had none.
    pub warm_start: Vec<(f64, f64)>,
    pub plan: Vec<(f64, f64)>,
    pub obstacles: &'a [Obstacle],
    pub label: String,
}

/// The road: its edges and its dashed centre line over the arc lengths `span`, m. It does not change during
/// a run, so it is one message at the start on a topic of its own (a viewer that seeks finds it as the
/// newest message of its topic).
pub fn road_update(road: &Road, span: (f64, f64)) -> SceneUpdate {
    let at = |s: f64, d: f64| {
        let (x, y, _) = road.to_cartesian(s, d);
        Vector3 { x, y, z: 0.0 }
    };
    let mut entity = SceneEntity::new("road", Time::from_ns(0), 0);
    entity.metadata.clear();
    let (s_lo, s_hi) = span;
    let samples = ((s_hi - s_lo) / 0.5).ceil().clamp(2.0, 4000.0) as usize;
    let along = |d: f64| -> Vec<Vector3> {
        (0..=samples)
            .map(|i| at(s_lo + (s_hi - s_lo) * i as f64 / samples as f64, d))
            .collect()
    };
    entity
        .lines
        .push(line(LineType::Strip, along(road.d_min), 0.12, ROAD_EDGE));
    entity
        .lines
        .push(line(LineType::Strip, along(road.d_max), 0.12, ROAD_EDGE));
    // the centre line dashed: every other piece of a line list
    let dashes: Vec<Vector3> = along(0.0).windows(2).step_by(4).flatten().copied().collect();
    entity.lines.push(line(LineType::List, dashes, 0.06, CENTRE_LINE));
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![entity],
    }
}

/// The scene of one tick: the obstacles, the vehicle, the path driven, the warm start and the plan.
pub fn scene_update(road: &Road, vehicle: &VehicleParams, view: &TickView<'_>) -> SceneUpdate {
    let stamp = Time::from_ns(view.time_ns);
    let at = |s: f64, d: f64, z: f64| {
        let (x, y, _) = road.to_cartesian(s, d);
        Vector3 { x, y, z }
    };
    let mut entities = Vec::with_capacity(5 + view.obstacles.len());

    for (i, o) in view.obstacles.iter().enumerate() {
        let mut e = SceneEntity::new(&format!("obstacle/{i}"), stamp, view.tick);
        let c = at(o.s, o.d, 0.5 * OBSTACLE_HEIGHT);
        e.cylinders.push(CylinderPrimitive {
            pose: Pose::planar(c.x, c.y, c.z, 0.0),
            size: Vector3 {
                x: 2.0 * o.radius,
                y: 2.0 * o.radius,
                z: OBSTACLE_HEIGHT,
            },
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: OBSTACLE,
        });
        entities.push(e);
    }

    let mut car = SceneEntity::new("vehicle", stamp, view.tick);
    let (s, d, dpsi) = view.pose;
    let (x, y, heading_ref) = road.to_cartesian(s, d);
    let heading = heading_ref + dpsi;
    let (sin, cos) = heading.sin_cos();
    let offset = vehicle.footprint_center_offset();
    car.cubes.push(CubePrimitive {
        pose: Pose::planar(x + offset * cos, y + offset * sin, 0.5 * BODY_HEIGHT, heading),
        size: Vector3 {
            x: vehicle.length,
            y: vehicle.width,
            z: BODY_HEIGHT,
        },
        color: VEHICLE,
    });
    let corners = crate::render::footprint_polygon(road, vehicle, view.pose)
        .into_iter()
        .map(|(x, y)| Vector3 { x, y, z: 0.02 })
        .collect();
    car.lines.push(line(LineType::Loop, corners, 0.08, FOOTPRINT));
    car.texts.push(TextPrimitive {
        pose: Pose::planar(x, y, BODY_HEIGHT + 0.8, 0.0),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: LABEL,
        text: view.label.clone(),
    });
    entities.push(car);

    let path = |id: &str, points: &[(f64, f64)], z: f64, thickness: f64, color: Color| {
        let mut e = SceneEntity::new(id, stamp, view.tick);
        if points.len() >= 2 {
            let pts = points.iter().map(|&(s, d)| at(s, d, z)).collect();
            e.lines.push(line(LineType::Strip, pts, thickness, color));
        }
        e
    };
    let driven: Vec<(f64, f64)> = view.driven.iter().map(|p| (p.0, p.1)).collect();
    entities.push(path("driven", &driven, 0.03, 0.1, DRIVEN));
    entities.push(path("warm_start", &view.warm_start, 0.05, 0.12, WARM_START));
    entities.push(path("plan", &view.plan, 0.08, 0.16, PLAN));
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

fn object(title: &str, properties: Value) -> Value {
    let required: Vec<String> = properties
        .as_object()
        .map(|p| p.keys().cloned().collect())
        .unwrap_or_default();
    json!({
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

fn number() -> Value {
    json!({ "type": "number" })
}

fn time(title: &str, signed_sec: bool) -> Value {
    let sec = if signed_sec {
        json!({ "type": "integer" })
    } else {
        json!({ "type": "integer", "minimum": 0 })
    };
    object(
        title,
        json!({ "sec": sec, "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 } }),
    )
}

fn vector3(title: &str) -> Value {
    object(title, json!({ "x": number(), "y": number(), "z": number() }))
}

fn color() -> Value {
    let unit = json!({ "type": "number", "minimum": 0, "maximum": 1 });
    object(
        "foxglove.Color",
        json!({ "r": unit, "g": unit, "b": unit, "a": unit }),
    )
}

fn pose() -> Value {
    object(
        "foxglove.Pose",
        json!({
            "position": vector3("foxglove.Vector3"),
            "orientation": object(
                "foxglove.Quaternion",
                json!({ "x": number(), "y": number(), "z": number(), "w": number() }),
            ),
        }),
    )
}

/// The JSON schema of the `foxglove.SceneUpdate` messages this module writes (draft 2020-12), inlined
/// (no `$ref`), as Foxglove's own JSON schemas are.
pub fn scene_update_schema() -> Value {
    let line = object(
        "foxglove.LinePrimitive",
        json!({
            "type": {
                "title": "foxglove.LineType",
                "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST",
                "enum": [0, 1, 2],
            },
            "pose": pose(),
            "thickness": number(),
            "scale_invariant": { "type": "boolean" },
            "points": array(vector3("foxglove.Point3")),
            "color": color(),
            "colors": array(color()),
            "indices": array(json!({ "type": "integer", "minimum": 0 })),
        }),
    );
    let cube = object(
        "foxglove.CubePrimitive",
        json!({ "pose": pose(), "size": vector3("foxglove.Vector3"), "color": color() }),
    );
    let cylinder = object(
        "foxglove.CylinderPrimitive",
        json!({
            "pose": pose(),
            "size": vector3("foxglove.Vector3"),
            "bottom_scale": number(),
            "top_scale": number(),
            "color": color(),
        }),
    );
    let text = object(
        "foxglove.TextPrimitive",
        json!({
            "pose": pose(),
            "billboard": { "type": "boolean" },
            "font_size": number(),
            "scale_invariant": { "type": "boolean" },
            "color": color(),
            "text": { "type": "string" },
        }),
    );
    // primitive kinds this module never fills: arrays that must stay empty
    let unused = json!({ "type": "array", "maxItems": 0 });
    let entity = object(
        "foxglove.SceneEntity",
        json!({
            "timestamp": time("time", false),
            "frame_id": { "type": "string" },
            "id": { "type": "string" },
            "lifetime": time("duration", true),
            "frame_locked": { "type": "boolean" },
            "metadata": array(object(
                "foxglove.KeyValuePair",
                json!({ "key": { "type": "string" }, "value": { "type": "string" } }),
            )),
            "arrows": unused,
            "cubes": array(cube),
            "spheres": unused,
            "cylinders": array(cylinder),
            "lines": array(line),
            "triangles": unused,
            "texts": array(text),
            "models": unused,
        }),
    );
    let mut schema = object(
        SCHEMA_NAME,
        json!({ "deletions": { "type": "array", "maxItems": 0 }, "entities": array(entity) }),
    );
    if let Value::Object(map) = &mut schema {
        map.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        map.insert(
            "description".into(),
            json!("An update to the entities displayed in a 3D scene (the fields saarti writes)"),
        );
    }
    schema
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_heading_turns_about_z() {
        let p = Pose::planar(1.0, 2.0, 0.0, std::f64::consts::PI);
        assert!((p.orientation.z - 1.0).abs() < 1e-15 && p.orientation.w.abs() < 1e-15);
        assert_eq!(
            Time::from_ns(2_500_000_001),
            Time {
                sec: 2,
                nsec: 500_000_001
            }
        );
    }

    #[test]
    fn every_entity_field_of_the_schema_is_written_and_no_other() {
        let road = Road::new(&model::RoadConfig::constant_curvature(0.01));
        let vehicle = VehicleParams::default();
        let obstacles = [Obstacle {
            s: 15.0,
            d: 0.0,
            radius: 1.0,
        }];
        let driven = [(0.0, 0.0, 0.0), (1.5, 0.1, 0.01)];
        let view = TickView {
            tick: 1,
            time_ns: 100_000_000,
            pose: driven[1],
            driven: &driven,
            warm_start: vec![(1.5, 0.1), (3.0, 0.2)],
            plan: vec![(1.5, 0.1), (3.1, 0.3)],
            obstacles: &obstacles,
            label: "tick 1".into(),
        };
        let update = serde_json::to_value(scene_update(&road, &vehicle, &view)).unwrap();
        let road_update = serde_json::to_value(road_update(&road, (-10.0, 40.0))).unwrap();
        let schema = scene_update_schema();
        let entity_fields = schema["properties"]["entities"]["items"]["required"].clone();
        let mut entities = road_update["entities"].as_array().unwrap().clone();
        entities.extend(update["entities"].as_array().unwrap().iter().cloned());
        // the road; the obstacle, the vehicle, the path driven, the warm start, the plan
        assert_eq!(entities.len(), 6);
        for entity in &entities {
            let mut written: Vec<&String> = entity.as_object().unwrap().keys().collect();
            written.sort();
            let mut wanted: Vec<&str> = entity_fields
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap())
                .collect();
            wanted.sort();
            assert_eq!(written, wanted);
            assert_eq!(entity["frame_id"], FRAME);
        }
        // the dashed centre line is a list of pairs
        let road_lines = entities[0]["lines"].as_array().unwrap();
        assert_eq!(road_lines[2]["points"].as_array().unwrap().len() % 2, 0);
    }
}
