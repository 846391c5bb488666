//! Fuzzing of the scene-file, OBJ/MTL and texture loaders through the entry point that
//! `tandem render` uses ([`scene::load`]).
//!
//! Each input ([`fuzz_gen::case`]) is a folder of files: `scene.toml` (or a bare `model.obj` as
//! the entry), OBJ and MTL files and small PNG, OpenEXR and JPEG textures, built from the real
//! grammar and key set and then damaged. Every input is written to a folder (in `/dev/shm`
//! where it exists) and loaded; a scene that loads is also checked by [`Renderer::validate`]
//! and its [`RenderPlan`], and rendered at 8 × 8 pixels and 1 sample per pixel, which proves it
//! usable (no NaN vertex, no dangling material). What counts as a finding:
//!
//! - a panic anywhere in loading, validating or rendering (caught per input);
//! - an error whose message does not name a file of the input (or the scene file);
//! - a loaded scene that `Renderer::validate` rejects, or whose image has a non-finite pixel;
//! - an input that takes longer than `TANDEM_FUZZ_TIMEOUT_S` (default 30 s): a watchdog writes
//!   it out and ends the process;
//! - one allocation over 1 GiB: the allocator of this test refuses it, names the input, and the
//!   process aborts.
//!
//! Findings are written to `target/tmp/fuzz-failures/` (one folder per input, with `why.txt`),
//! and the test fails listing them. `TANDEM_FUZZ_CASE=N` replays input `N` alone and keeps its
//! files there. Inputs are a pure function of the seed and their index, so a run is
//! reproducible whatever the thread count.
//!
//! Before the random inputs, the corpus `tests/fuzz-corpus/` is replayed: seed inputs and
//! minimised inputs that once failed, each with the outcome it must have (`case.txt`). Its
//! entries are also the seeds of some of the generated inputs.
//!
//! The CI test runs a few thousand inputs and renders every one that loads;
//! `fuzz_loaders_million` (ignored; see `docs/accuracy.md`, "Loader fuzzing") runs a million,
//! loading, validating and planning every input and rendering those whose index is a multiple
//! of 100. One input in four that loads is also loaded with its OBJ statements indented and
//! tab-separated, and must give the same scene.
//!
//! Environment: `TANDEM_FUZZ_CASES` (inputs), `TANDEM_FUZZ_SEED`, `TANDEM_FUZZ_THREADS`,
//! `TANDEM_FUZZ_RENDER_EVERY` (0: never render), `TANDEM_FUZZ_CASE`, `TANDEM_FUZZ_TIMEOUT_S`.

mod fuzz_gen;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::io::Write as _;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Once};
use std::time::{Duration, Instant};

use fuzz_gen::Case;
use tandem::plan::RenderPlan;
use tandem::scene::{self, SceneError};
use tandem::Renderer;

// ---------------------------------------------------------------------------------------------
// An allocator that refuses absurd allocations and names the input that asked.

/// The largest single allocation an input may make: every legitimate input of the generator
/// needs a few megabytes at most.
const MAX_ALLOCATION: usize = 1 << 30;

struct Guard;

static SEED: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// The input this thread is running (`u64::MAX`: none).
    static CURRENT: Cell<u64> = const { Cell::new(u64::MAX) };
    /// Whether a panic here is an input's (recorded, not printed).
    static IN_CASE: Cell<bool> = const { Cell::new(false) };
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
    /// The largest allocation refused on this thread since it was last taken (0: none); a
    /// caller may recover from a refusal (`try_reserve`), but the request is a finding.
    static REFUSED: Cell<usize> = const { Cell::new(0) };
}

/// Writes `n` in decimal into `buf`, returning the digits (no allocation).
fn digits(mut n: u64, buf: &mut [u8; 20]) -> &[u8] {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            return &buf[i..];
        }
    }
}

