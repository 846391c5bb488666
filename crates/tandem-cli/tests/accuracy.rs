//! `tandem converge` and `tandem render --target-error` as a user runs them: the binary on the
//! shipped Cornell box at small sizes, its CSV, plot and summary checked.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tandem() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tandem"))
}

fn cornell() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes/cornell-box.toml")
        .to_string_lossy()
        .into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-accuracy-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> Output {
    let out = tandem().args(args).output().unwrap();
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    assert!(
        out.status.success(),
        "tandem {args:?} failed:\n{}\n{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    out
}

/// A reference of the Cornell box at 32×32 (two independent renders of 512 samples).
fn references(dir: &Path) -> [String; 2] {
    let scene = cornell();
    [1, 2].map(|seed| {
        let out = dir
            .join(format!("ref{seed}.exr"))
            .to_string_lossy()
            .into_owned();
        let seed = (1000 + seed).to_string();
        run(&[
            "render", &scene, "--mode", "cpu", "--width", "32", "--height", "32", "--spp", "512",
            "--seed", &seed, "--out", &out, "--quiet",
        ]);
        out
    })
}

/// The CSV's rows as maps from column to value.
fn csv_rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            head.iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

#[test]
fn converge_measures_error_against_time_and_tells_bias_from_noise() {
    let dir = scratch("converge");
    let [r1, r2] = references(&dir);
    let csv = dir.join("c.csv");
    let svg = dir.join("c.svg");
    let out = run(&[
        "converge",
        &cornell(),
        "--reference",
        &r1,
        "--reference",
        &r2,
        "--width",
        "32",
        "--height",
        "32",
        "--spp",
        "64",
        "--vary",
        "max_depth=2,16",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
        "--targets",
        "3e-2",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("its own relative MSE, from their spread"),
        "{stderr}"
    );
    let rows = csv_rows(&csv);
    // Doubling counts from 2 to 64: 6 steps per configuration.
    for depth in ["max_depth=2", "max_depth=16"] {
        let steps: Vec<_> = rows.iter().filter(|r| r["settings"] == depth).collect();
        let spp: Vec<f64> = steps.iter().map(|r| r["spp"].parse().unwrap()).collect();
        assert_eq!(spp, [2.0, 4.0, 8.0, 16.0, 32.0, 64.0], "{depth}");
        let t: Vec<f64> = steps
            .iter()
            .map(|r| r["wall_seconds"].parse().unwrap())
            .collect();
        assert!(t.windows(2).all(|w| w[1] > w[0]), "{depth}: {t:?}");
    }
    let last = |depth: &str| {
        rows.iter()
            .rfind(|r| r["settings"] == depth)
            .map(|r| {
                let f = |k: &str| r[k].parse::<f64>().unwrap();
                (
                    f("relative_mse"),
                    f("variance"),
                    f("bias"),
                    f("bias_standard_error"),
                )
            })
            .unwrap()
    };
    // Two segments leave out the light that bounces more than once: an error that does not
    // fall with samples, most of the relMSE at 64 samples.
    let (e, v, b, se) = last("max_depth=2");
    eprintln!("max_depth=2: relMSE {e}, variance {v}, rest {b} ± {se}");
    assert!(
        b > 0.5 * e && b > 10.0 * se && v < 0.5 * e,
        "{e} {v} {b} {se}"
    );
    // Sixteen segments (with roulette) are unbiased: the variance explains the error but for
    // the reference's noise.
    // (One image's rest is noisy by 10–30 % of its error: fireflies.)
    let (e, v, b, _) = last("max_depth=16");
    eprintln!("max_depth=16: relMSE {e}, variance {v}, rest {b}");
    assert!(b < 0.45 * e && v > 0.55 * e, "{e} {v} {b}");
    assert!(stdout.contains("biased"), "{stdout}");
    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("relative MSE against time"));
    assert!(svg.contains("max_depth=2") && svg.contains("1/t"));
}

#[test]
fn converge_against_an_analytic_value_and_bad_input() {
    let dir = scratch("analytic");
    // The shipped box is no furnace: against a constant 0.5 the error stays (all bias).
    let csv = dir.join("a.csv");
    run(&[
        "converge",
        &cornell(),
        "--analytic",
        "0.5",
        "--width",
        "8",
        "--height",
        "8",
        "--spp",
        "8",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    let rows = csv_rows(&csv);
    assert_eq!(rows.len(), 3);
    assert!(rows
        .iter()
        .all(|r| r["reference_noise"].parse::<f64>().unwrap() == 0.0));
    // Errors name what was wrong.
    let bad = |args: &[&str], needle: &str| {
        let out = tandem().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(needle),
            "{args:?}: {err}"
        );
    };
    bad(
        &["converge", &cornell(), "--width", "8", "--height", "8"],
        "--reference",
    );
    bad(
        &[
            "converge",
            &cornell(),
            "--analytic",
            "1",
            "--vary",
            "depth=3",
        ],
        "unknown setting `depth`",
    );
    let r = dir.join("r.exr");
    run(&[
        "render",
        &cornell(),
        "--width",
        "8",
        "--height",
        "8",
        "--spp",
        "4",
        "--out",
        r.to_str().unwrap(),
        "--quiet",
    ]);
    bad(
        &[
            "converge",
            &cornell(),
            "--reference",
            r.to_str().unwrap(),
            "--width",
            "16",
            "--height",
            "16",
        ],
        "give --width 8 --height 8",
    );
}

#[test]
fn render_to_a_target_error_says_why_it_stopped_and_matches_a_plain_render() {
    let dir = scratch("target");
    let out_t = dir.join("t.exr");
    let out = run(&[
        "render",
        &cornell(),
        "--width",
        "24",
        "--height",
        "24",
        "--target-error",
        "5e-3",
        "--out",
        out_t.to_str().unwrap(),
        "--quiet",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("reached the target 5e-3"), "{stdout}");
    // The image is the one a plain render of as many samples gives, bit for bit.
    let spp: u32 = stdout
        .split(" per pixel)")
        .next()
        .and_then(|s| s.rsplit('(').next())
        .and_then(|s| s.trim_start_matches("about ").parse().ok())
        .unwrap_or_else(|| panic!("no sample count in {stdout}"));
    let out_p = dir.join("p.exr");
    run(&[
        "render",
        &cornell(),
        "--width",
        "24",
        "--height",
        "24",
        "--spp",
        &spp.to_string(),
        "--out",
        out_p.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(
        std::fs::read(&out_t).unwrap(),
        std::fs::read(&out_p).unwrap(),
        "{spp} spp"
    );

    // A cap that comes first is named.
    let out = run(&[
        "render",
        &cornell(),
        "--width",
        "16",
        "--height",
        "16",
        "--target-error",
        "1e-7",
        "--spp",
        "24",
        "--out",
        dir.join("c.exr").to_str().unwrap(),
        "--quiet",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("the 24 samples per pixel of --spp came before the target error"),
        "{stdout}"
    );
    let out = tandem()
        .args([
            "render",
            &cornell(),
            "--target-error=-1",
            "--out",
            dir.join("x.exr").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--target-error must be a positive"));
}
