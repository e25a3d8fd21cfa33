fn main() -> std::process::ExitCode {
    eprintln!("ddrmpc-online: controller binary not built yet");
    std::process::ExitCode::from(2)
}
