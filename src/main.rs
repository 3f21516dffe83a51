//! The `scanmap` command: parses arguments, calls the library, prints, and maps errors to exit
//! codes.

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    bound_allocator();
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

/// glibc's malloc raises its mmap threshold as large blocks are freed, and then keeps those
/// blocks on its heaps: peak memory would creep up with the length of a log. A fixed 1 MiB
/// threshold (which also turns the adjustment off) keeps scans and chunks in their own
/// mappings, returned when freed.
fn bound_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets a tuning parameter, before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20);
    }
}
