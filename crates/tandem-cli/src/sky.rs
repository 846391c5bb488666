//! `tandem sky`: the Preetham sun and sky of given settings, baked to a latitude–longitude EXR
//! or queried direction by direction.
//!
//! `--query FILE` reads lines `elevation_deg azimuth_deg` (azimuth measured from the sun; `#`
//! starts a comment, blank lines are skipped) and prints for each `x y Y R G B`: the sky's CIE
//! chromaticity, its luminance `Y` in cd/m² and linear Rec. 709 RGB, both times `--intensity`
//! (the sky alone, without the sun's disk; at and below the horizon all six are 0). `--out
//! FILE.exr` writes the light, sun included, in the layout of `[environment] type = "map"`
//! (`docs/scene-format.md`): the top row looks up, the image's horizontal centre along `−z`,
//! the sun at `--sun-azimuth` degrees from `−z` towards `+x`.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use tandem::light::preetham::{xyy_to_rgb, PreethamSky};
use tandem::light::{SunSky, SunSkySettings};

/// Arguments of `tandem sky`.
#[derive(Args, Debug)]
pub struct SkyArgs {
    /// Atmospheric turbidity, 1.7 (very clear) to 10 (hazy).
    #[arg(long, default_value_t = 3.0)]
    pub turbidity: f32,
    /// The sun's elevation above the horizon, degrees (or --date, --time and --latitude).
    #[arg(
        long,
        allow_hyphen_values = true,
        required_unless_present = "date",
        conflicts_with = "date"
    )]
    pub sun_elevation: Option<f32>,
    /// The sun's azimuth, degrees from −z towards +x (for --out).
    #[arg(long, allow_hyphen_values = true, conflicts_with = "date")]
    pub sun_azimuth: Option<f32>,
    /// Place the sun by date instead (YYYY-MM-DD), with --time and --latitude.
    #[arg(long, requires_all = ["time", "latitude"])]
    pub date: Option<String>,
    /// Local clock time, HH:MM or HH:MM:SS (with --date).
    #[arg(long, requires = "date")]
    pub time: Option<String>,
    /// Latitude, degrees, north positive (with --date).
    #[arg(long, allow_hyphen_values = true, requires = "date")]
    pub latitude: Option<f64>,
    /// Longitude, degrees, east positive (with --date).
    #[arg(
        long,
        allow_hyphen_values = true,
        requires = "date",
        default_value_t = 0.0
    )]
    pub longitude: f64,
    /// Hours the clock is ahead of UTC (with --date).
    #[arg(
        long,
        allow_hyphen_values = true,
        requires = "date",
        default_value_t = 0.0
    )]
    pub timezone: f64,
    /// Where geographic north lies, degrees about up from −z towards +x (with --date).
    #[arg(
        long,
        allow_hyphen_values = true,
        requires = "date",
        default_value_t = 0.0
    )]
    pub north: f64,
    /// Multiplier on the model's units (cd/m²).
    #[arg(long, default_value_t = 1.0)]
    pub intensity: f32,
    /// Leave the sun's disk out of the baked image.
    #[arg(long)]
    pub no_sun: bool,
    /// The sun disk's angular diameter, degrees.
    #[arg(long, default_value_t = 0.53)]
    pub sun_diameter: f32,
    /// Width of the baked image (its height is half).
    #[arg(long, default_value_t = 1024)]
    pub width: usize,
    /// Write the baked latitude–longitude image here (EXR).
    #[arg(long, conflicts_with = "query")]
    pub out: Option<PathBuf>,
    /// Read `elevation azimuth` lines (degrees, azimuth from the sun) and print `x y Y R G B`.
    #[arg(long)]
    pub query: Option<PathBuf>,
}

