//! The `travd` binary: parses the command line and hands it to the library.

fn main() -> std::process::ExitCode {
    let cli = travd::cli::Cli::parse_from_args(std::env::args_os()).unwrap_or_else(|e| e.exit());
    // glibc's malloc is tuned before any thread starts (span export and
    // the runtime start theirs), and only here: a library must not retune
    // the allocator of the process that uses it.
    if cli.runs_the_service() {
        travd::memory::tune_allocator();
    } else {
        travd::memory::tune_allocator_for_batch();
    }
    match travd::cli::run(cli) {
        Ok(out) => {
            print!("{out}");
            if !out.ends_with('\n') {
                println!();
            }
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
