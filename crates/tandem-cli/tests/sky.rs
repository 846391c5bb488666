//! `tandem sky`: the Preetham sky against the values of the paper's formulas
//! (`../shared/data/preetham/paper-values.txt`) through `--query`, the baked image, and the
//! errors a user meets.

use std::path::{Path, PathBuf};
use std::process::Command;

fn tandem() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tandem"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-sky-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// One block of the reference file: turbidity, sun elevation, and `(elevation, azimuth, x, y,
/// Y)` per direction.
struct Block {
    turbidity: f64,
    sun_elevation: f64,
    rows: Vec<[f64; 5]>,
}

fn parse_reference(path: &Path) -> Vec<Block> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut blocks: Vec<Block> = Vec::new();
    let number = |s: &str, key: &str| -> f64 {
        let i = s.find(key).unwrap_or_else(|| panic!("{key} in `{s}`")) + key.len();
        let rest = s[i..].trim_start();
        let end = rest
            .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
            .unwrap_or(rest.len());
        rest[..end].parse().unwrap()
    };
    for line in text.lines() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        if line.starts_with("T=") {
            blocks.push(Block {
                turbidity: number(line, "T="),
                sun_elevation: number(line, "sunElev="),
                rows: Vec::new(),
            });
        } else if line.trim_start().starts_with("dir(") {
            let b = blocks.last_mut().expect("a block before its directions");
            b.rows.push([
                number(line, "el="),
                number(line, "az="),
                number(line, "x="),
                number(line, "y="),
                number(line, "Y="),
            ]);
        }
    }
    blocks
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data/preetham (absent at build time)"
)]
fn the_sky_matches_the_papers_formulas_at_every_reference_point() {
    let Some(path) = tandem::testdata::shared_data("preetham/paper-values.txt") else {
        return;
    };
    let blocks = parse_reference(&path);
    assert!(blocks.len() >= 9, "{} blocks", blocks.len());
    let dir = scratch("paper");
    let (mut worst_xy, mut worst_lum, mut points) = (0.0f64, 0.0f64, 0);
    for b in &blocks {
        let query = dir.join("query.txt");
        let lines: String = b
            .rows
            .iter()
            .map(|r| format!("{} {}\n", r[0], r[1]))
            .collect();
        std::fs::write(&query, format!("# elevation azimuth\n{lines}")).unwrap();
        let out = tandem()
            .args(["sky", "--turbidity"])
            .arg(b.turbidity.to_string())
            .arg("--sun-elevation")
            .arg(b.sun_elevation.to_string())
            .arg("--query")
            .arg(&query)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8(out.stdout).unwrap();
        let answers: Vec<Vec<f64>> = stdout
            .lines()
            .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(answers.len(), b.rows.len(), "{stdout}");
        for (r, a) in b.rows.iter().zip(&answers) {
            assert_eq!(a.len(), 6, "x y Y R G B: {a:?}");
            let (dx, dy, dl) = (
                (a[0] - r[2]).abs(),
                (a[1] - r[3]).abs(),
                (a[2] / r[4] - 1.0).abs(),
            );
            assert!(
                dx <= 1e-3 && dy <= 1e-3 && dl <= 1e-3,
                "T {} sun {}°, direction ({}, {}): x y Y = {} {} {}, the paper's {} {} {}",
                b.turbidity,
                b.sun_elevation,
                r[0],
                r[1],
                a[0],
                a[1],
                a[2],
                r[2],
                r[3],
                r[4]
            );
            // RGB is the same colour: its luminance is Y.
            let lum = 0.2126 * a[3] + 0.7152 * a[4] + 0.0722 * a[5];
            assert!((lum / a[2] - 1.0).abs() < 2e-3, "{a:?}");
            worst_xy = worst_xy.max(dx.max(dy));
            worst_lum = worst_lum.max(dl);
            points += 1;
        }
    }
    eprintln!("{points} points: worst |Δx|, |Δy| {worst_xy:.2e}, worst |ΔY|/Y {worst_lum:.2e}");
}