fn refuse(size: usize) {
    let _ = REFUSED.try_with(|r| r.set(r.get().max(size)));
    let case = CURRENT.try_with(Cell::get).unwrap_or(u64::MAX);
    let mut err = std::io::stderr().lock();
    let (mut a, mut b, mut c) = ([0u8; 20], [0u8; 20], [0u8; 20]);
    let _ = err.write_all(b"\nfuzz_loaders: FINDING: an allocation of ");
    let _ = err.write_all(digits(size as u64, &mut a));
    let _ = err.write_all(b" bytes by input ");
    if case == u64::MAX {
        let _ = err.write_all(b"(not an input)");
    } else {
        let _ = err.write_all(digits(case, &mut b));
        let _ = err.write_all(b" of seed ");
        let _ = err.write_all(digits(SEED.load(Ordering::Relaxed), &mut c));
        let _ = err.write_all(b"; replay it with TANDEM_FUZZ_CASE=<input> TANDEM_FUZZ_SEED=<seed>");
    }
    let _ = err.write_all(b"\n");
}

unsafe impl GlobalAlloc for Guard {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOCATION {
            refuse(layout.size());
            return std::ptr::null_mut();
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOCATION {
            refuse(layout.size());
            return std::ptr::null_mut();
        }
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > MAX_ALLOCATION {
            refuse(new_size);
            return std::ptr::null_mut();
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GUARD: Guard = Guard;

// ---------------------------------------------------------------------------------------------
// Configuration

fn env_u64(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .replace('_', "")
            .parse()
            .unwrap_or_else(|_| panic!("{name} = {v:?} is not a number")),
        Err(_) => default,
    }
}

/// The default seed of the fuzz tests (any value works; this one is fixed so CI is
/// deterministic).
const DEFAULT_SEED: u64 = 14;

#[derive(Clone, Debug)]
struct Config {
    seed: u64,
    cases: u64,
    threads: usize,
    /// Render the inputs whose index is a multiple of this, where they load (1: all; 0: none).
    render_every: u64,
    timeout: Duration,
}

impl Config {
    fn from_env(cases: u64, render_every: u64) -> Config {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Config {
            seed: env_u64("TANDEM_FUZZ_SEED", DEFAULT_SEED),
            cases: env_u64("TANDEM_FUZZ_CASES", cases),
            threads: env_u64("TANDEM_FUZZ_THREADS", cores.min(4) as u64).max(1) as usize,
            render_every: env_u64("TANDEM_FUZZ_RENDER_EVERY", render_every),
            timeout: Duration::from_secs(env_u64("TANDEM_FUZZ_TIMEOUT_S", 30)),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Files

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn corpus_dir() -> PathBuf {
    repo_root().join("tests/fuzz-corpus")
}

fn failure_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures")
}

/// A scratch folder for the inputs of this process: in memory where `/dev/shm` exists.
fn scratch_root() -> PathBuf {
    let shm = Path::new("/dev/shm");
    let base = if shm.is_dir() {
        shm.to_path_buf()
    } else {
        std::env::temp_dir()
    };
    base.join(format!("tandem-fuzz-{}", std::process::id()))
}

/// Removes the scratch folder when dropped.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Writes `case` into `dir` (emptied first), with `$DIR` replaced by `dir`.
fn write_case(dir: &Path, case: &Case) {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).expect("scratch folder");
    let dir_text = dir.to_string_lossy();
    for (name, bytes) in &case.files {
        let path = dir.join(name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).expect("scratch sub-folder");
        }
        let bytes = replace_dir(bytes, dir_text.as_bytes());
        std::fs::write(&path, bytes).expect("write an input file");
    }
}

fn replace_dir(bytes: &[u8], dir: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i..].starts_with(b"$DIR") {
            out.extend_from_slice(dir);
            i += 4;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    out
}

/// Reads a corpus entry: every file of the folder but `case.txt`, and its expectations.
fn read_corpus_entry(dir: &Path) -> (Case, BTreeMap<String, String>) {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                if rel != "case.txt" {
                    out.push((rel, std::fs::read(&p).unwrap()));
                }
            }
        }
    }
    let mut files = Vec::new();
    walk(dir, dir, &mut files);
    let meta_text = std::fs::read_to_string(dir.join("case.txt"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join("case.txt").display()));
    let meta: BTreeMap<String, String> = meta_text
        .lines()
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    let entry = meta
        .get("entry")
        .cloned()
        .unwrap_or_else(|| "scene.toml".into());
    (Case { files, entry }, meta)
}

