//! The iceoryx2 node of one participant of the pipeline (a stage process, the recorder, an observer) and
//! the only code of the workspace that opens iceoryx2 services.

use core::fmt::Debug;
use core::mem::{align_of, size_of};
use std::path::PathBuf;

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder, NodeCleanupFailure, NodeState};
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::prelude::{
    AllocationStrategy, BackpressureStrategy, CallbackProgression, IceoryxSend, MessagingPattern, NodeName,
    PortName, ServiceName, SignalHandlingMode, ZeroCopySend,
};
use iceoryx2::service::Service as _;
use iceoryx2::service::builder::event::{
    Builder as EventBuilder, EventCreateError, EventOpenError, EventOpenOrCreateError,
};
use iceoryx2::service::builder::publish_subscribe::{
    Builder as PubSubBuilder, PublishSubscribeCreateError, PublishSubscribeOpenError,
    PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};
use iceoryx2::service::static_config::message_type_details::{TypeDetail, TypeVariant};

use crate::batch::{BatchConfig, BatchInbox, BatchOutbox, CandidateSlice};
use crate::error::IpcError;
use crate::names::{Namespace, validate_stage_name};
use crate::port::{Inbox, Outbox};
use crate::qos::EVENT_ID_MAX;
use crate::run::{RunIdentity, owner_of};
use crate::service::{Channel, Ipc};
use crate::signal::install_termination_handler;
use crate::wait::{WaitMode, Waiter};
use model::Candidate;
use msg::CandidateBatchHeader;
use msg::Payload;
use msg::Qos;
use msg::Topic;

/// Dead nodes found and cleaned up when a stage starts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes (of any iceoryx2 application under the same configuration) whose stale files and port
    /// slots were removed.
    pub removed: u64,
    /// Dead nodes that could not be removed (e.g. insufficient permissions).
    pub failed: u64,
}

/// How an endpoint gets the services its ports need.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Access {
    /// Open a service, or create it when it does not exist (tools, tests, benchmarks: no runner).
    OpenOrCreate,
    /// Open an existing service whatever its owner (observers of a live pipeline).
    Open,
    /// Open only services of this run (a pipeline's stages and recorder); never create one.
    Run(RunIdentity),
}

/// One participant of the pipeline in one process: an iceoryx2 node named `<namespace>/<name>` from which
/// it opens its ports.
pub struct Endpoint {
    node: Node<Ipc>,
    namespace: Namespace,
    name: String,
    wait_mode: WaitMode,
    access: Access,
}

/// Every service of one run, created by the runner with the run's attributes and kept alive while it lives:
/// stages open them, never create them, so a stale or foreign service of the same name is refused.
pub struct RunServices {
    _fixed: Vec<Box<dyn core::any::Any>>,
    _batch: publish_subscribe::PortFactory<Ipc, CandidateSlice, CandidateBatchHeader>,
    _events: Vec<event::PortFactory<Ipc>>,
}

impl Endpoint {
    /// Installs the SIGINT/SIGTERM handler, removes the resources of dead nodes a crash left behind
    /// (reported, for the caller to log) and creates the node.
    pub fn open(
        namespace: &Namespace,
        stage: &str,
        wait_mode: WaitMode,
    ) -> Result<(Self, CleanupReport), IpcError> {
        validate_stage_name(stage)?;
        install_termination_handler();
        let report = cleanup_dead_nodes()?;
        let node_name = format!("{namespace}/{stage}");
        let node_error = |detail: String| IpcError::Node {
            node: node_name.clone(),
            detail,
        };
        let node = NodeBuilder::new()
            .name(&NodeName::new(&node_name).map_err(|e| node_error(format!("invalid node name: {e:?}")))?)
            // The wait loop handles signals through `signal`; Node::wait is not used.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| node_error(format!("cannot create the node: {e:?}")))?;
        Ok((
            Self {
                node,
                namespace: namespace.clone(),
                name: stage.to_owned(),
                wait_mode,
                access: Access::OpenOrCreate,
            },
            report,
        ))
    }

    /// From now on open only services of `run` (created by its runner), and never create one.
    pub fn for_run(mut self, run: &RunIdentity) -> Self {
        self.access = Access::Run(run.clone());
        self
    }

    /// From now on open services only (of whatever owner), never create one: an observer.
    pub fn observer(mut self) -> Self {
        self.access = Access::Open;
        self
    }

