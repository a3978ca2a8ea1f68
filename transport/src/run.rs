//! Who owns a namespace's services: the runner creates every service of a run with attributes naming the run
//! (a random run id and the layout version); a stage opens only services that carry its run's id. This
//! guards against accidents and start-up races with other applications (a stale service, a second run in the
//! same namespace, another application's service of the same name), not against a hostile process of the
//! same user: iceoryx2 services are files of that user, who can write any attribute.

use core::fmt;

use iceoryx2::prelude::{AttributeSpecifier, AttributeVerifier};
use iceoryx2::service::attribute::{AttributeKey, AttributeSet, AttributeValue};
use iceoryx2_bb_container::semantic_string::SemanticString as _;

use msg::Topic;

use crate::error::IpcError;

/// Attribute key of the run id.
pub const RUN_ID_KEY: &str = "saarti.run_id";
/// Attribute key of the payload layout version (`msg::LAYOUT_VERSION`).
pub const LAYOUT_VERSION_KEY: &str = "saarti.layout_version";
/// Attribute key of the payload's iceoryx2 type name (`saarti::PlanMsg::v2`; for an event service, what its
/// notifications mean).
pub const PAYLOAD_KEY: &str = "saarti.payload";
/// Attribute key of the payload's size, bytes (of one candidate for the slices of `sampler/candidates`).
pub const PAYLOAD_SIZE_KEY: &str = "saarti.payload_size";
/// Attribute key of the payload's alignment, bytes.
pub const PAYLOAD_ALIGN_KEY: &str = "saarti.payload_align";
/// Attribute key of the payload's units and frames ([`msg::Topic::units`]).
pub const UNITS_KEY: &str = "saarti.units";
/// Attribute key of the user header of `sampler/candidates`: type name, size and alignment.
pub const USER_HEADER_KEY: &str = "saarti.user_header";
/// Attribute key of where the field-by-field layout is documented.
pub const LAYOUT_DOC_KEY: &str = "saarti.layout_doc";
/// Where the payloads' field tables are (also printed by `saarti layouts`).
const LAYOUT_DOC: &str = "docs/PIPELINE.md, section Payload layouts (or: saarti layouts)";

/// The identity of one run: the attributes its services carry.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct RunIdentity {
    run_id: String,
}

impl RunIdentity {
    /// A fresh random run id (64 bits from the kernel's random source, as hex).
    pub fn random() -> Self {
        let mut bytes = [0u8; 8];
        // SAFETY: getrandom(2) writes at most `bytes.len()` bytes into the buffer.
        let n = unsafe { libc::getrandom(bytes.as_mut_ptr().cast(), bytes.len(), 0) };
        if n != bytes.len() as isize {
            // no entropy source: fall back to the clock and the pid, unique enough to tell runs apart
            let now = crate::monotonic_ns();
            bytes = (now ^ (u64::from(std::process::id()) << 32)).to_le_bytes();
        }
        Self {
            run_id: format!("{:016x}", u64::from_le_bytes(bytes)),
        }
    }