fn corpus() -> Vec<(String, Case, BTreeMap<String, String>)> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(corpus_dir())
        .map(|rd| {
            rd.map(|e| e.unwrap().path())
                .filter(|p| p.is_dir())
                .collect()
        })
        .unwrap_or_default();
    dirs.sort();
    dirs.iter()
        .map(|d| {
            let (case, meta) = read_corpus_entry(d);
            (
                d.file_name().unwrap().to_string_lossy().into_owned(),
                case,
                meta,
            )
        })
        .collect()
}

/// Writes a failing input where a person can look at it, with why it failed.
fn keep_failure(name: &str, case: &Case, why: &str) -> PathBuf {
    let dir = failure_dir().join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("failure folder");
    for (file, bytes) in &case.files {
        let p = dir.join(file);
        if let Some(parent) = p.parent() {
            let _ = std::fs::create_dir_all(parent);
        }
        let _ = std::fs::write(p, bytes);
    }
    let _ = std::fs::write(
        dir.join("why.txt"),
        format!("entry = {}\n{why}\n", case.entry),
    );
    dir
}

// ---------------------------------------------------------------------------------------------
// Running one input

/// What an input did, when it did nothing wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Outcome {
    /// Loaded (and validated); `rendered` where it was also rendered.
    Loaded { rendered: bool },
    /// Rejected with an error of this kind and message.
    Rejected { kind: &'static str, message: String },
}

fn error_kind(e: &SceneError) -> &'static str {
    match e {
        SceneError::Io { .. } => "io",
        SceneError::Obj { .. } => "obj",
        SceneError::Mtl { .. } => "mtl",
        SceneError::SceneFile { .. } => "scene-file",
        SceneError::Invalid { .. } => "invalid",
        SceneError::Empty { .. } => "empty",
        SceneError::UnsupportedFileType { .. } => "file-type",
    }
}

fn install_panic_hook() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if IN_CASE.with(Cell::get) {
                let at = info
                    .location()
                    .map(|l| format!(" at {}:{}", l.file(), l.line()))
                    .unwrap_or_default();
                let payload = info.payload();
                let msg = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "(no message)".into());
                LAST_PANIC.with(|p| *p.borrow_mut() = Some(format!("panic{at}: {msg}")));
            } else {
                default(info);
            }
        }));
    });
}

/// Runs `f` with panics caught and described.
fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    IN_CASE.with(|c| c.set(true));
    let r = catch_unwind(AssertUnwindSafe(f));
    IN_CASE.with(|c| c.set(false));
    r.map_err(|_| {
        LAST_PANIC
            .with(|p| p.borrow_mut().take())
            .unwrap_or_else(|| "panic (no message)".into())
    })
}

/// The largest scene rendered (triangles): the generators' cities are only loaded.
const MAX_RENDERED_TRIANGLES: usize = 100_000;

/// Loads the input written in `dir`, and where it loads, validates, plans and (when `render`)
/// renders it. `Err` is a finding.
fn run_in(dir: &Path, case: &Case, render: bool) -> Result<Outcome, String> {
    let entry = dir.join(&case.entry);
    let loaded = guarded(|| scene::load(&entry)).map_err(|p| format!("{p} (while loading)"))?;
    let scene = match loaded {
        Err(e) => {
            let message = e.to_string();
            // Every message names a file of the input (the scene file, an OBJ, an MTL, ...).
            if !message.contains(&*dir.to_string_lossy()) {
                return Err(format!(
                    "the error does not name a file of the input: {message}"
                ));
            }
            return Ok(Outcome::Rejected {
                kind: error_kind(&e),
                message,
            });
        }
        Ok(s) => s,
    };
    let triangles = scene.mesh.len();
    let checked = guarded(move || {
        let mut r = Renderer::new(scene).size(8, 8).spp(1).threads(1);
        let s = r.settings_mut();
        s.max_depth = s.max_depth.min(5);
        s.connections = s.connections.min(4);
        s.pool = s.pool.min(64);
        if let Err(e) = r.validate() {
            return Err(format!(
                "the scene loaded, but Renderer::validate rejects it: {e}"
            ));
        }
        let _plan = RenderPlan::new(r.scene());
        if !render || triangles > MAX_RENDERED_TRIANGLES {
            return Ok(false);
        }
        let image = r
            .render()
            .map_err(|e| format!("the scene loaded and validated, but rendering failed: {e}"))?;
        if let Some((i, p)) = image
            .pixels()
            .iter()
            .enumerate()
            .find(|(_, p)| !p.is_finite())
        {
            return Err(format!("pixel {i} of the 8×8 render is {p} (not finite)"));
        }
        Ok(true)
    })
    .map_err(|p| format!("{p} (after loading: validating, planning or rendering)"))?;
    checked.map(|rendered| Outcome::Loaded { rendered })
}

