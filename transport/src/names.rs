//! Namespaces and stage names: a topic's service is `<namespace>/<topic path>` ([`msg::Topic::path`]).

use core::fmt;
use core::str::FromStr;

use crate::error::IpcError;
use msg::Topic;

/// Longest namespace accepted, bytes. Service names are `<namespace>/<topic path>` (at most 19 more bytes)
/// and node names `<namespace>/<stage>`; iceoryx2 allows 255 and 128.
pub const MAX_NAMESPACE_LEN: usize = 64;

/// Longest stage name accepted, bytes (node names are `<namespace>/<stage>`).
pub const MAX_STAGE_NAME_LEN: usize = 32;

/// The namespace every service of one pipeline instance lives under (`--namespace`, default `saarti`), so
/// several instances and other iceoryx2 applications share a machine.
///
/// Valid: 1 to [`MAX_NAMESPACE_LEN`] bytes of ASCII letters, digits, `_` and `-`, in segments separated by
/// single `/` (`saarti`, `ci/run-17`); no leading, trailing or doubled `/`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Namespace(String);

impl Namespace {
    /// The default namespace, `saarti`.
    pub const DEFAULT: &'static str = "saarti";

    /// Validates `name` (see the type's documentation).
    pub fn new(name: &str) -> Result<Self, IpcError> {
        validate(name, "namespace", MAX_NAMESPACE_LEN, true)?;
        Ok(Self(name.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// `<namespace>/<topic path>`, e.g. `saarti/optimizer/plan`; the event service of a topic has the same
    /// name (iceoryx2 keys a service by name and messaging pattern, so the two do not collide).
    pub fn service_name(&self, topic: Topic) -> String {
        format!("{}/{}", self.0, topic.path())
    }

    /// Whether `service_name` belongs to this namespace (`saarti/x` does, `saarti2/x` does not).
    pub fn contains(&self, service_name: &str) -> bool {
        service_name
            .strip_prefix(self.0.as_str())
            .is_some_and(|rest| rest.starts_with('/'))
    }
}

impl Default for Namespace {
    fn default() -> Self {
        Self(Self::DEFAULT.to_owned())
    }
}

impl fmt::Display for Namespace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl FromStr for Namespace {
    type Err = IpcError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

/// Checks a stage name: 1 to [`MAX_STAGE_NAME_LEN`] bytes of ASCII letters, digits, `_` and `-`.
pub(crate) fn validate_stage_name(name: &str) -> Result<(), IpcError> {
    validate(name, "stage name", MAX_STAGE_NAME_LEN, false)
}

fn validate(name: &str, what: &'static str, max_len: usize, allow_slash: bool) -> Result<(), IpcError> {
    let refuse = |reason: String| {
        Err(IpcError::InvalidName {
            what,
            name: name.to_owned(),
            reason,
        })
    };
    if name.is_empty() {
        return refuse("must not be empty".into());
    }
    if name.len() > max_len {
        return refuse(format!(
            "is {} bytes long, at most {max_len} are allowed",
            name.len()
        ));
    }
    if let Some((i, c)) = name
        .char_indices()
        .find(|&(_, c)| !(c.is_ascii_alphanumeric() || c == '_' || c == '-' || (allow_slash && c == '/')))
    {
        let allowed = if allow_slash {
            "ASCII letters, digits, '_', '-' and '/' between segments"
        } else {
            "ASCII letters, digits, '_' and '-'"
        };
        return refuse(format!(
            "character {c:?} at byte {i} is not allowed (allowed: {allowed})"
        ));
    }
    if allow_slash && (name.starts_with('/') || name.ends_with('/') || name.contains("//")) {
        return refuse("'/' only separates non-empty segments (no leading, trailing or doubled '/')".into());
    }
    Ok(())
}
