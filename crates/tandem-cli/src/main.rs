//! `tandem`: render scenes, inspect them, and trace ray files.

mod bench;
mod cpu_time;
mod info;
mod mode;
mod render;
mod trace;

use clap::{Parser, Subcommand};

/// Tandem: a physically based renderer where CPU threads shade and a tracer intersects.
#[derive(Parser, Debug)]
#[command(name = "tandem", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a scene file (.toml) or a bare model (.obj) to EXR and a PNG preview.
    Render(render::RenderArgs),
    /// Print what a scene loads as, and its render plan.
    Info(info::InfoArgs),
    /// Render one scene in several modes (cpu, hybrid) with the same seed and compare speed.
    Bench(bench::BenchArgs),
    /// Trace a binary ray file against a mesh (CPU or GPU tracer); report rays per second.
    Trace(trace::TraceArgs),
    /// Write a benchmark ray file (coherent camera rays or incoherent random rays) for a mesh.
    Rays(trace::RaysArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) => render::run(a),
        Command::Info(a) => info::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Trace(a) => trace::run_trace(&a),
        Command::Rays(a) => trace::run_rays(&a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