/// `case` with the whitespace of its OBJ statements changed: indentation before each keyword,
/// a tab after it, CRLF line ends. OBJ separates words by any whitespace, so the scene must load
/// the same.
fn respaced(case: &Case) -> Case {
    let mut c = case.clone();
    for (name, bytes) in &mut c.files {
        if !name.ends_with(".obj") {
            continue;
        }
        let text = String::from_utf8_lossy(bytes).into_owned();
        let mut out = String::with_capacity(text.len() * 2);
        for line in text.lines() {
            out.push_str(" \t");
            match line.trim_start().split_once(' ') {
                Some((keyword, rest)) => {
                    out.push_str(keyword);
                    out.push('\t');
                    out.push_str(rest);
                }
                None => out.push_str(line.trim_start()),
            }
            out.push_str("\r\n");
        }
        *bytes = out.into_bytes();
    }
    c
}

/// Loads `case` as written in `dir` and respaced ([`respaced`]) in a folder beside it, and
/// compares the two scenes: the same triangles, materials and portals.
fn check_respaced(dir: &Path, case: &Case) -> Result<(), String> {
    let other = respaced(case);
    let other_dir = dir.with_extension("respaced");
    write_case(&other_dir, &other);
    let (a, b) = guarded(|| {
        (
            scene::load(&dir.join(&case.entry)),
            scene::load(&other_dir.join(&case.entry)),
        )
    })
    .map_err(|p| format!("{p} (while loading the respaced copy)"))?;
    let _ = std::fs::remove_dir_all(&other_dir);
    let (a, b) = match (a, b) {
        (Ok(a), Ok(b)) => (a, b),
        (Ok(_), Err(e)) => {
            return Err(format!(
                "the input loads, but not with its OBJ statements indented and tab-separated: {e}"
            ))
        }
        (Err(e), _) => return Err(format!("the input loaded once, then failed: {e}")),
    };
    let names =
        |s: &scene::Scene| -> Vec<String> { s.materials.iter().map(|m| m.name.clone()).collect() };
    let differs = if a.mesh.positions != b.mesh.positions {
        Some("triangles")
    } else if a.mesh.material != b.mesh.material || names(&a) != names(&b) {
        Some("materials")
    } else if a.portals.len() != b.portals.len() {
        Some("portals")
    } else {
        None
    };
    match differs {
        Some(what) => Err(format!(
            "indenting and tab-separating the OBJ statements changes the scene's {what} \
             (materials {:?} against {:?}; {} against {} portals)",
            names(&a),
            names(&b),
            a.portals.len(),
            b.portals.len()
        )),
        None => Ok(()),
    }
}

/// [`run_in`], with a refused allocation (one the code recovered from) made a finding; where
/// `respace`, an input that loads must also load the same respaced ([`check_respaced`]).
fn run_checked(dir: &Path, case: &Case, render: bool, respace: bool) -> Result<Outcome, String> {
    REFUSED.with(|r| r.set(0));
    let mut r = run_in(dir, case, render);
    let has_obj = case.files.iter().any(|(n, _)| n.ends_with(".obj"));
    if respace && has_obj && matches!(r, Ok(Outcome::Loaded { .. })) {
        if let Err(e) = check_respaced(dir, case) {
            r = Err(e);
        }
    }
    match REFUSED.with(|r| r.replace(0)) {
        0 => r,
        size => Err(format!(
            "asked for an allocation of {size} bytes (more than {MAX_ALLOCATION}), then went on \
             with {r:?}"
        )),
    }
}

// ---------------------------------------------------------------------------------------------
// Running many

