//! Who owns a namespace's services: the runner creates every service of a run with attributes naming the run
//! (a random run id and the layout version); a stage opens only services that carry its run's id. This
//! guards against accidents and start-up races with other applications (a stale service, a second run in the
//! same namespace, another application's service of the same name), not against a hostile process of the
//! same user: iceoryx2 services are files of that user, who can write any attribute.

use core::fmt;

use iceoryx2::prelude::{AttributeSpecifier, AttributeVerifier};
use iceoryx2::service::attribute::{AttributeKey, AttributeSet, AttributeValue};
use iceoryx2_bb_container::semantic_string::SemanticString as _;

use crate::error::IpcError;

/// Attribute key of the run id.
pub const RUN_ID_KEY: &str = "saarti.run_id";
/// Attribute key of the payload layout version (`msg::LAYOUT_VERSION`).
pub const LAYOUT_VERSION_KEY: &str = "saarti.layout_version";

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

    /// The attributes the runner creates a service with.
    pub(crate) fn specifier(&self) -> Result<AttributeSpecifier, IpcError> {
        let mut spec = AttributeSpecifier::new();
        for (key, value) in self.pairs() {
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
