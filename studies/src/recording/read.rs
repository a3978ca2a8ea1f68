//! Reading a saarti MCAP file back for replay: the scenario and the run's options from the scenario
//! channel, the payloads from the raw channels, each checked to be of this build's layout.

use std::path::Path;

use msg::{LAYOUT_VERSION, Payload, PlanMsg, PlantStateMsg, SceneMsg, WarmStartMsg};
use runtime::scenario::{Scenario, ScenarioError};
use runtime::{Clock, Strategy};

use super::channels::{RAW_ENCODING, topic};

/// Why a file cannot be replayed (bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {path}: {message}")]
    Io { path: String, message: String },
    #[error("{path} is not a readable MCAP file: {message}")]
    NotMcap { path: String, message: String },
    #[error("{path} has no channel {topic}: it is not a recording of saarti run or saarti record")]
    MissingChannel { path: String, topic: &'static str },
    #[error("{path}: channel {topic}: {message}")]
    BadChannel {
        path: String,
        topic: &'static str,
        message: String,
    },
    #[error("{path}: message {index} of {topic}: {message}")]
    BadMessage {
        path: String,
        topic: &'static str,
        index: usize,
        message: String,
    },
    #[error("{path}: the recorded scenario: {error}")]
    Scenario { path: String, error: ScenarioError },
}

/// What a replay needs of a recording.
#[derive(Debug, Clone)]
pub struct Recorded {
    pub scenario: Scenario,
    pub strategy: Strategy,
    pub clock: Clock,
    /// What wrote it (`saarti run`, `saarti record`).
    pub source: String,
    pub states: Vec<PlantStateMsg>,
    pub scenes: Vec<SceneMsg>,
    pub warm_starts: Vec<WarmStartMsg>,
    pub plans: Vec<PlanMsg>,
}

/// The fields of the scenario channel replay uses.
#[derive(serde::Deserialize)]
struct ScenarioFields {
    scenario_toml: String,
    strategy: String,
    clock: String,
    source: String,
    layout_version: u32,
}

/// Read `path`.
pub fn read_recording(path: &Path) -> Result<Recorded, ReadError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ReadError::Io {
        path: name.clone(),
        message: e.to_string(),
    })?;
    let not_mcap = |e: ::mcap::McapError| ReadError::NotMcap {
        path: name.clone(),
        message: e.to_string(),
    };
    let mut scenario_text: Option<Vec<u8>> = None;
    let mut raw: [Vec<Vec<u8>>; 4] = Default::default();
    let mut seen = [false; 4];
    for message in ::mcap::MessageStream::new(&bytes).map_err(not_mcap)? {
        let message = message.map_err(not_mcap)?;
        let channel = &message.channel;
        if channel.topic == topic::SCENARIO {
            scenario_text.get_or_insert_with(|| message.data.to_vec());
            continue;
        }
        let Some(k) = topic::RAW.iter().position(|t| *t == channel.topic) else {
            continue;
        };
        if !seen[k] {
            check_raw_channel(&name, k, channel)?;
            seen[k] = true;
        }
        raw[k].push(message.data.into_owned());
    }
    let text = scenario_text.ok_or_else(|| ReadError::MissingChannel {
        path: name.clone(),
        topic: topic::SCENARIO,
    })?;
    let bad_scenario = |message: String| ReadError::BadChannel {
        path: name.clone(),
        topic: topic::SCENARIO,
        message,
    };
    let fields: ScenarioFields = serde_json::from_slice(&text).map_err(|e| bad_scenario(e.to_string()))?;
    if fields.layout_version != LAYOUT_VERSION {
        return Err(bad_scenario(format!(
            "recorded with payload layout version {}, this build has {LAYOUT_VERSION}: replay it with the \
             saarti that recorded it",
            fields.layout_version
        )));
    }
    let strategy: Strategy = fields
        .strategy
        .parse()
        .map_err(|e| bad_scenario(format!("{e}")))?;
    let clock: Clock = fields.clock.parse().map_err(|e| bad_scenario(format!("{e}")))?;
    let scenario = Scenario::from_toml(&fields.scenario_toml).map_err(|error| ReadError::Scenario {
        path: name.clone(),
        error,
    })?;
    for (k, present) in seen.iter().enumerate() {
        if !present {
            return Err(ReadError::MissingChannel {
                path: name.clone(),
                topic: topic::RAW[k],
            });
        }
    }
    let [states, scenes, warm_starts, plans] = raw;
    Ok(Recorded {
        scenario,
        strategy,
        clock,
        source: fields.source,
        states: decode(&name, topic::RAW_STATE, &states)?,
        scenes: decode(&name, topic::RAW_SCENE, &scenes)?,
        warm_starts: decode(&name, topic::RAW_WARM_START, &warm_starts)?,
        plans: decode(&name, topic::RAW_PLAN, &plans)?,
    })
}

fn type_name<T: Payload>() -> &'static str {
    // SAFETY: reading the type name is harmless; the unsafe of `type_name` is about implementing it.
    unsafe { <T as msg::ZeroCopySend>::type_name() }
}

/// The raw channel `k` of [`topic::RAW`] must carry this build's payload, in this machine's byte order.
fn check_raw_channel(path: &str, k: usize, channel: &::mcap::Channel<'_>) -> Result<(), ReadError> {
    let topic = topic::RAW[k];
    let (expected, size) = match k {
        0 => (
            type_name::<PlantStateMsg>(),
            core::mem::size_of::<PlantStateMsg>(),
        ),
        1 => (type_name::<SceneMsg>(), core::mem::size_of::<SceneMsg>()),
        2 => (type_name::<WarmStartMsg>(), core::mem::size_of::<WarmStartMsg>()),
        _ => (type_name::<PlanMsg>(), core::mem::size_of::<PlanMsg>()),
    };
    let bad = |message: String| ReadError::BadChannel {
        path: path.to_string(),
        topic,
        message,
    };
    if channel.message_encoding != RAW_ENCODING {
        return Err(bad(format!(
            "message encoding `{}`, expected `{RAW_ENCODING}`",
            channel.message_encoding
        )));
    }
    let meta = |key: &str| channel.metadata.get(key).map(String::as_str).unwrap_or("");
    if meta("type_name") != expected || meta("size") != size.to_string() {
        return Err(bad(format!(
            "carries {} of {} bytes, this build reads {expected} of {size} bytes: replay it with the saarti \
             that recorded it",
            meta("type_name"),
            meta("size")
        )));
    }
    if meta("endianness") != msg::bytes::NATIVE_ENDIAN {
        return Err(bad(format!(
            "recorded {}-endian, this machine is {}-endian",
            meta("endianness"),
            msg::bytes::NATIVE_ENDIAN
        )));
    }
    Ok(())
}

fn decode<T: Payload>(path: &str, topic: &'static str, items: &[Vec<u8>]) -> Result<Vec<T>, ReadError> {
    items
        .iter()
        .enumerate()
        .map(|(index, bytes)| {
            let message: T = msg::bytes::from_bytes(bytes).ok_or_else(|| ReadError::BadMessage {
                path: path.to_string(),
                topic,
                index,
                message: format!(
                    "{} bytes, a {} has {}",
                    bytes.len(),
                    type_name::<T>(),
                    core::mem::size_of::<T>()
                ),
            })?;
            if message.header().layout_version != LAYOUT_VERSION {
                return Err(ReadError::BadMessage {
                    path: path.to_string(),
                    topic,
                    index,
                    message: format!(
                        "layout version {} in its header, this build has {LAYOUT_VERSION}",
                        message.header().layout_version
                    ),
                });
            }
            Ok(message)
        })
        .collect()
}