/// Runs `tandem sky`.
pub fn run(args: SkyArgs) -> Result<()> {
    let (sun_elevation, sun_azimuth) = match (&args.date, &args.time, args.latitude) {
        (Some(date), Some(time), Some(latitude)) => {
            use tandem::light::solar;
            let date = solar::CivilDate::parse(date).map_err(|e| anyhow::anyhow!("--date {e}"))?;
            let hours = solar::parse_time(time).map_err(|e| anyhow::anyhow!("--time {e}"))?;
            if !(-90.0..=90.0).contains(&latitude) {
                bail!("--latitude {latitude} must be between -90 and 90 degrees");
            }
            if !(-180.0..=180.0).contains(&args.longitude) {
                bail!(
                    "--longitude {} must be between -180 and 180 degrees",
                    args.longitude
                );
            }
            if !(-12.0..=14.0).contains(&args.timezone) {
                bail!(
                    "--timezone {} must be between -12 and 14 hours",
                    args.timezone
                );
            }
            let p = solar::sun_position(date, hours, args.timezone, latitude, args.longitude);
            let azimuth = (args.north + p.azimuth).rem_euclid(360.0);
            eprintln!(
                "the sun at {:.3}° elevation, {:.3}° azimuth from north ({azimuth:.3}° from −z towards +x)",
                p.elevation, p.azimuth
            );
            (p.elevation as f32, azimuth as f32)
        }
        _ => (
            args.sun_elevation.unwrap_or_default(),
            args.sun_azimuth.unwrap_or(0.0),
        ),
    };
    let settings = SunSkySettings {
        turbidity: args.turbidity,
        sun_elevation,
        sun_azimuth,
        intensity: args.intensity,
        sun: !args.no_sun,
        sun_diameter: args.sun_diameter,
        ..SunSkySettings::default()
    };
    let light = SunSky::new(&settings).map_err(|e| anyhow::anyhow!("--{}", e.replace('_', "-")))?;
    match (&args.query, &args.out) {
        (Some(path), _) => query(light.model(), args.intensity as f64, path),
        (None, Some(out)) => {
            if !(2..=65536).contains(&args.width) {
                bail!("--width {} must be 2 to 65536", args.width);
            }
            let h = (args.width / 2).max(1);
            let pixels = light.bake(args.width);
            tandem::film::write_exr(out, args.width as u32, h as u32, &pixels)
                .with_context(|| format!("writing {}", out.display()))?;
            println!(
                "wrote {} ({}×{h}, latitude-longitude, up = +y, sun at elevation {}°, azimuth {}°)",
                out.display(),
                args.width,
                sun_elevation,
                sun_azimuth
            );
            Ok(())
        }
        (None, None) => bail!("give --out FILE.exr (bake the sky) or --query FILE (directions)"),
    }
}

/// Prints `x y Y R G B` for each `elevation azimuth` line of `path`.
fn query(sky: &PreethamSky, intensity: f64, path: &PathBuf) -> Result<()> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading query file {}", path.display()))?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let numbers: Vec<&str> = line.split_whitespace().collect();
        let parse = |s: &str| -> Option<f64> { s.parse::<f64>().ok().filter(|v| v.is_finite()) };
        let (Some(el), Some(az), 2) = (
            numbers.first().and_then(|s| parse(s)),
            numbers.get(1).and_then(|s| parse(s)),
            numbers.len(),
        ) else {
            bail!(
                "{}:{}: expected `elevation_deg azimuth_deg`, found `{line}`",
                path.display(),
                i + 1
            );
        };
        if !(-90.0..=90.0).contains(&el) {
            bail!(
                "{}:{}: elevation {el} must be within -90 to 90 degrees",
                path.display(),
                i + 1
            );
        }
        let (x, y, lum, rgb) = match sky.xyy_at(el.to_radians(), az.to_radians()) {
            Some([x, y, lum]) => (x, y, lum * intensity, xyy_to_rgb([x, y, lum * intensity])),
            None => (0.0, 0.0, 0.0, [0.0; 3]),
        };
        writeln!(
            out,
            "{x:.6} {y:.6} {lum:.4} {:.4} {:.4} {:.4}",
            rgb[0], rgb[1], rgb[2]
        )?;
    }
    Ok(())
}
