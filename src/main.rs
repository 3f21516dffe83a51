//! The `scanmap` command: parses arguments, calls the library, prints, and maps errors to exit
//! codes.

use scanmap::cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    // Stop quietly when the reader of standard output goes away (`scanmap info log | head`),
    // as command-line tools do, rather than fail to print.
    // SAFETY: restores the default action of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let args = <cli::Cli as clap::Parser>::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err}");
            for cause in err.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::from(1)
        }
    }
}
