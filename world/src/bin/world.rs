//! The world process: see `memas_world::process`.
fn main() -> std::process::ExitCode {
    memas_world::process::main()
}
