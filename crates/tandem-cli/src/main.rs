//! The `tandem` command. Temporary wiring of the `trace` and `rays` subcommands; the lead's CLI
//! replaces this and embeds `trace::TraceArgs` and `trace::RaysArgs`.

mod trace;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "tandem", about = "Tandem renderer")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Trace a ray file against an OBJ mesh and report build time and rays per second.
    Trace(trace::TraceArgs),
    /// Write a benchmark ray file (coherent camera rays or incoherent random rays) for a mesh.
    Rays(trace::RaysArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Trace(a) => trace::run_trace(&a),
        Command::Rays(a) => trace::run_rays(&a),
    }
}
