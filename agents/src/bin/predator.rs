//! A predator process: see `memas_agents::process`.
fn main() -> std::process::ExitCode {
    memas_agents::process::main("predator")
}