    /// Create every service of `run` in this namespace, with the run's attributes. Fails with
    /// [`IpcError::NamespaceInUse`] when any of them exists already (another run, or another application's
    /// service of the same name): of two runs started at once in one namespace, exactly one gets them.
    pub fn create_run_services(
        &self,
        run: &RunIdentity,
        batch: BatchConfig,
    ) -> Result<RunServices, IpcError> {
        // the event services first: a reader that waits for a publish-subscribe service to appear then finds
        // its event service there too
        let mut events = Vec::new();
        for topic in Topic::ALL {
            let name = self.namespace.service_name(topic);
            let builder = event_builder(&self.node, &service_name(&name)?, topic);
            events.push(
                builder
                    .create_with_attributes(&run.specifier(topic, true)?)
                    .map_err(|e| event_create_error(&name, e))?,
            );
        }
        let fixed: Vec<Box<dyn core::any::Any>> = vec![
            Box::new(self.create_fixed::<msg::PlantStateMsg>(run)?),
            Box::new(self.create_fixed::<msg::SceneMsg>(run)?),
            Box::new(self.create_fixed::<msg::WarmStartMsg>(run)?),
            Box::new(self.create_fixed::<msg::PlanMsg>(run)?),
            Box::new(self.create_fixed::<msg::TelemetryMsg>(run)?),
        ];
        let name = self.namespace.service_name(Topic::Candidates);
        batch.check(&name)?;
        let batch_service = with_qos(
            self.node
                .service_builder(&service_name(&name)?)
                .publish_subscribe::<CandidateSlice>()
                .user_header::<CandidateBatchHeader>(),
            &Topic::Candidates.qos(),
        )
        .create_with_attributes(&run.specifier(Topic::Candidates, false)?)
        .map_err(|e| create_error(&name, e))?;
        Ok(RunServices {
            _fixed: fixed,
            _batch: batch_service,
            _events: events,
        })
    }

    fn create_fixed<T: Payload>(
        &self,
        run: &RunIdentity,
    ) -> Result<publish_subscribe::PortFactory<Ipc, T, ()>, IpcError> {
        let name = self.namespace.service_name(T::TOPIC);
        with_qos(
            self.node
                .service_builder(&service_name(&name)?)
                .publish_subscribe::<T>(),
            &T::TOPIC.qos(),
        )
        .create_with_attributes(&run.specifier(T::TOPIC, false)?)
        .map_err(|e| create_error(&name, e))
    }

    pub fn namespace(&self) -> &Namespace {
        &self.namespace
    }

    /// The stage name given to [`Endpoint::open`].
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn wait_mode(&self) -> WaitMode {
        self.wait_mode
    }

    /// A waiter of this stage's [`WaitMode`].
    pub fn waiter(&self) -> Result<Waiter, IpcError> {
        Waiter::new(self.wait_mode)
    }

