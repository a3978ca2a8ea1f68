//! The shared-memory transport of the pipeline (DESIGN section 9), on iceoryx2 0.10: the only crate of
//! the workspace that opens an iceoryx2 service. The payloads, their topics and QoS are the `msg` crate's;
//! the stages know nothing of this crate (the `runtime` crate drives them over it).
//!
//! - Services: `<namespace>/<topic>` for the [`msg::Topic`]s, each a publish-subscribe service paired with
//!   an event service of the same name (iceoryx2 keys services by name *and* messaging pattern).
//! - QoS: explicit and bounded per topic ([`msg::Topic::qos`]), safe overflow everywhere (a slow or dead
//!   reader never blocks a writer); [`publisher_memory`] gives the bytes each publisher preallocates.
//! - Ports: [`Outbox`] / [`Inbox`] for the fixed-size messages, [`BatchOutbox`] / [`BatchInbox`] for the
//!   candidate slices. Writers fill loaned samples in place, readers read them in place; `send` stamps
//!   `publish_time_ns` ([`monotonic_ns`]) and the layout version and wakes the readers; readers get the hop
//!   latency and refuse another layout version.
//! - Waiting: [`Waiter`] / [`Attached::wait`], event-driven by default, busy-polling with
//!   [`WaitMode::Spin`]; SIGINT/SIGTERM make it return [`Wake::Shutdown`].
//! - Hygiene: [`Endpoint::open`] removes what crashed processes left ([`CleanupReport`]);
//!   [`list_services`] shows what of a namespace still exists; [`locations`] says where the files are.
//!
//! Ports use [`Ipc`] (`iceoryx2::service::ipc::Service`) and are not `Send`: open them on the thread that
//! uses them. The slices they hand out are plain data and may be shared with worker threads (rayon).
//!
//! # A stage loop
//!
//! The sampler: wait for the plant state and the scene, send the tick's candidates in batches.
//!
//! ```no_run
//! use core::time::Duration;
//! use msg::{CandidateBatchHeader, MsgHeader, PlantStateMsg, SceneMsg};
//! use transport::{BatchConfig, Endpoint, IpcError, Namespace, Received, WaitMode, Wake};
//!
//! fn main() -> Result<(), IpcError> {
//!     let namespace = Namespace::new("saarti")?;
//!     let (stage, cleanup) = Endpoint::open(&namespace, "sampler", WaitMode::Event)?;
//!     if cleanup.removed > 0 {
//!         eprintln!("removed the resources of {} dead nodes", cleanup.removed);
//!     }
//!     let states = stage.inbox::<PlantStateMsg>()?;
//!     let scenes = stage.inbox::<SceneMsg>()?;
//!     let candidates = stage.batch_outbox(BatchConfig::split(1009, 4))?; // 4 batches of <= 253
//!     let waiter = stage.waiter()?;
//!     let inputs = waiter.attach(&[&states, &scenes])?;
//!
//!     let mut scene: Option<Received<SceneMsg>> = None; // held in place until the next one arrives
//!     loop {
//!         match inputs.wait(Duration::from_secs(1))? {
//!             Wake::Shutdown => break,
//!             Wake::Timeout => continue,
//!             Wake::Ready => {}
//!         }
//!         if let Some(newer) = scenes.receive_latest()? {
//!             scene = Some(newer);
//!         }
//!         let (Some(scene), Some(state)) = (&scene, states.try_receive()?) else {
//!             continue;
//!         };
//!         let hop_ns = state.hop_ns(); // record in the stage's histogram
//!         let _ = (hop_ns, &scene.scene);
//!
//!         let total: usize = 1009;
//!         let per_batch = candidates.config().max_slice_len;
//!         let batch_count = total.div_ceil(per_batch);
//!         for batch in 0..batch_count {
//!             let first = batch * per_batch;
//!             let mut loan = candidates.loan(per_batch.min(total - first))?;
//!             for (i, candidate) in loan.iter_mut().enumerate() {
//!                 candidate.index = (first + i) as u32; // ... the sampler writes the trajectory here
//!             }
//!             *loan.header_mut() = CandidateBatchHeader {
//!                 header: MsgHeader::new(state.header.tick),
//!                 batch: batch as u32,
//!                 batch_count: batch_count as u32,
//!                 first_index: first as u32,
//!                 total_candidates: total as u32,
//!             };
//!             loan.send()?;
//!         }
//!         if state.header.run_over() {
//!             break;
//!         }
//!     }
//!     Ok(())
//! }
//! ```
//!
//! # iceoryx2 0.10 behaviours this module plans for
//!
//! - A service is keyed by name and messaging pattern, so a topic's publish-subscribe and event services
//!   share one name.
//! - A type is matched by its `type_name`, size and alignment only; [`Topic`]'s types carry the layout
//!   version in the name, and readers check [`msg::MsgHeader::layout_version`] as well.
//! - Each publisher preallocates its whole data segment ([`publisher_memory`]).
//! - History reaches a late subscriber only when the publisher next sends or calls
//!   [`Outbox::update_connections`]; a subscriber connects to a new publisher only on its next receive,
//!   and misses what a publisher sent if it is gone by then.
//! - iceoryx2's record of SIGINT/SIGTERM is consumed by whoever checks it first; the wait loop relies on its
//!   own flag ([`shutdown_requested`]).
//!
//! # Files
//!
//! With iceoryx2's default configuration (no config file; iceoryx2 warns once that none was loaded):
//! `/tmp/iceoryx2/` holds static service configurations (`services/iox2_<hash>.service`), node directories
//! and monitor locks (`nodes/`) and the listeners' unix datagram sockets (`iox2_<id>.event`); `/dev/shm`
//! holds the shared memory (`iox2_*.data` data segments, `.dynamic` service state, `.connection`,
//! `.event_mgmt`). A service's files disappear when its last port and node are dropped; a crashed
//! process's files are removed by the next [`Endpoint::open`] (or any iceoryx2 node creation).

mod batch;
mod clock;
mod endpoint;
mod error;
mod impostor;
mod names;
mod neighbour;
mod port;
mod qos;
mod run;
mod service;
mod signal;
mod wait;

pub use batch::{BatchConfig, BatchInbox, BatchLoan, BatchLoanUninit, BatchOutbox, ReceivedBatch};
pub use clock::monotonic_ns;
pub use endpoint::{
    CleanupReport, Endpoint, Locations, RunServices, ServiceEntry, cleanup_dead_nodes, list_services,
    locations,
};
pub use error::{IpcError, REBUILD_ADVICE};
#[doc(hidden)]
pub use impostor::LayoutImpostor;
pub use names::{MAX_NAMESPACE_LEN, MAX_STAGE_NAME_LEN, Namespace};
pub use neighbour::{FLOOD_SERVICE, FloodMsg, FloodReport, flood};
pub use port::{Inbox, Loan, Outbox, Received};
pub use qos::{
    EVENT_ID_MAX, PublisherMemory, memory_table, pipeline_memory, publisher_memory, qos_table_markdown,
};
pub use run::{
    LAYOUT_DOC_KEY, LAYOUT_VERSION_KEY, PAYLOAD_ALIGN_KEY, PAYLOAD_KEY, PAYLOAD_SIZE_KEY, RUN_ID_KEY,
    RunIdentity, UNITS_KEY, USER_HEADER_KEY, service_attributes_markdown,
};
pub use service::Ipc;
pub use signal::{install_termination_handler, request_shutdown, shutdown_requested, shutdown_signal};
pub use wait::{Attached, SHUTDOWN_POLL, WaitMode, Waitable, Waiter, Wake};