#[test]
fn the_baked_sky_is_an_environment_map_and_bad_input_is_one_clear_error() {
    let dir = scratch("bake");
    let out = dir.join("sky.exr");
    let run = tandem()
        .args([
            "sky",
            "--turbidity",
            "4",
            "--sun-elevation",
            "20",
            "--sun-azimuth",
            "92.8125",
            "--width",
            "64",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let map = tandem::texture::Texture::load(&out, tandem::texture::ColorSpace::Linear).unwrap();
    assert_eq!((map.width(), map.height()), (64, 32));
    // The top half holds the sky, the bottom half nothing; the sun (azimuth 92.8125°: the centre
    // of column 48, u = 48.5 / 64) is the brightest texel, in the row of elevation 20°.
    let (mut best, mut at) = (0.0f32, (0, 0));
    for y in 0..32 {
        for x in 0..64 {
            let t = map.texel(x, y);
            assert!(t.is_finite() && t.min_element() >= 0.0);
            if y >= 16 {
                assert_eq!(t, glam::Vec3::ZERO, "below the horizon at ({x}, {y})");
            } else {
                assert!(t.max_element() > 0.0, "no sky at ({x}, {y})");
            }
            if t.y > best {
                (best, at) = (t.y, (x, y));
            }
        }
    }
    assert_eq!(at.0, 48, "sun at column {}", at.0);
    assert_eq!(at.1, 12, "sun at row {}", at.1);

    for (args, says) in [
        (
            vec![
                "--turbidity",
                "12",
                "--sun-elevation",
                "10",
                "--out",
                "x.exr",
            ],
            "--turbidity = 12",
        ),
        (
            vec!["--sun-elevation", "95", "--out", "x.exr"],
            "--sun-elevation = 95",
        ),
        (
            vec![
                "--sun-elevation",
                "10",
                "--sun-diameter",
                "0",
                "--out",
                "x.exr",
            ],
            "--sun-diameter",
        ),
        (vec!["--sun-elevation", "10"], "--out"),
    ] {
        let run = tandem()
            .arg("sky")
            .args(&args)
            .current_dir(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            !run.status.success() && err.contains(says),
            "{args:?}: {err}"
        );
        assert_eq!(err.matches("error:").count(), 1, "{err}");
    }
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "10 20\nten 20\n").unwrap();
    let run = tandem()
        .args(["sky", "--sun-elevation", "30", "--query"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("bad.txt:2"), "{err}");
}

#[test]
fn the_sun_can_be_placed_by_date_time_and_place() {
    // Paris, 2026-06-21 12:00 CEST-1 (UTC+1): NREL's SPA puts the sun at 62.558° elevation,
    // 153.177° azimuth from north; the same sky as the equivalent elevation and azimuth.
    let dir = scratch("date");
    let dirs = dir.join("dirs.txt");
    std::fs::write(&dirs, "30 0\n60 90\n10 180\n").unwrap();
    let by_date = tandem()
        .args([
            "sky",
            "--date",
            "2026-06-21",
            "--time",
            "12:00",
            "--timezone",
            "1",
            "--latitude",
            "48.8566",
            "--longitude",
            "2.3522",
            "--query",
        ])
        .arg(&dirs)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&by_date.stderr);
    assert!(by_date.status.success(), "{err}");
    assert!(err.contains("62.55") && err.contains("153.17"), "{err}");
    let by_angle = tandem()
        .args(["sky", "--sun-elevation", "62.5557", "--query"])
        .arg(&dirs)
        .output()
        .unwrap();
    assert!(by_angle.status.success());
    let rows = |out: &[u8]| -> Vec<Vec<f64>> {
        String::from_utf8_lossy(out)
            .lines()
            .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let (a, b) = (rows(&by_date.stdout), rows(&by_angle.stdout));
    assert_eq!(a.len(), 3);
    for (ra, rb) in a.iter().zip(&b) {
        assert!((ra[2] - rb[2]).abs() <= 1e-3 * rb[2], "{ra:?} vs {rb:?}");
    }
    for (args, says) in [
        (
            vec!["--date", "2026-06-21", "--time", "12:00"],
            "--latitude",
        ),
        (
            vec![
                "--date",
                "2026-02-30",
                "--time",
                "12:00",
                "--latitude",
                "10",
                "--out",
                "x.exr",
            ],
            "28 days",
        ),
        (
            vec![
                "--date",
                "2026-06-21",
                "--time",
                "25:00",
                "--latitude",
                "10",
                "--out",
                "x.exr",
            ],
            "--time",
        ),
        (
            vec![
                "--date",
                "2026-06-21",
                "--time",
                "12:00",
                "--latitude",
                "10",
                "--sun-elevation",
                "3",
                "--out",
                "x.exr",
            ],
            "--sun-elevation",
        ),
    ] {
        let run = tandem()
            .arg("sky")
            .args(&args)
            .current_dir(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            !run.status.success() && err.contains(says),
            "{args:?}: {err}"
        );
    }
}