    /// The publisher of `T`'s topic (one per namespace).
    pub fn outbox<T: Payload>(&self) -> Result<Outbox<T>, IpcError> {
        let channel = self.open_fixed::<T>()?;
        let qos = T::TOPIC.qos();
        let publisher = channel
            .pubsub
            .publisher_builder()
            .name(&self.port_name())
            .max_loaned_samples(qos.publisher_max_loaned)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| publisher_error(&channel.name, e))?;
        let notifier = self.notifier(&channel.name, &channel.event)?;
        Ok(Outbox::new(publisher, notifier, channel))
    }

    /// A subscriber of `T`'s topic with a stage's queue ([`msg::Qos::subscriber_buffer`]); it is handed the
    /// last message published before it connected.
    pub fn inbox<T: Payload>(&self) -> Result<Inbox<T>, IpcError> {
        self.inbox_with_queue(T::TOPIC.qos().subscriber_buffer)
    }

    /// A subscriber of `T`'s topic with the deepest queue the service admits
    /// ([`msg::Qos::subscriber_max_buffer`]): for a recorder, which must not lose a tick while it writes.
    pub fn deep_inbox<T: Payload>(&self) -> Result<Inbox<T>, IpcError> {
        self.inbox_with_queue(T::TOPIC.qos().subscriber_max_buffer)
    }

    fn inbox_with_queue<T: Payload>(&self, queue: usize) -> Result<Inbox<T>, IpcError> {
        let channel = self.open_fixed::<T>()?;
        let qos = T::TOPIC.qos();
        let subscriber = channel
            .pubsub
            .subscriber_builder()
            .name(&self.port_name())
            .buffer_size(queue)
            // the history a reader can take is bounded by its queue
            .history_request(qos.history.min(queue))
            .create()
            .map_err(|e| subscriber_error(&channel.name, e))?;
        let listener = self.listener(&channel.name, &channel.event)?;
        Ok(Inbox::new(subscriber, listener, channel))
    }

    /// The publisher of candidate batches, preallocating for `config` (see
    /// [`crate::publisher_memory`]).
    pub fn batch_outbox(&self, config: BatchConfig) -> Result<BatchOutbox, IpcError> {
        let name = self.namespace.service_name(Topic::Candidates);
        config.check(&name)?;
        let channel = self.open_batch()?;
        let publisher = channel
            .pubsub
            .publisher_builder()
            .name(&self.port_name())
            .initial_max_slice_len(config.max_slice_len)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(config.max_loaned)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| publisher_error(&channel.name, e))?;
        let notifier = self.notifier(&channel.name, &channel.event)?;
        Ok(BatchOutbox::new(publisher, notifier, channel, config))
    }

    /// The subscriber of candidate batches.
    pub fn batch_inbox(&self) -> Result<BatchInbox, IpcError> {
        let channel = self.open_batch()?;
        let qos = Topic::Candidates.qos();
        let subscriber = channel
            .pubsub
            .subscriber_builder()
            .name(&self.port_name())
            .buffer_size(qos.subscriber_buffer)
            .history_request(qos.history)
            .create()
            .map_err(|e| subscriber_error(&channel.name, e))?;
        let listener = self.listener(&channel.name, &channel.event)?;
        Ok(BatchInbox::new(subscriber, listener, channel))
    }

    fn port_name(&self) -> PortName {
        PortName::new(&self.name).unwrap_or_else(|_| PortName::new_empty())
    }

    fn open_fixed<T: Payload>(&self) -> Result<Channel<T, ()>, IpcError> {
        let topic = T::TOPIC;
        let name = self.namespace.service_name(topic);
        let service_name = service_name(&name)?;
        let builder = with_qos(
            self.node.service_builder(&service_name).publish_subscribe::<T>(),
            &topic.qos(),
        );
        let expected = || describe::<T>(TypeVariant::FixedSize, None);
        let pubsub = match &self.access {
            Access::OpenOrCreate => builder
                .open_or_create()
                .map_err(|e| pubsub_error(&name, e, expected()))?,
            Access::Open => builder.open().map_err(|e| open_error(&name, e, expected()))?,
            Access::Run(run) => builder
                .open_with_attributes(&run.verifier()?)
                .map_err(|e| open_error(&name, e, expected()))?,
        };
        let event = self.open_event(topic, &name, &service_name)?;
        Ok(Channel { name, pubsub, event })
    }

    fn open_batch(&self) -> Result<Channel<CandidateSlice, CandidateBatchHeader>, IpcError> {
        let topic = Topic::Candidates;
        let name = self.namespace.service_name(topic);
        let service_name = service_name(&name)?;
        let builder = with_qos(
            self.node
                .service_builder(&service_name)
                .publish_subscribe::<CandidateSlice>()
                .user_header::<CandidateBatchHeader>(),
            &topic.qos(),
        );
        let expected =
            || describe::<Candidate>(TypeVariant::Dynamic, Some(type_detail::<CandidateBatchHeader>()));
        let pubsub = match &self.access {
            Access::OpenOrCreate => builder
                .open_or_create()
                .map_err(|e| pubsub_error(&name, e, expected()))?,
            Access::Open => builder.open().map_err(|e| open_error(&name, e, expected()))?,
            Access::Run(run) => builder
                .open_with_attributes(&run.verifier()?)
                .map_err(|e| open_error(&name, e, expected()))?,
        };
        let event = self.open_event(topic, &name, &service_name)?;
        Ok(Channel { name, pubsub, event })
    }

    fn open_event(
        &self,
        topic: Topic,
        name: &str,
        service_name: &ServiceName,
    ) -> Result<event::PortFactory<Ipc>, IpcError> {
        let builder = event_builder(&self.node, service_name, topic);
        match &self.access {
            Access::OpenOrCreate => builder.open_or_create().map_err(|e| event_error(name, e)),
            Access::Open => builder.open().map_err(|e| event_open_error(name, e)),
            Access::Run(run) => builder
                .open_with_attributes(&run.verifier()?)
                .map_err(|e| event_open_error(name, e)),
        }
    }

    fn notifier(
        &self,
        name: &str,
        event: &event::PortFactory<Ipc>,
    ) -> Result<iceoryx2::port::notifier::Notifier<Ipc>, IpcError> {
        event
            .notifier_builder()
            .name(&self.port_name())
            .create()
            .map_err(|e| match e {
                NotifierCreateError::ExceedsMaxSupportedNotifiers => IpcError::PortsExhausted {
                    service: name.to_owned(),
                    port: "notifier",
                    detail: format!("{e:?}"),
                },
                e => IpcError::Port {
                    service: name.to_owned(),
                    port: "notifier",
                    detail: format!("{e:?}"),
                },
            })
    }

    fn listener(
        &self,
        name: &str,
        event: &event::PortFactory<Ipc>,
    ) -> Result<iceoryx2::port::listener::Listener<Ipc>, IpcError> {
        event
            .listener_builder()
            .name(&self.port_name())
            .create()
            .map_err(|e| match e {
                ListenerCreateError::ExceedsMaxSupportedListeners => IpcError::PortsExhausted {
                    service: name.to_owned(),
                    port: "listener",
                    detail: format!("{e:?}"),
                },
                e => IpcError::Port {
                    service: name.to_owned(),
                    port: "listener",
                    detail: format!("{e:?}"),
                },
            })
    }
}

