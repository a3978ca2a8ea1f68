//! The iceoryx2 service type of the pipeline and the pair of services behind one topic's ports.

use core::fmt::Debug;

use iceoryx2::prelude::{IceoryxSend, ZeroCopySend};
use iceoryx2::service::port_factory::{event, publish_subscribe};

/// The iceoryx2 service type of the pipeline: inter-process, ports not `Send` (keep each port on the
/// thread that created it).
pub type Ipc = iceoryx2::service::ipc::Service;

/// The publish-subscribe and the event service of one topic, kept open by the ports that use them.
pub(crate) struct Channel<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static> {
    pub(crate) name: String,
    pub(crate) pubsub: publish_subscribe::PortFactory<Ipc, P, H>,
    pub(crate) event: event::PortFactory<Ipc>,
}
