//! The port types of an endpoint and their creation, naming the service when it fails.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use super::error::{IpcError, port_error};

/// A publisher of `T` on a local iceoryx2 service.
pub(super) type Pub<T> = Publisher<ipc::Service, T, ()>;
/// A subscriber of `T` on a local iceoryx2 service.
pub(super) type Sub<T> = Subscriber<ipc::Service, T, ()>;

/// A publisher on `factory`'s service, named `service` in the error.
pub(super) fn publisher_of<T>(
    factory: &PortFactory<ipc::Service, T, ()>,
    service: String,
) -> Result<Pub<T>, IpcError>
where
    T: core::fmt::Debug + ZeroCopySend + 'static,
{
    factory
        .publisher_builder()
        .create()
        .map_err(|e| port_error(service, e))
}

/// A subscriber on `factory`'s service, named `service` in the error.
pub(super) fn subscriber_of<T>(
    factory: &PortFactory<ipc::Service, T, ()>,
    service: String,
) -> Result<Sub<T>, IpcError>
where
    T: core::fmt::Debug + ZeroCopySend + 'static,
{
    factory
        .subscriber_builder()
        .create()
        .map_err(|e| port_error(service, e))
}