/// Counts of what the inputs did.
#[derive(Debug, Default)]
struct Tally {
    cases: u64,
    loaded: u64,
    rendered: u64,
    rejected: BTreeMap<&'static str, u64>,
    /// Error messages without paths and numbers, counted (`TANDEM_FUZZ_VERBOSE=1` prints the
    /// commonest: which checks the inputs reach).
    messages: BTreeMap<String, (u64, u64)>,
    /// Findings: (input, description), the first few of each distinct description.
    findings: Vec<(u64, String)>,
    distinct: BTreeMap<String, u64>,
}

impl Tally {
    fn add(&mut self, index: u64, r: Result<Outcome, String>) {
        self.cases += 1;
        match r {
            Ok(Outcome::Loaded { rendered }) => {
                self.loaded += 1;
                self.rendered += u64::from(rendered);
            }
            Ok(Outcome::Rejected { kind, message }) => {
                *self.rejected.entry(kind).or_default() += 1;
                let e = self
                    .messages
                    .entry(message_shape(&message))
                    .or_insert((0, index));
                e.0 += 1;
            }
            Err(why) => {
                // Group by the text before any path or number, so that one bug is one line.
                let key: String = why.chars().take(60).collect();
                let n = self.distinct.entry(key).or_default();
                *n += 1;
                if *n <= 3 {
                    self.findings.push((index, why));
                }
            }
        }
    }

    fn merge(&mut self, other: Tally) {
        self.cases += other.cases;
        self.loaded += other.loaded;
        self.rendered += other.rendered;
        for (k, v) in other.rejected {
            *self.rejected.entry(k).or_default() += v;
        }
        for (k, (n, first)) in other.messages {
            let e = self.messages.entry(k).or_insert((0, first));
            e.0 += n;
            e.1 = e.1.min(first);
        }
        for (k, v) in other.distinct {
            *self.distinct.entry(k).or_default() += v;
        }
        self.findings.extend(other.findings);
    }
}

/// A message with the folder, digits and quoted text taken out, cut short.
fn message_shape(message: &str) -> String {
    // The TOML parser's message ends with what was wrong.
    let message = match message.lines().last() {
        Some(last) if message.contains("TOML parse error") => last,
        _ => message,
    };
    let after_path = message.rsplit(".toml").next().unwrap_or(message);
    let after_path = after_path.rsplit(".obj").next().unwrap_or(after_path);
    let mut out = String::new();
    let mut quoted = false;
    for c in after_path.chars() {
        match c {
            '`' | '"' => {
                quoted = !quoted;
                out.push('…');
            }
            _ if quoted => {}
            c if c.is_ascii_digit() => {
                if !out.ends_with('#') {
                    out.push('#');
                }
            }
            c => out.push(c),
        }
        if out.chars().count() >= 70 || c == '\n' {
            break;
        }
    }
    out
}

/// Which input each worker runs and since when, for the watchdog.
type Slots = Mutex<Vec<Option<(u64, Instant)>>>;

/// The corpus entries that load: the bases of the generator's damaged copies.
fn corpus_cases() -> Vec<Case> {
    corpus()
        .into_iter()
        .filter(|(_, _, meta)| meta.get("expect").is_some_and(|e| e == "ok"))
        .map(|(_, c, _)| c)
        .collect()
}

