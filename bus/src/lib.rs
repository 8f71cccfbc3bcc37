//! The MeMAS-P protocol crate (DESIGN.md "Layout"): plain message types, the one codec module,
//! and — in the runtime issue — the `Transport` trait with its iceoryx2 and in-memory
//! transports. It depends on no other crate of the workspace.

pub mod codec;
