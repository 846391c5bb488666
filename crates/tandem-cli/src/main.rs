//! `tandem`: render scenes (whole or in shards, merged exactly), inspect them, compare modes, trace ray files, and generate scenes.
//!
//! Exit status: 0 on success, 1 on an error (printed once, on one `error:` line), 2 for a
//! command line that does not parse (clap's usage error), 130 when Ctrl-C stopped a render (the
//! image of the samples finished is written first).

mod bench;
mod compare;
mod converge;
mod cpu_time;
mod generate;
mod info;
mod merge;
mod mode;
mod output;
mod plot;
mod render;
mod shard;
mod sky;
mod trace;

use std::process::ExitCode;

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
    /// Render a scene file (.toml) or a bare model (.obj) to EXR (with a PNG preview) or PNG.
    Render(render::RenderArgs),
    /// Add the shard files of one render (`render --shard K/N`) into its image, exactly; or
    /// show which shards in a folder are done, running or missing (`--status DIR`).
    Merge(merge::MergeArgs),
    /// Print what a scene loads as, and its render plan.
    Info(info::InfoArgs),
    /// Render one scene by several techniques in several modes (cpu, hybrid) with the same seed
    /// and compare speed.
    Bench(bench::BenchArgs),
    /// Trace a binary ray file against a mesh (CPU or GPU tracer); report rays per second.
    Trace(trace::TraceArgs),
    /// Write a benchmark ray file (coherent camera rays or incoherent random rays) for a mesh.
    Rays(trace::RaysArgs),
    /// Measure images against a reference: relative MSE, MSE, mean ratio.
    Compare(compare::CompareArgs),
    /// Measure error against time and samples while rendering progressively, for each
    /// technique, mode and setting given; write a CSV and an SVG plot.
    Converge(converge::ConvergeArgs),
    /// Bake the Preetham sun and sky to a latitude–longitude EXR, or print the sky's colour in
    /// given directions (`--query`).
    Sky(sky::SkyArgs),
    /// Write a generated scene (city, courtyard, spheres) as OBJ + MTL + scene file, or the
    /// spheres scene's sky map as an EXR.
    Generate(generate::GenerateArgs),
}

/// The exit status of a render that Ctrl-C stopped (128 + SIGINT, the shell's convention).
pub const EXIT_INTERRUPTED: u8 = 130;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) => render::run(a).map(|r| match r {
            render::Finished::Complete => ExitCode::SUCCESS,
            render::Finished::Interrupted => ExitCode::from(EXIT_INTERRUPTED),
        }),
        Command::Merge(a) => merge::run(a).map(|()| ExitCode::SUCCESS),
        Command::Info(a) => info::run(a).map(|()| ExitCode::SUCCESS),
        Command::Bench(a) => bench::run(a).map(|()| ExitCode::SUCCESS),
        Command::Trace(a) => trace::run_trace(&a).map(|()| ExitCode::SUCCESS),
        Command::Rays(a) => trace::run_rays(&a).map(|()| ExitCode::SUCCESS),
        Command::Compare(a) => compare::run(a).map(|()| ExitCode::SUCCESS),
        Command::Converge(a) => converge::run(a).map(|()| ExitCode::SUCCESS),
        Command::Sky(a) => sky::run(a).map(|()| ExitCode::SUCCESS),
        Command::Generate(a) => generate::run(&a).map(|()| ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, `outer: cause: cause`, leaving out a cause whose text
/// the message already holds (the library's errors name their OS error in their own message and
/// also give it as their source).
fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if text.contains(&c) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&c);
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_already_in_the_message_is_not_repeated() {
        let io = std::io::Error::from(std::io::ErrorKind::NotFound);
        let lib = tandem::scene::SceneError::Io {
            path: "/x.toml".into(),
            what: "scene file".into(),
            source: io,
        };
        let e = anyhow::Error::new(lib).context("loading");
        let t = error_text(&e);
        assert_eq!(t.matches("not found").count(), 1, "{t}");
        assert!(t.starts_with("loading: /x.toml"), "{t}");
    }
}
