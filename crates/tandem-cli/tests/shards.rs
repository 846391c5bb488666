//! Distributed renders through the `tandem` command: `render --shard K/N` and `merge`. Every
//! test renders the shipped Cornell box small (`--mode cpu`) and compares file bytes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tandem() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tandem"))
}

fn cornell() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell-box.toml")
}

/// A fresh, empty folder for one test's files.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-shards-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn assert_no_panic(o: &Output) {
    let err = text(&o.stderr);
    assert!(!err.contains("panicked"), "panicked:\n{err}");
    assert!(o.status.code().is_some(), "killed by a signal:\n{err}");
}

/// `tandem render` of the Cornell box at 24×20 with `spp` samples by `integrator` (0: no
/// `--spp`), then `extra`.
fn render(integrator: &str, spp: u32, extra: &[&str]) -> Output {
    let scene = cornell();
    let spp = spp.to_string();
    let mut args = vec!["render", scene.to_str().unwrap()];
    if spp != "0" {
        args.extend(["--spp", &spp]);
    }
    args.extend([
        "--width",
        "24",
        "--height",
        "20",
        "--integrator",
        integrator,
        "--threads",
        "2",
        "--mode",
        "cpu",
        "--quiet",
    ]);
    args.extend_from_slice(extra);
    let o = tandem().args(&args).output().unwrap();
    assert_no_panic(&o);
    o
}

