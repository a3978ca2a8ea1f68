//! Errors of the transport, each naming the service (or node) and what went wrong.

use thiserror::Error;

/// Advice appended to every layout error.
pub const REBUILD_ADVICE: &str = "rebuild all saarti processes from the same source";

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum IpcError {
    /// A namespace or stage name that cannot name services or nodes.
    #[error("invalid {what} {name:?}: {reason}")]
    InvalidName {
        what: &'static str,
        name: String,
        reason: String,
    },

    /// The service exists with a payload of another type name, size or alignment: a process built from
    /// another source (or another layout version) created it.
    #[error(
        "service {service} carries another payload layout ({found}; this process expects {expected}); {REBUILD_ADVICE}"
    )]
    PayloadLayout {
        service: String,
        /// What the existing service carries, e.g. `saarti::PlanMsg::v1, 4536 B, align 8`.
        found: String,
        /// What this process was built with.
        expected: String,
    },

    /// A received message whose header names another layout version than this process was built with.
    #[error(
        "service {service} delivered a message of layout version {found}, this process has layout version {expected}; {REBUILD_ADVICE}"
    )]
    LayoutVersion {
        service: String,
        found: u32,
        expected: u32,
    },

    /// The service exists with a QoS (buffer sizes, port counts, overflow) that this build does not accept,
    /// e.g. left behind by another build or another application using the same name.
    #[error(
        "service {service} exists with an incompatible QoS ({detail}); {REBUILD_ADVICE}, or pick another --namespace"
    )]
    Qos { service: String, detail: String },

    /// The service exists but was created by another iceoryx2 version.
    #[error("service {service} was created by another iceoryx2 version; {REBUILD_ADVICE}")]
    Iceoryx2Version { service: String },

    /// Every port slot of the service is taken (e.g. a second process publishing the same topic).
    #[error(
        "service {service}: no {port} slot left ({detail}); is another instance running in this namespace?"
    )]
    PortsExhausted {
        service: String,
        port: &'static str,
        detail: String,
    },

    /// The service exists but does not belong to this run (another run, a stale service, another
    /// application's service of the same name).
    #[error("service {service} does not belong to this run (its owner: {owner}); refusing to use it")]
    ForeignService { service: String, owner: String },

    /// A stage of a run found no service to open: the runner creates every service of a run.
    #[error(
        "service {service} does not exist: the runner creates every service of a run before its stages start"
    )]
    NotCreated { service: String },

    /// The runner could not create a service of its run because it exists already.
    #[error(
        "namespace in use: service {service} exists already (its owner: {owner}); choose another --namespace"
    )]
    NamespaceInUse { service: String, owner: String },

    /// Any other failure while opening or creating a service.
    #[error("service {service}: cannot open or create the {pattern} service ({detail})")]
    Service {
        service: String,
        pattern: &'static str,
        detail: String,
    },

    /// Creating a publisher, subscriber, notifier or listener failed for another reason.
    #[error("service {service}: cannot create the {port} ({detail})")]
    Port {
        service: String,
        port: &'static str,
        detail: String,
    },

    /// A batch larger than the publisher was opened for, or an invalid batch configuration.
    #[error("service {service}: {detail}")]
    Batch { service: String, detail: String },

    /// Loaning a sample failed (all loans in use, or the segment is exhausted).
    #[error("service {service}: cannot loan a sample ({detail})")]
    Loan { service: String, detail: String },

    /// Delivering a sample failed.
    #[error("service {service}: cannot send ({detail})")]
    Send { service: String, detail: String },

    /// Receiving a sample failed (e.g. more samples held than the QoS allows).
    #[error("service {service}: cannot receive ({detail})")]
    Receive { service: String, detail: String },

    /// Creating the node of a stage failed.
    #[error("node {node}: {detail}")]
    Node { node: String, detail: String },

    /// Creating or running the wait set failed.
    #[error("wait: {detail}")]
    Wait { detail: String },

    /// Listing nodes or services failed.
    #[error("cannot list iceoryx2 {what} ({detail})")]
    List { what: &'static str, detail: String },
}