    /// The identity of a run id given on a stage's command line (1 to 64 ASCII letters and digits).
    pub fn new(run_id: &str) -> Result<Self, IpcError> {
        if run_id.is_empty() || run_id.len() > 64 || !run_id.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(IpcError::InvalidName {
                what: "run id",
                name: run_id.to_owned(),
                reason: "must be 1 to 64 ASCII letters and digits".into(),
            });
        }
        Ok(Self {
            run_id: run_id.to_owned(),
        })
    }

    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    fn pairs(&self) -> [(&'static str, String); 2] {
        [
            (RUN_ID_KEY, self.run_id.clone()),
            (LAYOUT_VERSION_KEY, msg::LAYOUT_VERSION.to_string()),
        ]
    }

    /// Every attribute the runner gives `topic`'s publish-subscribe service (`event: false`) or its event
    /// service (`event: true`): the run's identity, then what a reader in another language needs to find
    /// its way: the payload's type name, size and alignment, its units, the user header of the candidate
    /// batches and where the field tables are. At most 8 (iceoryx2's limit).
    pub fn service_attributes(&self, topic: Topic, event: bool) -> Vec<(&'static str, String)> {
        let mut pairs: Vec<(&'static str, String)> = self.pairs().into();
        if event {
            pairs.push((
                PAYLOAD_KEY,
                format!("event: one notification per message on {}", topic.path()),
            ));
            return pairs;
        }
        let (type_name, size, align) = msg::layout::topic_payload(topic);
        pairs.push((PAYLOAD_KEY, type_name.to_owned()));
        pairs.push((PAYLOAD_SIZE_KEY, size.to_string()));
        pairs.push((PAYLOAD_ALIGN_KEY, align.to_string()));
        pairs.push((UNITS_KEY, topic.units().to_owned()));
        if topic == Topic::Candidates {
            let header = core::mem::size_of::<msg::CandidateBatchHeader>();
            // SAFETY: `type_name` returns the derive's `#[type_name]` string; no other precondition.
            let name = unsafe { <msg::CandidateBatchHeader as msg::ZeroCopySend>::type_name() };
            pairs.push((
                USER_HEADER_KEY,
                format!(
                    "{name}, {header} B, align {}",
                    core::mem::align_of::<msg::CandidateBatchHeader>()
                ),
            ));
        }
        pairs.push((LAYOUT_DOC_KEY, LAYOUT_DOC.to_owned()));
        pairs
    }

    /// The attributes the runner creates `topic`'s service (or its event service) with.
    pub(crate) fn specifier(&self, topic: Topic, event: bool) -> Result<AttributeSpecifier, IpcError> {
        let mut spec = AttributeSpecifier::new();
        for (key, value) in self.service_attributes(topic, event) {
            let (key, value) = key_value(key, &value)?;
            spec = spec
                .define(&key, &value)
                .map_err(|e| attribute_error(format!("{e:?}")))?;
        }
        Ok(spec)
    }

    /// What a stage requires of a service it opens.
    pub(crate) fn verifier(&self) -> Result<AttributeVerifier, IpcError> {
        let mut verifier = AttributeVerifier::new();
        for (key, value) in self.pairs() {
            let (key, value) = key_value(key, &value)?;
            verifier = verifier
                .require(&key, &value)
                .map_err(|e| attribute_error(format!("{e:?}")))?;
        }
        Ok(verifier)
    }
}

impl fmt::Display for RunIdentity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.run_id)
    }
}

fn attribute_error(detail: String) -> IpcError {
    IpcError::Service {
        service: "(attributes)".into(),
        pattern: "attributes",
        detail,
    }
}

fn key_value(key: &str, value: &str) -> Result<(AttributeKey, AttributeValue), IpcError> {
    let key = AttributeKey::try_from(key).map_err(|e| attribute_error(format!("key {key}: {e:?}")))?;
    let value =
        AttributeValue::try_from(value).map_err(|e| attribute_error(format!("value {value}: {e:?}")))?;
    Ok((key, value))
}

/// Who owns a service, from its attributes: `run <id>` for a saarti run, or what else it says.
pub(crate) fn owner_of(attributes: &AttributeSet) -> String {
    let get = |key: &str| {
        attributes
            .iter()
            .find(|a| a.key().as_bytes() == key.as_bytes())
            .map(|a| String::from_utf8_lossy(a.value().as_bytes()).into_owned())
    };
    match (get(RUN_ID_KEY), get(LAYOUT_VERSION_KEY)) {
        (Some(run), Some(layout)) => format!("saarti run {run}, layout version {layout}"),
        (Some(run), None) => format!("saarti run {run}"),
        _ if attributes.iter().next().is_none() => "no run id (not created by a saarti runner)".into(),
        _ => {
            let pairs: Vec<String> = attributes
                .iter()
                .map(|a| {
                    format!(
                        "{}={}",
                        String::from_utf8_lossy(a.key().as_bytes()),
                        String::from_utf8_lossy(a.value().as_bytes())
                    )
                })
                .collect();
            format!("another application ({})", pairs.join(", "))
        }
    }
}

/// The attributes of every service of a run as a Markdown table (`<run id>` for the run's id), for
/// docs/PIPELINE.md and `saarti layouts`.
pub fn service_attributes_markdown() -> String {
    let run = RunIdentity {
        run_id: "<run id>".to_owned(),
    };
    let mut out = String::from("| service | attribute | value |\n|---|---|---|\n");
    for topic in Topic::ALL {
        for (event, kind) in [(false, "publish-subscribe"), (true, "event")] {
            for (key, value) in run.service_attributes(topic, event) {
                out += &format!("| `<ns>/{}` ({kind}) | `{key}` | {value} |\n", topic.path());
            }
        }
    }
    out
}