/// Runs inputs `0..config.cases` on `config.threads` workers and returns the tally (findings
/// written to [`failure_dir`]).
fn fuzz(config: &Config) -> Tally {
    install_panic_hook();
    SEED.store(config.seed, Ordering::Relaxed);
    let seeds = Arc::new(corpus_cases());
    let scratch = Scratch(scratch_root());
    let slots: Arc<Slots> = Arc::new(Mutex::new(vec![None; config.threads]));
    let done = Arc::new(AtomicBool::new(false));
    let watchdog = {
        let (slots, done, seeds) = (Arc::clone(&slots), Arc::clone(&done), Arc::clone(&seeds));
        let (seed, timeout) = (config.seed, config.timeout);
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(200));
                let late = slots
                    .lock()
                    .unwrap()
                    .iter()
                    .flatten()
                    .find(|(_, t)| t.elapsed() > timeout)
                    .copied();
                if let Some((index, t)) = late {
                    let case = fuzz_gen::case(seed, index, &seeds);
                    let why = format!(
                        "timeout: still running after {:.1} s",
                        t.elapsed().as_secs_f64()
                    );
                    let kept = keep_failure(&format!("seed-{seed}-case-{index}"), &case, &why);
                    eprintln!(
                        "fuzz_loaders: FINDING: input {index} of seed {seed}: {why}; written to {}",
                        kept.display()
                    );
                    std::process::exit(101);
                }
            }
        })
    };
    let start = Instant::now();
    let progress = AtomicU64::new(0);
    let tally = std::thread::scope(|s| {
        let workers: Vec<_> = (0..config.threads)
            .map(|w| {
                let (slots, seeds, progress) = (&slots, &seeds, &progress);
                let dir = scratch.0.join(format!("w{w}"));
                std::thread::Builder::new()
                    .name(format!("fuzz-{w}"))
                    .stack_size(8 << 20)
                    .spawn_scoped(s, move || {
                        let mut tally = Tally::default();
                        let mut index = w as u64;
                        while index < config.cases {
                            let case = fuzz_gen::case(config.seed, index, seeds);
                            // `checked_rem`: 0 renders none (and `is_multiple_of` is newer than
                            // the rust-version).
                            let render = index.checked_rem(config.render_every) == Some(0);
                            slots.lock().unwrap()[w] = Some((index, Instant::now()));
                            CURRENT.with(|c| c.set(index));
                            write_case(&dir, &case);
                            let respace = index % 4 == 1;
                            let r = run_checked(&dir, &case, render, respace);
                            CURRENT.with(|c| c.set(u64::MAX));
                            slots.lock().unwrap()[w] = None;
                            if let Err(why) = &r {
                                let kept = keep_failure(
                                    &format!("seed-{}-case-{index}", config.seed),
                                    &case,
                                    why,
                                );
                                eprintln!(
                                    "fuzz_loaders: FINDING: input {index}: {why}\n  written to {}",
                                    kept.display()
                                );
                            }
                            tally.add(index, r);
                            let n = progress.fetch_add(1, Ordering::Relaxed) + 1;
                            if n % 100_000 == 0 {
                                eprintln!(
                                    "fuzz_loaders: {n} inputs in {:.0} s",
                                    start.elapsed().as_secs_f64()
                                );
                            }
                            index += config.threads as u64;
                        }
                        tally
                    })
                    .expect("spawn a fuzz worker")
            })
            .collect();
        let mut total = Tally::default();
        for w in workers {
            total.merge(w.join().expect("a fuzz worker died"));
        }
        total
    });
    done.store(true, Ordering::Relaxed);
    let _ = watchdog.join();
    let secs = start.elapsed().as_secs_f64();
    eprintln!(
        "fuzz_loaders: seed {}: {} inputs in {secs:.1} s on {} threads ({:.0} per second): {} loaded \
         ({} rendered at 8×8, 1 spp), rejected {:?}, {} findings ({} distinct)",
        config.seed,
        tally.cases,
        config.threads,
        tally.cases as f64 / secs.max(1e-9),
        tally.loaded,
        tally.rendered,
        tally.rejected,
        tally.distinct.values().sum::<u64>(),
        tally.distinct.len()
    );
    if std::env::var("TANDEM_FUZZ_VERBOSE").is_ok_and(|v| v == "1") {
        let mut common: Vec<_> = tally.messages.iter().collect();
        common.sort_by_key(|m| std::cmp::Reverse(m.1 .0));
        for (m, (n, first)) in common.iter().take(60) {
            eprintln!("{n:>8}  {m}  (first: input {first})");
        }
    }
    tally
}

fn assert_no_findings(tally: &Tally) {
    if tally.findings.is_empty() {
        return;
    }
    let mut text = String::new();
    for (k, n) in &tally.distinct {
        text.push_str(&format!("  {n} × {k}...\n"));
    }
    for (i, why) in &tally.findings {
        text.push_str(&format!("  input {i}: {why}\n"));
    }
    panic!(
        "the loaders misbehaved on {} inputs (written to {}):\n{text}",
        tally.distinct.values().sum::<u64>(),
        failure_dir().display()
    );
}

