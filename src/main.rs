//! The `imp` command; everything lives in the library's `cli` module.

fn main() -> std::process::ExitCode {
    imp::cli::main()
}
