//! `memas bench`.
use crate::Failure;

pub fn run(what: &str, _json: bool, _scale: f64) -> Result<(), Failure> {
    Err(Failure::Config(format!("bench: unknown benchmark '{what}'")))
}