/// The event service of `topic` with its QoS.
fn event_builder(node: &Node<Ipc>, service_name: &ServiceName, topic: Topic) -> EventBuilder<Ipc> {
    let qos = topic.qos();
    node.service_builder(service_name)
        .event()
        .max_notifiers(qos.max_publishers)
        .max_listeners(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .event_id_max_value(EVENT_ID_MAX)
        .disable_deadline()
        .disable_notifier_created_event()
        .disable_notifier_dropped_event()
        .disable_notifier_dead_event()
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| IpcError::Service {
        service: name.to_owned(),
        pattern: "publish-subscribe",
        detail: format!("invalid service name: {e:?}"),
    })
}

fn with_qos<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
    builder: PubSubBuilder<P, H, Ipc>,
    qos: &Qos,
) -> PubSubBuilder<P, H, Ipc> {
    builder
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .subscriber_max_buffer_size(qos.subscriber_max_buffer)
        .history_size(qos.history)
        .subscriber_max_borrowed_samples(qos.subscriber_max_borrowed)
        .enable_safe_overflow(qos.safe_overflow)
}

fn type_detail<T: ZeroCopySend>() -> (&'static str, usize, usize) {
    // SAFETY: reading the name is harmless; the `unsafe` of `type_name` is about implementing it.
    let name = unsafe { <T as ZeroCopySend>::type_name() };
    (name, size_of::<T>(), align_of::<T>())
}

fn describe<T: ZeroCopySend>(
    variant: TypeVariant,
    user_header: Option<(&'static str, usize, usize)>,
) -> String {
    let (name, size, align) = type_detail::<T>();
    let mut out = match variant {
        TypeVariant::FixedSize => format!("{name}, {size} B, align {align}"),
        TypeVariant::Dynamic => format!("slice of {name}, {size} B, align {align}"),
    };
    if let Some((name, size, align)) = user_header {
        out.push_str(&format!(", user header {name}, {size} B, align {align}"));
    }
    out
}

fn describe_detail(detail: &TypeDetail) -> String {
    let slice = match detail.variant() {
        TypeVariant::FixedSize => "",
        TypeVariant::Dynamic => "slice of ",
    };
    format!(
        "{slice}{}, {} B, align {}",
        detail.type_name(),
        detail.size(),
        detail.alignment()
    )
}

/// What the existing service `name` carries, for the layout error.
fn existing_layout(name: &str) -> String {
    let Ok(service_name) = ServiceName::new(name) else {
        return "unknown".into();
    };
    match Ipc::details(
        &service_name,
        Config::global_config(),
        MessagingPattern::PublishSubscribe,
    ) {
        Ok(Some(details)) => {
            let types = details.static_details.publish_subscribe().message_type_details();
            let mut out = describe_detail(&types.payload);
            if types.user_header.size() > 0 {
                out.push_str(&format!(", user header {}", describe_detail(&types.user_header)));
            }
            out
        }
        _ => "unknown".into(),
    }
}

fn pubsub_error(name: &str, e: PublishSubscribeOpenOrCreateError, expected: String) -> IpcError {
    match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(open) => {
            open_error(name, open, expected)
        }
        e => IpcError::Service {
            service: name.to_owned(),
            pattern: "publish-subscribe",
            detail: format!("{e:?}"),
        },
    }
}

