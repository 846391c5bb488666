//! The Slurm scripts on a real one-node cluster: `scripts/slurm/local-cluster.sh` starts
//! munge, slurmctld and slurmd on this machine with a generated slurm.conf, `submit.sh` submits
//! a 4-shard render and its merge, and the merged EXR must equal a one-machine render byte for
//! byte; then again with one array task killed mid-render, which Slurm requeues.
//!
//! Skips (loudly) where Slurm or root is missing, unless `TANDEM_REQUIRE_SLURM=1` (set by
//! `.ci/run`) makes that a failure.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn script(name: &str) -> PathBuf {
    repo().join("scripts/slurm").join(name)
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Skips with the reason, or fails where Slurm is required.
fn skip(reason: &str) {
    if std::env::var("TANDEM_REQUIRE_SLURM").is_ok_and(|v| v == "1") {
        panic!("TANDEM_REQUIRE_SLURM=1 but the Slurm test cannot run: {reason}");
    }
    eprintln!("SKIPPED: the Slurm test does not run here: {reason}");
}

fn have(program: &str) -> bool {
    ["/usr/sbin", "/usr/bin", "/sbin", "/bin"]
        .iter()
        .any(|d| Path::new(d).join(program).exists())
}

/// The cluster, stopped (and its jobs cancelled) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf)
            .env("TANDEM", env!("CARGO_BIN_EXE_tandem"));
        c
    }

    fn run(&self, program: &str, args: &[&str]) -> String {
        let o = self.cmd(program).args(args).output().unwrap();
        assert!(
            o.status.success(),
            "{program} {args:?}: {}{}",
            text(&o.stdout),
            text(&o.stderr)
        );
        text(&o.stdout)
    }

    /// The job's state (`PENDING`, `RUNNING`, `COMPLETED`, ...) and its reason.
    fn state(&self, job: &str) -> (String, String) {
        let o = self
            .cmd("scontrol")
            .args(["show", "job", job])
            .output()
            .unwrap();
        let t = text(&o.stdout);
        let field = |k: &str| {
            t.split_whitespace()
                .find_map(|w| w.strip_prefix(k))
                .unwrap_or("")
                .to_string()
        };
        (field("JobState="), field("Reason="))
    }

    /// Waits until `job` has ended; its final state.
    fn wait(&self, job: &str, limit: Duration) -> String {
        let start = Instant::now();
        loop {
            let (s, _) = self.state(job);
            if [
                "COMPLETED",
                "FAILED",
                "CANCELLED",
                "TIMEOUT",
                "NODE_FAIL",
                "OUT_OF_MEMORY",
            ]
            .contains(&s.as_str())
            {
                return s;
            }
            assert!(
                start.elapsed() < limit,
                "job {job} still {s} after {limit:?}:\n{}",
                self.run("squeue", &[])
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Submits the render to `dir` and returns (array job, merge job).
    fn submit(&self, dir: &Path, image: &Path) -> (String, String) {
        let scene = repo().join("scenes/cornell-box.toml");
        let mut args = vec![
            "-n".to_string(),
            "4".into(),
            "-c".into(),
            "1".into(),
            "-d".into(),
            dir.display().to_string(),
            scene.display().to_string(),
            image.display().to_string(),
            "--".into(),
        ];
        args.extend(RENDER.iter().map(|s| s.to_string()));
        let o = self
            .cmd(script("submit.sh").to_str().unwrap())
            .args(&args)
            .output()
            .unwrap();
        assert!(o.status.success(), "submit.sh: {}", text(&o.stderr));
        let jobs = std::fs::read_to_string(dir.join("jobs")).unwrap();
        let mut it = jobs.split_whitespace().map(str::to_string);
        (it.next().unwrap(), it.next().unwrap())
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = self.cmd("scancel").args(["--user", "root"]).output();
        let _ = Command::new(script("local-cluster.sh"))
            .args(["stop", self.dir.to_str().unwrap()])
            .output();
    }
}

/// The render: small enough for a test, long enough (about a second a shard on one thread of
/// the 2-core test machine) to kill a shard in the middle.
const RENDER: [&str; 8] = [
    "--spp", "256", "--width", "96", "--height", "96", "--mode", "cpu",
];

fn render_args() -> Vec<&'static str> {
    RENDER.to_vec()
}

#[test]
fn four_shards_on_slurm_merge_to_the_single_render_even_after_a_kill() {
    for p in [
        "munged",
        "slurmctld",
        "slurmd",
        "sbatch",
        "scontrol",
        "squeue",
    ] {
        if !have(p) {
            return skip(&format!(
                "{p} is not installed (Debian packages slurm-wlm and munge)"
            ));
        }
    }
    let uid = Command::new("id")
        .arg("-u")
        .output()
        .map_or(String::new(), |o| text(&o.stdout));
    if uid.trim() != "0" {
        return skip("slurmd must run as root to start jobs, and this test is not root");
    }
    let dir = std::env::temp_dir().join(format!("tandem-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cluster_dir = dir.join("cluster");
    let o = Command::new(script("local-cluster.sh"))
        .args(["start", cluster_dir.to_str().unwrap()])
        .output()
        .unwrap();
    if !o.status.success() {
        return skip(&format!(
            "the one-node cluster did not start (local-cluster.sh exit {:?}): {}",
            o.status.code(),
            text(&o.stderr)
        ));
    }
    let cluster = Cluster {
        conf: cluster_dir.join("slurm.conf"),
        dir: cluster_dir,
    };

    // The one-machine render.
    let single = dir.join("single.exr");
    let scene = repo().join("scenes/cornell-box.toml");
    let o = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .arg("render")
        .arg(&scene)
        .args(render_args())
        .args([
            "--threads",
            "2",
            "--quiet",
            "--out",
            single.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let single = std::fs::read(&single).unwrap();

    // Every task succeeds.
    let run1 = dir.join("run1");
    let image1 = run1.join("merged.exr");
    let (_array, merge) = cluster.submit(&run1.join("shards"), &image1);
    assert_eq!(cluster.wait(&merge, Duration::from_secs(60)), "COMPLETED");
    assert!(
        std::fs::read(&image1).unwrap() == single,
        "the merged EXR differs from the single render"
    );

    // Shard 2 is killed mid-render: the task fails, requeues itself, runs again.
    let run2 = dir.join("run2");
    let shards = run2.join("shards");
    let image2 = run2.join("merged.exr");
    let (array, merge) = cluster.submit(&shards, &image2);
    let marker = shards.join("shard-2-of-4.shard.running");
    let start = Instant::now();
    let pid = loop {
        if let Ok(t) = std::fs::read_to_string(&marker) {
            if let Some(pid) = t.lines().find_map(|l| l.strip_prefix("pid ")) {
                break pid.trim().to_string();
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "shard 2 never started:\n{}",
            cluster.run("squeue", &[])
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(Command::new("kill")
        .args(["-KILL", &pid])
        .status()
        .unwrap()
        .success());
    let task = format!("{array}_2");
    // Slurm holds a requeued job back (its begin time is about two minutes on): release it.
    let start = Instant::now();
    loop {
        let (s, reason) = cluster.state(&task);
        if s == "PENDING" && reason == "BeginTime" {
            cluster.run(
                "scontrol",
                &["update", &format!("JobId={task}"), "StartTime=now"],
            );
            break;
        }
        if s == "COMPLETED" || s == "FAILED" {
            panic!("shard 2 ended {s} instead of being requeued");
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "shard 2 is {s} ({reason})"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(cluster.wait(&merge, Duration::from_secs(60)), "COMPLETED");
    let log = std::fs::read_to_string(shards.join("logs/render-2.log")).unwrap();
    assert!(log.contains("requeueing it (run 1)"), "{log}");
    assert!(log.contains("run 1\n") || log.contains(", run 1"), "{log}");
    assert!(
        std::fs::read(&image2).unwrap() == single,
        "after the requeue the merged EXR differs from the single render"
    );
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
}
