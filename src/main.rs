//! The `satdata` command line. All work happens in the library; this is argument parsing and printing.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