/// The owner named by the attributes of the existing service `name` (for the foreign-service error).
fn existing_owner(name: &str, pattern: MessagingPattern) -> String {
    let Ok(service_name) = ServiceName::new(name) else {
        return "unknown".into();
    };
    match Ipc::details(&service_name, Config::global_config(), pattern) {
        Ok(Some(details)) => owner_of(details.static_details.attributes()),
        _ => "unknown".into(),
    }
}

fn open_error(name: &str, e: PublishSubscribeOpenError, expected: String) -> IpcError {
    use PublishSubscribeOpenError as Open;
    let service = name.to_owned();
    let detail = format!("{e:?}");
    match e {
        Open::IncompatibleTypes => IpcError::PayloadLayout {
            service,
            found: existing_layout(name),
            expected,
        },
        Open::IncompatibleAttributes => IpcError::ForeignService {
            owner: existing_owner(name, MessagingPattern::PublishSubscribe),
            service,
        },
        Open::DoesNotExist => IpcError::NotCreated { service },
        Open::DoesNotSupportRequestedMinBufferSize
        | Open::DoesNotSupportRequestedMinHistorySize
        | Open::DoesNotSupportRequestedMinSubscriberBorrowedSamples
        | Open::DoesNotSupportRequestedAmountOfPublishers
        | Open::DoesNotSupportRequestedAmountOfSubscribers
        | Open::DoesNotSupportRequestedAmountOfNodes
        | Open::IncompatibleOverflowBehavior => IpcError::Qos { service, detail },
        Open::VersionMismatch => IpcError::Iceoryx2Version { service },
        Open::ExceedsMaxNumberOfNodes => IpcError::PortsExhausted {
            service,
            port: "node",
            detail,
        },
        _ => IpcError::Service {
            service,
            pattern: "publish-subscribe",
            detail,
        },
    }
}

fn create_error(name: &str, e: PublishSubscribeCreateError) -> IpcError {
    match e {
        PublishSubscribeCreateError::AlreadyExists
        | PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance => IpcError::NamespaceInUse {
            owner: existing_owner(name, MessagingPattern::PublishSubscribe),
            service: name.to_owned(),
        },
        e => IpcError::Service {
            service: name.to_owned(),
            pattern: "publish-subscribe",
            detail: format!("cannot create it: {e:?}"),
        },
    }
}

fn event_create_error(name: &str, e: EventCreateError) -> IpcError {
    match e {
        EventCreateError::AlreadyExists | EventCreateError::IsBeingCreatedByAnotherInstance => {
            IpcError::NamespaceInUse {
                owner: existing_owner(name, MessagingPattern::Event),
                service: name.to_owned(),
            }
        }
        e => IpcError::Service {
            service: name.to_owned(),
            pattern: "event",
            detail: format!("cannot create it: {e:?}"),
        },
    }
}

fn event_open_error(name: &str, e: EventOpenError) -> IpcError {
    match e {
        EventOpenError::IncompatibleAttributes => IpcError::ForeignService {
            owner: existing_owner(name, MessagingPattern::Event),
            service: name.to_owned(),
        },
        EventOpenError::DoesNotExist => IpcError::NotCreated {
            service: name.to_owned(),
        },
        e => event_error(name, EventOpenOrCreateError::EventOpenError(e)),
    }
}

fn event_error(name: &str, e: EventOpenOrCreateError) -> IpcError {
    use EventOpenError as Open;
    let service = name.to_owned();
    let detail = format!("{e:?}");
    match e {
        EventOpenOrCreateError::EventOpenError(open) => match open {
            Open::IncompatibleDeadline
            | Open::IncompatibleNotifierCreatedEvent
            | Open::IncompatibleNotifierDroppedEvent
            | Open::IncompatibleNotifierDeadEvent
            | Open::DoesNotSupportRequestedAmountOfNotifiers
            | Open::DoesNotSupportRequestedAmountOfListeners
            | Open::DoesNotSupportRequestedMaxEventId
            | Open::DoesNotSupportRequestedAmountOfNodes
            | Open::IncompatibleAttributes => IpcError::Qos { service, detail },
            Open::VersionMismatch => IpcError::Iceoryx2Version { service },
            Open::ExceedsMaxNumberOfNodes => IpcError::PortsExhausted {
                service,
                port: "node",
                detail,
            },
            _ => IpcError::Service {
                service,
                pattern: "event",
                detail,
            },
        },
        _ => IpcError::Service {
            service,
            pattern: "event",
            detail,
        },
    }
}