/// `TANDEM_FUZZ_CASE=N`: runs input `N` alone (rendering it), keeps its files, and says what
/// it did. Returns whether it was asked for.
fn replay_one() -> bool {
    let Ok(v) = std::env::var("TANDEM_FUZZ_CASE") else {
        return false;
    };
    install_panic_hook();
    let index: u64 = v
        .trim()
        .parse()
        .expect("TANDEM_FUZZ_CASE is an input index");
    let seed = env_u64("TANDEM_FUZZ_SEED", DEFAULT_SEED);
    SEED.store(seed, Ordering::Relaxed);
    let case = fuzz_gen::case(seed, index, &corpus_cases());
    let scratch = Scratch(scratch_root());
    let dir = scratch.0.join("replay");
    write_case(&dir, &case);
    CURRENT.with(|c| c.set(index));
    let r = run_checked(&dir, &case, true, true);
    let kept = keep_failure(
        &format!("seed-{seed}-case-{index}"),
        &case,
        &format!("{r:?}"),
    );
    eprintln!(
        "input {index} of seed {seed}: {r:?}\n  files in {}",
        kept.display()
    );
    assert!(r.is_ok(), "input {index}: {}", r.unwrap_err());
    true
}

// ---------------------------------------------------------------------------------------------
// The tests

/// Every corpus entry has the outcome its `case.txt` records: `expect = ok` (loads, validates
/// and renders) or `expect = error` with `kind` and a `needle` the message must hold.
#[test]
fn corpus_replays_with_the_recorded_outcomes() {
    install_panic_hook();
    let entries = corpus();
    assert!(
        entries.len() >= 10,
        "the corpus {} has {} entries; it should have its seeds",
        corpus_dir().display(),
        entries.len()
    );
    let scratch = Scratch(scratch_root().with_extension("corpus"));
    let mut failures = Vec::new();
    for (name, case, meta) in &entries {
        let dir = scratch.0.join(name);
        write_case(&dir, case);
        let r = run_checked(&dir, case, true, true);
        let expect = meta.get("expect").map(String::as_str).unwrap_or("");
        let ok = match (&r, expect) {
            (Ok(Outcome::Loaded { rendered: true }), "ok") => true,
            (Ok(Outcome::Rejected { kind, message }), "error") => {
                meta.get("kind").is_none_or(|k| k == kind)
                    && meta
                        .get("needle")
                        .is_none_or(|n| message.contains(n.as_str()))
            }
            _ => false,
        };
        eprintln!("[{name}] {r:?}");
        if !ok {
            failures.push(format!("{name}: expected {meta:?}, got {r:?}"));
        }
    }
    assert!(
        failures.is_empty(),
        "corpus entries changed outcome:\n{}",
        failures.join("\n")
    );
}

/// The CI run: a few thousand generated inputs with the fixed seed, every one loaded and every
/// loaded scene rendered at 8×8.
#[test]
fn fuzz_loaders_ci() {
    if replay_one() {
        return;
    }
    let tally = fuzz(&Config::from_env(3_000, 1));
    assert_no_findings(&tally);
    // The generator must reach past the parsers: a share of inputs loads and renders, and every
    // kind of error occurs. (Guards against a generator that only makes syntax errors.)
    assert!(
        tally.rendered * 20 > tally.cases,
        "only {} of {} inputs rendered",
        tally.rendered,
        tally.cases
    );
    for kind in ["io", "obj", "mtl", "scene-file", "invalid", "empty"] {
        assert!(
            tally.rejected.get(kind).copied().unwrap_or(0) > 0 || tally.cases < 1000,
            "no input was rejected as {kind}: {:?}",
            tally.rejected
        );
    }
}

/// The long run (see `docs/accuracy.md`): a million inputs, each loaded, validated and planned;
/// those whose index is a multiple of 100 also rendered where they load.
#[test]
#[ignore = "a million inputs: run on purpose (docs/accuracy.md, Loader fuzzing)"]
fn fuzz_loaders_million() {
    let tally = fuzz(&Config::from_env(1_000_000, 100));
    assert_no_findings(&tally);
}