fn ok(o: Output) -> Output {
    assert!(
        o.status.success(),
        "{}\n{}",
        text(&o.stdout),
        text(&o.stderr)
    );
    o
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Renders shards 1..=n of the render into `dir` and returns their files.
fn shards(dir: &Path, integrator: &str, spp: u32, n: u32, extra: &[&str]) -> Vec<PathBuf> {
    (1..=n)
        .map(|k| {
            let f = dir.join(format!("{integrator}-{k}-of-{n}.shard"));
            let spec = format!("{k}/{n}");
            let mut a = vec!["--shard", &spec, "--out", s(&f)];
            a.extend_from_slice(extra);
            ok(render(integrator, spp, &a));
            f
        })
        .collect()
}

fn merge(files: &[PathBuf], out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["merge".to_string()];
    args.extend(files.iter().map(|f| s(f).to_string()));
    args.extend(["--out".into(), s(out).into()]);
    args.extend(extra.iter().map(|e| e.to_string()));
    let o = tandem().args(&args).output().unwrap();
    assert_no_panic(&o);
    o
}

fn same_bytes(a: &Path, b: &Path) -> bool {
    std::fs::read(a).unwrap() == std::fs::read(b).unwrap()
}

#[test]
fn merged_shards_are_the_single_render_byte_for_byte() {
    let dir = scratch("identical");
    for integrator in ["pt", "lt", "twoway", "bdpt", "cbdpt"] {
        let spp = 9;
        let single = dir.join(format!("{integrator}-single.exr"));
        ok(render(integrator, spp, &["--out", s(&single)]));
        for n in [1, 2, 3, 7] {
            let files = shards(&dir, integrator, spp, n, &[]);
            let merged = dir.join(format!("{integrator}-merged-{n}.exr"));
            // In another order than rendered.
            let mut shuffled = files.clone();
            shuffled.reverse();
            let o = ok(merge(&shuffled, &merged, &[]));
            assert!(
                same_bytes(&single, &merged),
                "{integrator}: {n} shards merged differ from the single render"
            );
            assert!(same_bytes(
                &single.with_extension("png"),
                &merged.with_extension("png")
            ));
            let out = text(&o.stdout);
            assert!(out.contains(&format!("merged {n} of {n} shards")), "{out}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn shards_of_other_renders_duplicates_and_missing_shards_are_refused() {
    let dir = scratch("refusals");
    let a = shards(&dir, "pt", 4, 2, &[]);
    let err = |o: Output| {
        assert_eq!(o.status.code(), Some(1), "{}", text(&o.stdout));
        text(&o.stderr)
    };
    let out = dir.join("m.exr");
    // Another seed, another scene (the depth of field variant), another shard count.
    let seed = dir.join("seed.shard");
    ok(render(
        "pt",
        4,
        &["--shard", "2/2", "--seed", "7", "--out", s(&seed)],
    ));
    let e = err(merge(&[a[0].clone(), seed.clone()], &out, &[]));
    assert!(
        e.contains("seed.shard") && e.contains("seed 7 against 0"),
        "{e}"
    );
    let dof = dir.join("dof.shard");
    let dof_scene = cornell().with_file_name("cornell-box-dof.toml");
    ok(tandem()
        .args([
            "render",
            s(&dof_scene),
            "--spp",
            "4",
            "--width",
            "24",
            "--height",
            "20",
        ])
        .args([
            "--mode",
            "cpu",
            "--quiet",
            "--shard",
            "2/2",
            "--out",
            s(&dof),
        ])
        .output()
        .unwrap());
    let e = err(merge(&[a[0].clone(), dof], &out, &[]));
    assert!(e.contains("not a shard of the same render"), "{e}");
    assert!(e.contains("cornell-box-dof.toml"), "{e}");
    let three = dir.join("three.shard");
    ok(render("pt", 4, &["--shard", "2/3", "--out", s(&three)]));
    let e = err(merge(&[a[0].clone(), three], &out, &[]));
    assert!(e.contains("one of 3 shards, not 2"), "{e}");
    // The same shard twice, under two names.
    let copy = dir.join("copy.shard");
    std::fs::copy(&a[1], &copy).unwrap();
    let e = err(merge(&[a[0].clone(), a[1].clone(), copy], &out, &[]));
    assert!(e.contains("are both shard 2/2"), "{e}");
    // Missing: refused, unless --partial, which says what it holds.
    let e = err(merge(&a[1..], &out, &[]));
    assert!(
        e.contains("1 of 2 shards are missing: 1") && e.contains("--partial"),
        "{e}"
    );
    assert!(!out.exists(), "nothing is written on a refusal");
    let o = ok(merge(&a[1..], &out, &["--partial"]));
    let t = text(&o.stdout);
    assert!(
        t.contains("merged 1 of 2 shards") && t.contains("shard 1 is missing"),
        "{t}"
    );
    assert!(out.exists());
    // A shard that would have no sample.
    let e = err(render(
        "pt",
        4,
        &["--shard", "5/6", "--out", s(&dir.join("x.shard"))],
    ));
    assert!(e.contains("at most 4 shards"), "{e}");
    // A shard goes to a .shard file.
    let e = err(render(
        "pt",
        4,
        &["--shard", "1/2", "--out", s(&dir.join("x.exr"))],
    ));
    assert!(e.contains(".shard file"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn truncated_damaged_and_foreign_files_are_clear_errors() {
    let dir = scratch("damaged");
    let a = shards(&dir, "pt", 2, 2, &[]);
    let bytes = std::fs::read(&a[0]).unwrap();
    let out = dir.join("m.exr");
    let bad = dir.join("bad.shard");
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (bytes[..bytes.len() / 2].to_vec(), "truncated"),
        (bytes[..10].to_vec(), "truncated"),
        (Vec::new(), "truncated"),
        (
            {
                let mut b = bytes.clone();
                let i = b.len() - 100;
                b[i] ^= 0x10;
                b
            },
            "checksum",
        ),
        (
            b"#!/bin/sh\necho this is not a shard file at all\n".to_vec(),
            "not a Tandem shard",
        ),
    ];
    for (content, want) in cases {
        std::fs::write(&bad, &content).unwrap();
        let o = merge(&[a[1].clone(), bad.clone()], &out, &[]);
        assert_eq!(o.status.code(), Some(1));
        let e = text(&o.stderr);
        assert!(e.contains("bad.shard") && e.contains(want), "{want}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    let o = merge(&[dir.join("absent.shard")], &out, &[]);
    assert!(text(&o.stderr).contains("absent.shard"));
    assert!(!out.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn time_limited_shards_merge_by_their_sample_counts() {
    let dir = scratch("time");
    // Without --spp, --time renders until the time is up: the shards stop early, each with the
    // samples it finished.
    let mut files = shards(&dir, "pt", 0, 2, &["--time", "0.3"]);
    // A shard's time limit is not part of the render: shards of other limits merge.
    let longer = dir.join("longer.shard");
    ok(render(
        "pt",
        0,
        &["--shard", "2/2", "--time", "0.5", "--out", s(&longer)],
    ));
    files[1] = longer;
    let out = dir.join("m.exr");
    let o = ok(merge(&files, &out, &[]));
    let t = text(&o.stdout);
    assert!(t.contains("stopped before the last sample"), "{t}");
    assert!(out.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn status_shows_done_running_and_missing() {
    let dir = scratch("status");
    let a = shards(&dir, "pt", 3, 3, &[]);
    std::fs::remove_file(&a[2]).unwrap();
    // A marker as a shard that is rendering leaves it: copied from a real one's format.
    let o = ok(tandem()
        .args(["merge", "--status", s(&dir)])
        .output()
        .unwrap());
    let t = text(&o.stdout);
    assert!(
        t.contains("done: 1-2 (2 of 3)") && t.contains("missing: 3"),
        "{t}"
    );
    let id = t.split_whitespace().nth(1).unwrap().to_string();
    std::fs::write(
        dir.join("pt-3-of-3.shard.running"),
        format!("render {id}\nshard 3/3\nscene cornell-box.toml\npid 42\nhost node7\nstarted 0\n"),
    )
    .unwrap();
    let t = text(
        &ok(tandem()
            .args(["merge", "--status", s(&dir)])
            .output()
            .unwrap())
        .stdout,
    );
    assert!(
        t.contains("running: 3") && t.contains("process 42 on node7"),
        "{t}"
    );
    assert!(t.contains("missing: none"), "{t}");
    std::fs::remove_dir_all(&dir).unwrap();
}
