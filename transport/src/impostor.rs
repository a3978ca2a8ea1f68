//! A stand-in for a saarti process built from another source, for tests of what a real stage does when it
//! meets such a process: it holds `<namespace>/plant/state` with this build's payload type name but another
//! layout, as a build with a changed `PlantStateMsg` would. A stage that opens the service must refuse it
//! with [`crate::IpcError::PayloadLayout`] rather than read memory of another shape.

use iceoryx2::prelude::{NodeBuilder, ServiceName, ZeroCopySend};

use crate::error::IpcError;
use crate::names::Namespace;
use crate::service::Ipc;
use msg::Topic;

/// Same type name as this build's `PlantStateMsg`, another size.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("saarti::PlantStateMsg::v2")]
struct OtherPlantState {
    tick: u64,
    state: [f64; 6],
}

/// Holds the incompatible service (with one publisher) while it lives.
pub struct LayoutImpostor {
    _publisher: iceoryx2::port::publisher::Publisher<Ipc, OtherPlantState, ()>,
    _service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, OtherPlantState, ()>,
    _node: iceoryx2::node::Node<Ipc>,
}

impl LayoutImpostor {
    /// Create `<namespace>/plant/state` with the other layout.
    pub fn create(namespace: &Namespace) -> Result<Self, IpcError> {
        let failed = |detail: String| IpcError::Node {
            node: "layout-impostor".to_owned(),
            detail,
        };
        let node = NodeBuilder::new()
            .create::<Ipc>()
            .map_err(|e| failed(format!("{e:?}")))?;
        let name = namespace.service_name(Topic::PlantState);
        let service_name: ServiceName = name.as_str().try_into().map_err(|e| failed(format!("{e:?}")))?;
        let service = node
            .service_builder(&service_name)
            .publish_subscribe::<OtherPlantState>()
            .create()
            .map_err(|e| failed(format!("{e:?}")))?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| failed(format!("{e:?}")))?;
        Ok(Self {
            _publisher: publisher,
            _service: service,
            _node: node,
        })
    }
}
