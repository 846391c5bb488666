//! The `tandem` command as a user meets it: each test runs the built binary on the shipped
//! Cornell box (tiny images, `--mode cpu` unless the GPU probe is the point) and checks what
//! it prints, what it writes and how it exits.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn tandem() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tandem"))
}

fn cornell() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell-box.toml")
}

/// A fresh, empty folder for one test's files.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Runs `tandem render` on the Cornell box at 8×8, one sample, CPU mode, with `extra` after.
fn render_tiny(extra: &[&str]) -> Output {
    let scene = cornell();
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "--spp",
        "1",
        "--width",
        "8",
        "--height",
        "8",
        "--mode",
        "cpu",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    tandem().args(&args).output().unwrap()
}

fn assert_no_panic(o: &Output) {
    let err = text(&o.stderr);
    assert!(!err.contains("panicked"), "panicked:\n{err}");
    assert!(o.status.code().is_some(), "killed by a signal:\n{err}");
}

#[test]
fn too_many_threads_is_refused_with_the_maximum() {
    let o = render_tiny(&["--threads", "100000"]);
    assert_no_panic(&o);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    let err = text(&o.stderr);
    assert!(err.contains("--threads") && err.contains("1024"), "{err}");
}

#[test]
fn zero_threads_means_all_cores() {
    let dir = scratch("threads0");
    let out = dir.join("a.exr");
    let o = render_tiny(&["--threads", "0", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let n = std::thread::available_parallelism().map_or(1, |n| n.get());
    let want = if n == 1 {
        "on 1 thread\n".to_string()
    } else {
        format!("on {n} threads\n")
    };
    assert!(text(&o.stdout).contains(&want), "{}", text(&o.stdout));
}

#[test]
fn one_thread_is_singular() {
    let dir = scratch("threads1");
    let out = dir.join("a.exr");
    let o = render_tiny(&["--threads", "1", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = text(&o.stdout);
    assert!(
        s.contains("on 1 thread\n") && !s.contains("1 threads"),
        "{s}"
    );
}

#[test]
fn png_output_is_written_once_as_png() {
    let dir = scratch("png");
    let out = dir.join("x.png");
    let o = render_tiny(&["--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = text(&o.stdout);
    assert_eq!(s.matches("x.png").count(), 1, "{s}");
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[..4], b"\x89PNG");
    assert!(!dir.join("x.exr").exists());
}

#[test]
fn exr_output_gets_a_png_preview() {
    let dir = scratch("exr");
    let out = dir.join("x.exr");
    let o = render_tiny(&["--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let exr = std::fs::read(&out).unwrap();
    assert_eq!(&exr[..4], &[0x76, 0x2f, 0x31, 0x01], "EXR magic");
    let png = std::fs::read(dir.join("x.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
}

#[test]
fn unknown_output_extension_is_refused_before_rendering() {
    let dir = scratch("jpg");
    let out = dir.join("x.jpg");
    let o = render_tiny(&["--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    assert!(err.contains("x.jpg") && err.contains(".exr"), "{err}");
    assert!(!text(&o.stdout).contains("rendered"));
    assert!(std::fs::read_dir(&dir).unwrap().next().is_none());
}

#[test]
fn unwritable_output_is_refused_before_rendering() {
    // A folder where the image should go: no permission trick, so it holds for root too.
    let dir = scratch("unwritable");
    let out = dir.join("x.exr");
    std::fs::create_dir(&out).unwrap();
    let t = Instant::now();
    let scene = cornell();
    let o = tandem()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--time",
            "20",
            "--mode",
            "cpu",
        ])
        .args(["--quiet", "--width", "16", "--height", "16", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_no_panic(&o);
    assert_eq!(o.status.code(), Some(1));
    assert!(t.elapsed() < Duration::from_secs(10), "rendered first");
    let err = text(&o.stderr);
    assert!(err.contains("x.exr"), "{err}");
    assert!(!text(&o.stdout).contains("rendered"));
}

#[test]
fn a_failed_write_after_the_render_saves_the_image_elsewhere() {
    let dir = scratch("late-failure");
    let tmp = dir.join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let target = dir.join("target");
    std::fs::create_dir(&target).unwrap();
    let scene = cornell();
    let child = tandem()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--time",
            "3",
            "--mode",
            "cpu",
        ])
        .args(["--quiet", "--width", "16", "--height", "16", "--out"])
        .arg(target.join("x.exr"))
        .env("TMPDIR", &tmp)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // While it renders, the output folder becomes a file.
    std::thread::sleep(Duration::from_millis(1200));
    std::fs::remove_dir_all(&target).unwrap();
    std::fs::write(&target, b"in the way").unwrap();
    let o = child.wait_with_output().unwrap();
    assert_no_panic(&o);
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    let saved: Vec<PathBuf> = std::fs::read_dir(&tmp)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert!(
        saved
            .iter()
            .any(|p| p.extension().is_some_and(|e| e == "exr")),
        "{saved:?}\n{err}"
    );
    for p in &saved {
        assert!(
            err.contains(&p.display().to_string()),
            "{p:?} not named:\n{err}"
        );
    }
}

#[test]
fn missing_scene_prints_the_os_error_once() {
    let o = tandem()
        .args(["render", "/nonexistent/scene.toml"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert!(err.contains("/nonexistent/scene.toml"), "{err}");
}

#[test]
fn directory_as_scene_prints_the_os_error_once() {
    let dir = scratch("dir-scene");
    let scene = dir.join("scene.toml");
    std::fs::create_dir(&scene).unwrap();
    let o = tandem()
        .args(["render", "--mode", "cpu"])
        .arg(&scene)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    // The loader refuses anything but a regular file before opening it, once.
    assert_eq!(err.matches("not a regular file").count(), 1, "{err}");
    assert!(err.contains(scene.to_str().unwrap()), "{err}");
}

#[test]
fn gpu_probe_prints_no_error_line() {
    // Without XDG_RUNTIME_DIR Mesa's device-select layer, probing for Wayland, used to print
    // `error: XDG_RUNTIME_DIR is invalid or not set in the environment.`
    let dir = scratch("probe");
    let scene = cornell();
    let o = tandem()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--spp",
            "1",
            "--width",
            "8",
        ])
        .args(["--height", "8", "--mode", "auto", "--quiet", "--out"])
        .arg(dir.join("a.exr"))
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let all = text(&o.stderr) + &text(&o.stdout);
    assert!(!all.lines().any(|l| l.starts_with("error")), "{all}");
}

#[test]
fn time_limited_render_says_the_time_stopped_it() {
    let dir = scratch("time");
    let scene = cornell();
    let o = tandem()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--time",
            "0.3",
            "--mode",
            "cpu",
        ])
        .args(["--width", "32", "--height", "32", "--quiet", "--out"])
        .arg(dir.join("a.exr"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = text(&o.stdout);
    assert!(!s.contains("stopped early"), "{s}");
    assert!(s.contains("time limit of 0.3 s"), "{s}");
}

#[test]
fn complete_render_says_every_sample_is_done() {
    let dir = scratch("complete");
    let out = dir.join("a.exr");
    let o = render_tiny(&["--out", out.to_str().unwrap()]);
    assert!(o.status.success());
    let s = text(&o.stdout);
    assert!(s.contains("all 64 samples (1 per pixel)"), "{s}");
}

#[test]
fn ctrl_c_writes_the_image_then_exits_130() {
    let dir = scratch("sigint");
    let out = dir.join("a.exr");
    let scene = cornell();
    let child = tandem()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--time",
            "60",
            "--mode",
            "cpu",
        ])
        .args(["--width", "32", "--height", "32", "--quiet", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: `kill` only sends a signal to the child just spawned.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let t = Instant::now();
    let o = child.wait_with_output().unwrap();
    assert!(t.elapsed() < Duration::from_secs(20));
    assert_eq!(o.status.code(), Some(130), "{}", text(&o.stderr));
    assert!(out.exists() && dir.join("a.png").exists());
    let s = text(&o.stdout);
    assert!(s.contains("interrupted"), "{s}");
}

#[test]
fn spp_range_is_stated_once_and_the_same() {
    for bad in ["0", "100000000000", "16777217"] {
        let scene = cornell();
        let o = tandem()
            .args(["render", scene.to_str().unwrap(), "--spp", bad])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2));
        let err = text(&o.stderr);
        assert!(err.contains("1..=16777216"), "--spp {bad}: {err}");
    }
}

#[test]
fn help_lists_every_subcommand_truthfully() {
    let o = tandem().arg("--help").output().unwrap();
    assert!(o.status.success());
    let s = text(&o.stdout);
    let about = s.lines().next().unwrap();
    let commands: Vec<&str> = s
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert_eq!(
        commands,
        [
            "render", "merge", "info", "bench", "trace", "rays", "compare", "converge", "sky",
            "generate"
        ]
    );
    for c in commands {
        assert!(about.contains(c), "{c} missing from {about:?}");
    }
}

#[test]
fn info_prints_for_people() {
    let scene = cornell();
    let o = tandem()
        .args(["info", scene.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success());
    let s = text(&o.stdout);
    for debug in ["-0,", "-0]", "-0)", "Pinhole", "{", "integrator Path"] {
        assert!(!s.contains(debug), "{debug:?} in:\n{s}");
    }
    assert!(s.contains("pinhole"), "{s}");
    assert!(s.contains("up (0, 1, 0)"), "{s}");
}

#[test]
fn every_technique_renders_by_name_and_auto_says_what_it_ran() {
    let dir = scratch("techniques");
    for (name, runs) in [
        ("pt", "by pt "),
        ("lt", "by lt "),
        ("twoway", "by twoway "),
        ("bdpt", "by bdpt "),
        ("cbdpt", "by cbdpt "),
        ("auto", "by pt (auto) "),
    ] {
        let out = dir.join(format!("{name}.exr"));
        let scene = cornell();
        let o = tandem()
            .args(["render", scene.to_str().unwrap()])
            .args([
                "--spp", "1", "--width", "8", "--height", "8", "--mode", "cpu",
            ])
            .args(["--integrator", name, "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert_no_panic(&o);
        assert!(o.status.success(), "{name}: {}", text(&o.stderr));
        let s = text(&o.stdout);
        assert!(s.contains(runs), "{name}: {s}");
        assert!(out.exists(), "{name}: no image");
    }
    let o = render_tiny(&["--integrator", "bidir"]);
    assert_eq!(o.status.code(), Some(2));
    let err = text(&o.stderr);
    for name in ["pt", "lt", "twoway", "bdpt", "cbdpt", "auto"] {
        assert!(err.contains(name), "{name} missing from {err}");
    }
}

#[test]
fn compare_measures_against_the_mean_of_references() {
    let dir = scratch("compare");
    let scene = cornell();
    let render = |seed: &str, file: &str| {
        let o = tandem()
            .args(["render", scene.to_str().unwrap()])
            .args([
                "--spp", "4", "--width", "16", "--height", "16", "--mode", "cpu",
            ])
            .args(["--seed", seed, "--quiet", "--out"])
            .arg(dir.join(file))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o.stderr));
    };
    render("1", "a.exr");
    render("2", "b.exr");
    render("3", "c.exr");
    let o = tandem()
        .current_dir(&dir)
        .args([
            "compare",
            "a.exr",
            "b.exr",
            "--reference",
            "b.exr",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rel = |i: usize| v[i]["relative_mse"].as_f64().unwrap();
    assert!(rel(0) > 0.0 && rel(0).is_finite(), "{v}");
    assert_eq!(rel(1), 0.0, "an image against itself");
    // Against the mean of two references, the error of a third render is smaller than
    // against either alone (the references' own noise averages out).
    let against = |refs: &[&str]| {
        let mut c = tandem();
        c.current_dir(&dir).args(["compare", "a.exr", "--json"]);
        for r in refs {
            c.args(["--reference", r]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", text(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v[0]["relative_mse"].as_f64().unwrap()
    };
    let both = against(&["b.exr", "c.exr"]);
    assert!(both < against(&["b.exr"]) && both < against(&["c.exr"]));
    // A missing reference is an error naming it.
    let o = tandem()
        .current_dir(&dir)
        .args(["compare", "a.exr", "--reference", "missing.exr"])
        .output()
        .unwrap();
    assert_no_panic(&o);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("missing.exr"),
        "{}",
        text(&o.stderr)
    );
}

#[test]
fn generate_writes_a_scene_that_renders_and_path_rays_that_trace() {
    let dir = scratch("generate");
    let o = tandem()
        .args([
            "generate",
            "city",
            "--triangles",
            "12000",
            "--seed",
            "3",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert_no_panic(&o);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("city: "), "{}", text(&o.stdout));
    for f in ["city.obj", "city.mtl", "city.toml"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let image = dir.join("city.png");
    let o = tandem()
        .args(["render", "--spp", "1", "--threads", "2", "--out"])
        .arg(&image)
        .arg(dir.join("city.toml"))
        .args(["--width", "16", "--height", "12"])
        .output()
        .unwrap();
    assert_no_panic(&o);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(image.is_file());
    // The path tracer's rays, recorded, then traced against the OBJ.
    let rays = dir.join("path.bin");
    let o = tandem()
        .arg("rays")
        .arg(dir.join("city.toml"))
        .args(["--kind", "path", "--count", "5000", "--out"])
        .arg(&rays)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(std::fs::metadata(&rays).unwrap().len(), 5000 * 32);
    let o = tandem()
        .arg("trace")
        .arg(dir.join("city.obj"))
        .arg(&rays)
        .args(["--repeat", "1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("5000 rays"), "{}", text(&o.stdout));
    // Out-of-range sizes are errors naming the key, not panics.
    let o = tandem()
        .args(["generate", "city", "--triangles", "5", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_no_panic(&o);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("triangles = 5"),
        "{}",
        text(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The three numbers of `(a, b, c)` after `label` on the line that starts with it.
fn triple_after(out: &str, label: &str) -> [f32; 3] {
    let line = out
        .lines()
        .find(|l| l.starts_with(label))
        .unwrap_or_else(|| panic!("no line starting {label:?} in:\n{out}"));
    let inner = &line[line.find('(').unwrap() + 1..line.find(')').unwrap()];
    let v: Vec<f32> = inner
        .split(',')
        .map(|x| x.trim().parse().unwrap())
        .collect();
    [v[0], v[1], v[2]]
}

#[test]
fn debug_pixel_replays_the_sample_the_render_took() {
    let dir = scratch("debug-pixel");
    let out = dir.join("one.exr");
    let o = render_tiny(&["--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let img = tandem::texture::Texture::load(&out, tandem::texture::ColorSpace::Linear).unwrap();
    let mut lit = 0;
    for (x, y) in [(0u32, 0u32), (3, 4), (4, 1), (7, 7), (2, 6)] {
        let pixel = format!("{x},{y}");
        let o = render_tiny(&["--debug-pixel", &pixel, "--debug-sample", "0"]);
        assert_no_panic(&o);
        let s = text(&o.stdout);
        assert!(o.status.success(), "{s}{}", text(&o.stderr));
        for needle in [
            "vertex 0",
            "camera ray",
            "throughput",
            "end: ",
            "path tracer (pt)",
        ] {
            assert!(s.contains(needle), "no {needle:?} in:\n{s}");
        }
        let got = triple_after(&s, "on the film");
        let want = img.texel(x as usize, y as usize).to_array();
        for c in 0..3 {
            assert!(
                (got[c] - want[c]).abs() <= 1e-6 * want[c].abs() + 1e-30,
                "pixel {pixel}: replay {got:?}, render {want:?}\n{s}"
            );
        }
        if want[0] > 0.0 {
            lit += 1;
        }
    }
    assert!(lit > 0, "every pixel tried is black");
    // A later sample of a longer render replays too.
    let scene = cornell();
    let o = tandem()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--spp",
            "4",
            "--width",
            "8",
            "--height",
            "8",
            "--debug-pixel",
            "3,3",
            "--debug-sample",
            "3",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("sample 3 of 4"),
        "{}",
        text(&o.stdout)
    );
}

#[test]
fn debug_pixel_refuses_what_it_cannot_replay() {
    for (extra, needle) in [
        (vec!["--debug-pixel", "8,0"], "outside the image"),
        (vec!["--debug-pixel", "0,8"], "Y is 0 to 7"),
        (
            vec!["--debug-pixel", "1,1", "--debug-sample", "1"],
            "N is 0 to 0",
        ),
        (
            vec!["--debug-pixel", "1,1", "--integrator", "bdpt"],
            "only the path tracer (pt)",
        ),
    ] {
        let o = render_tiny(&extra);
        assert_no_panic(&o);
        assert_eq!(o.status.code(), Some(1), "{extra:?}: {}", text(&o.stderr));
        let err = text(&o.stderr);
        assert!(err.contains(needle), "{extra:?}: no {needle:?} in {err}");
        assert_eq!(err.matches("error:").count(), 1, "{err}");
    }
    // Not a pixel, or a sample without a pixel: usage errors.
    for extra in [vec!["--debug-pixel", "3"], vec!["--debug-sample", "0"]] {
        let o = render_tiny(&extra);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", text(&o.stderr));
    }
}

#[test]
fn bench_compares_several_scenes_and_shadings_in_one_table() {
    let effects = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/effects");
    let o = tandem()
        .arg("bench")
        .arg(effects.join("hidden-plain.toml"))
        .arg(effects.join("visible-glass.toml"))
        .args([
            "--spp", "1", "--width", "16", "--height", "16", "--repeat", "2",
        ])
        .args(["--threads", "1", "--shading", "lanes,generic", "--json"])
        .output()
        .unwrap();
    assert_no_panic(&o);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let runs = doc["runs"].as_array().unwrap();
    let rows: Vec<(&str, &str)> = runs
        .iter()
        .map(|r| (r["scene"].as_str().unwrap(), r["shading"].as_str().unwrap()))
        .collect();
    assert_eq!(
        rows,
        [
            ("hidden-plain", "lanes"),
            ("hidden-plain", "generic"),
            ("visible-glass", "lanes"),
            ("visible-glass", "generic"),
        ]
    );
    assert_eq!(runs[0]["cost_relative_to_first"].as_f64(), Some(1.0));
    // The generic code shades every vertex; with a glass sphere in view the lane kernel
    // leaves some to it.
    assert_eq!(runs[1]["lane_vertex_share"].as_f64(), Some(0.0));
    let share = runs[2]["lane_vertex_share"].as_f64().unwrap();
    assert!(share > 0.5 && share < 1.0, "{share}");
    // Same scene, same seed: the same rays whatever shades them.
    assert_eq!(runs[2]["closest_rays"], runs[3]["closest_rays"]);
}

#[test]
fn strategies_writes_each_strategy_of_a_bidirectional_render() {
    let dir = scratch("strategies");
    let strategies = dir.join("strategies");
    let o = render_tiny(&[
        "--integrator",
        "bdpt",
        "--max-depth",
        "3",
        "--strategies",
        strategies.to_str().unwrap(),
        "--out",
        dir.join("image.exr").to_str().unwrap(),
    ]);
    assert_no_panic(&o);
    assert!(o.status.success(), "{}", text(&o.stderr));
    // Lengths 1 to 3 have (0, 2); (0, 3) (1, 2) (2, 1); (0, 4) (1, 3) (2, 2) (3, 1): at one
    // sample of 8 x 8 pixels no eye subpath may find the light (s = 0), the others all
    // contribute. Every strategy in the table has both images.
    let csv = std::fs::read_to_string(strategies.join("strategies.csv")).unwrap();
    let rows: Vec<(u32, u32)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<u32> = l.split(',').take(2).map(|x| x.parse().unwrap()).collect();
            (f[0], f[1])
        })
        .collect();
    for st in [(1, 2), (2, 1), (1, 3), (2, 2), (3, 1)] {
        assert!(rows.contains(&st), "{st:?} missing: {csv}");
    }
    assert!(
        rows.iter()
            .all(|&(s, t)| s + t - 1 <= 3 && (s, t) != (1, 1)),
        "{csv}"
    );
    for (s, t) in rows {
        for kind in ["weighted", "unweighted"] {
            let f = strategies.join(format!("s{s}-t{t}-{kind}.exr"));
            assert!(f.is_file(), "{} missing", f.display());
        }
    }
    // The path tracer has no strategies: refused before rendering.
    let o = render_tiny(&["--strategies", strategies.to_str().unwrap()]);
    assert_no_panic(&o);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("no strategies"),
        "{}",
        text(&o.stderr)
    );
}
