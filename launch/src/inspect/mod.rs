//! A run seen from outside, live or finished: `memas ps` and `memas top` (each process, from
//! its status service, iceoryx2's node list and /proc), `memas echo` and `memas hz` (a live
//! service decoded, without the run key), `memas graph` (the live run's processes and
//! services, who publishes and subscribes where, at what rate), `memas runs`, `memas logs` and `memas stop`,
//! `memas replay` (a recorded run checked message by message) and `memas render` (a mission as
//! a picture).
//!
//! May use: [`crate::run`], [`crate::report`], the scenario, [`crate::files`],
//! [`crate::signals`]. Nothing in the run uses an inspector.

pub mod graph;
pub mod ps;
pub mod render;
pub mod replay;
pub mod runs;
pub mod tap;
pub mod top;
