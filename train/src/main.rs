#![forbid(unsafe_code)]

use std::process::ExitCode;

fn main() -> ExitCode {
    ddrmpc_train::cli::main()
}