fn publisher_error(name: &str, e: PublisherCreateError) -> IpcError {
    match e {
        PublisherCreateError::ExceedsMaxSupportedPublishers => IpcError::PortsExhausted {
            service: name.to_owned(),
            port: "publisher",
            detail: format!("{e:?}"),
        },
        e => IpcError::Port {
            service: name.to_owned(),
            port: "publisher",
            detail: format!("{e:?}"),
        },
    }
}

fn subscriber_error(name: &str, e: SubscriberCreateError) -> IpcError {
    match e {
        SubscriberCreateError::ExceedsMaxSupportedSubscribers => IpcError::PortsExhausted {
            service: name.to_owned(),
            port: "subscriber",
            detail: format!("{e:?}"),
        },
        e => IpcError::Port {
            service: name.to_owned(),
            port: "subscriber",
            detail: format!("{e:?}"),
        },
    }
}

/// Removes the stale resources of every dead node (a process that crashed or was killed while it had a
/// node). [`Endpoint::open`] does this before creating its node; iceoryx2 does it too on node creation, but
/// without telling how many it found.
pub fn cleanup_dead_nodes() -> Result<CleanupReport, IpcError> {
    let mut report = CleanupReport::default();
    Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => report.removed += 1,
                // Another process (or thread) got there first.
                Err(
                    NodeCleanupFailure::ResourcesAlreadyCleanedUp
                    | NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode,
                ) => {}
                Err(_) => report.failed += 1,
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::List {
        what: "nodes",
        detail: format!("{e:?}"),
    })?;
    Ok(report)
}

/// One iceoryx2 service of a namespace, as [`list_services`] finds it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceEntry {
    /// Full name, e.g. `saarti/optimizer/plan`.
    pub name: String,
    /// `publish_subscribe`, `event` or another iceoryx2 pattern.
    pub pattern: &'static str,
    /// The service's hash: its static configuration is `<root>/services/<prefix><hash>.service`.
    pub hash: String,
}

/// Every iceoryx2 service (of any pattern) under `namespace`, e.g. to verify that nothing of a run
/// remains after all its processes ended (a service disappears when its last port and node are gone).
pub fn list_services(namespace: &Namespace) -> Result<Vec<ServiceEntry>, IpcError> {
    let mut found = Vec::new();
    Ipc::list(Config::global_config(), |details| {
        let config = &details.static_details;
        let name = config.name().as_str();
        if namespace.contains(name) {
            let pattern = match config.messaging_pattern() {
                iceoryx2::service::static_config::messaging_pattern::MessagingPattern::PublishSubscribe(
                    _,
                ) => "publish_subscribe",
                iceoryx2::service::static_config::messaging_pattern::MessagingPattern::Event(_) => "event",
                _ => "other",
            };
            found.push(ServiceEntry {
                name: name.to_owned(),
                pattern,
                hash: config.service_hash().as_str().to_owned(),
            });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::List {
        what: "services",
        detail: format!("{e:?}"),
    })?;
    found.sort_by(|a, b| (&a.name, a.pattern).cmp(&(&b.name, b.pattern)));
    Ok(found)
}

/// Where iceoryx2 (with its default configuration, which saarti uses) keeps its files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Locations {
    /// Root of the file-based resources, `/tmp/iceoryx2/`: `services/<prefix><hash>.service` (static
    /// service configurations), `nodes/` (one directory and monitor lock per node) and the unix datagram
    /// sockets of the listeners (`<prefix><id>.event`).
    pub root: PathBuf,
    /// POSIX shared memory (Linux: `/dev/shm`): data segments (`<prefix>…_<publisher id>.data`), dynamic
    /// service configurations (`.dynamic`), connections (`.connection`) and event state (`.event_mgmt`).
    pub shm: PathBuf,
    /// File name prefix of every iceoryx2 file, `iox2_`.
    pub prefix: String,
}

impl Locations {
    /// The static configuration file of a service (see [`ServiceEntry::hash`]).
    pub fn service_file(&self, hash: &str) -> PathBuf {
        self.root
            .join("services")
            .join(format!("{}{hash}.service", self.prefix))
    }
}

/// The locations of the configuration this process uses.
pub fn locations() -> Locations {
    let global = &Config::global_config().global;
    Locations {
        root: PathBuf::from(global.root_path().to_string()),
        shm: PathBuf::from("/dev/shm"),
        prefix: global.prefix.to_string(),
    }
}
