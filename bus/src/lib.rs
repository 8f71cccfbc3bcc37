//! The MeMAS-P protocol crate (DESIGN.md "Layout"): plain message types, the one codec
//! module, the `Transport` trait with its iceoryx2 and in-memory transports, and the service
//! names with their QoS. It depends on no other crate of the workspace, and it is the only
//! crate that knows iceoryx2.

pub mod admit;
pub mod auth;
pub mod awake;
pub mod codec;
pub mod files;
pub mod ipc;
pub mod ipc_bare;
mod ipc_config;
pub mod memory;
pub mod messages;
pub mod process;
pub mod record;
pub mod refusals;
pub mod seed;
pub mod terminal;
pub mod topic;
pub mod transport;

pub use codec::{
    decode, decode_header, encode, seal, unseal, unseal_each, CodecError, FileError, Header,
};
pub use messages::Kind;
pub use topic::Topic;
pub use transport::{BusError, LoopTiming, Node, Outbox, RunEnd, Transport};
