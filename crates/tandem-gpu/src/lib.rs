//! # tandem-gpu
//!
//! The wgpu ray tracer behind Tandem's hybrid mode. It traverses the triangles of the CPU tracer
//! ([`tandem::accel::Bvh`]) in one of two node layouts ([`GpuLayout`]): the same obvhs CWBVH8
//! nodes the CPU keeps, or a binary BVH with both children's boxes in each 64-byte node (see
//! [`bvh2`]). The scene is uploaded once, split over several storage bindings where one binding
//! is too small, and [`RayBatch`]es are answered through the [`Tracer`] interface: nothing else in
//! the renderer knows a GPU exists.
//!
//! A driver thread owns the device and a ring of slots (see [`driver`]); worker threads talk to it
//! through [`Tracer::queue`]. If the device is lost or a submission fails mid-render, every batch
//! not yet answered is traced on the CPU by the worker that sent it, and [`GpuTracer::fell_back`]
//! says so.
//!
//! ```no_run
//! use std::sync::Arc;
//! use tandem::accel::{Bvh, BvhKind};
//! use tandem::tracer::{RayBatch, Tracer};
//! use tandem_gpu::{GpuOptions, GpuTracer};
//! # let triangles: Vec<[glam::Vec3; 3]> = vec![];
//! let bvh = Arc::new(Bvh::build(&triangles, BvhKind::Cwbvh));
//! let gpu = GpuTracer::new(bvh, GpuOptions::default())?;
//! let mut batch = RayBatch::default();
//! gpu.trace(&mut batch);
//! # Ok::<(), tandem_gpu::GpuError>(())
//! ```

pub mod agreement;
pub mod bvh2;
pub mod driver;
pub mod layout;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender};
use tandem::accel::Bvh;
use tandem::geometry::Hit;
use tandem::tracer::{RayBatch, TraceQueue, Tracer};

pub use wgpu::AdapterInfo;

/// Default rays per slot (closest and shadow together), chosen by measurement (docs/hybrid.md).
pub const DEFAULT_BATCH_SIZE: usize = 1 << 16;

/// Default number of slots in the ring, chosen by measurement (docs/hybrid.md).
pub const DEFAULT_SLOTS: usize = 3;

/// The node layout the GPU kernels traverse.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum GpuLayout {
    /// obvhs's compressed wide BVH8 (80-byte nodes with quantised child boxes), uploaded as the
    /// CPU's [`Bvh`] keeps it; the traversal is a port of obvhs's with the CPU's Wide8 box test
    /// (interval from `tmin`, planes by the direction's sign bit, robust exit).
    #[default]
    Cwbvh,
    /// A binary BVH (obvhs `Bvh2`, built as for [`tandem::accel::BvhKind::Bvh2`]) in 64-byte
    /// nodes holding both children's exact boxes ([`layout::Bvh2Node`]); built when the tracer
    /// starts.
    Bvh2,
}

impl GpuLayout {
    /// Both layouts, default first.
    pub const ALL: [GpuLayout; 2] = [GpuLayout::Cwbvh, GpuLayout::Bvh2];

    /// The name the command lines use (`cwbvh`, `bvh2`).
    pub fn name(self) -> &'static str {
        match self {
            GpuLayout::Cwbvh => "cwbvh",
            GpuLayout::Bvh2 => "bvh2",
        }
    }
}

impl std::fmt::Display for GpuLayout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for GpuLayout {
    type Err = String;
    fn from_str(s: &str) -> Result<GpuLayout, String> {
        match s {
            "cwbvh" => Ok(GpuLayout::Cwbvh),
            "bvh2" => Ok(GpuLayout::Bvh2),
            _ => Err(format!("unknown GPU layout {s:?}: expected cwbvh or bvh2")),
        }
    }
}

/// How the GPU tracer is set up.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuOptions {
    /// Use the first adapter whose name contains this (case-insensitive); `None` picks the first
    /// hardware adapter (discrete before integrated), or a software one if allowed.
    pub adapter: Option<String>,
    /// Rays per slot (closest and shadow together); larger batches are split into chunks.
    pub batch_size: usize,
    /// Slots in the ring (at least 2 for overlap; 1 is allowed for measurement).
    pub slots: usize,
    /// Whether a software adapter (lavapipe, `DeviceType::Cpu`) may be used.
    pub allow_software: bool,
    /// The node layout the kernels traverse.
    pub layout: GpuLayout,
    /// Caps the bytes of one scene storage binding (nodes or triangles) below the device's
    /// `max_storage_buffer_binding_size` and `max_buffer_size`, so that the splitting of large
    /// scenes over several bindings can be tested (and measured) on any device. `None`: the
    /// device's limits. Slot buffers (rays, results) are not affected.
    pub max_binding_bytes: Option<u64>,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            adapter: None,
            batch_size: DEFAULT_BATCH_SIZE,
            slots: DEFAULT_SLOTS,
            allow_software: false,
            layout: GpuLayout::default(),
            max_binding_bytes: None,
        }
    }
}

/// Why the GPU tracer could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter matched.
    #[error("no GPU adapter{}; adapters present: [{}]", wanted.as_ref().map(|w| format!(" matching {w:?}")).unwrap_or_default(), available.join(", "))]
    NoAdapter {
        /// The name substring asked for, if any.
        wanted: Option<String>,
        /// Names of the adapters wgpu found.
        available: Vec<String>,
    },
    /// Only a software adapter matched and `allow_software` is off.
    #[error("adapter {name:?} is a software implementation ({device_type:?}); set allow_software to use it")]
    SoftwareOnly {
        /// The adapter's name.
        name: String,
        /// Its device type.
        device_type: wgpu::DeviceType,
    },
    /// The adapter refused a device.
    #[error("requesting a device from adapter {adapter:?} failed: {message}")]
    Device {
        /// The adapter's name.
        adapter: String,
        /// wgpu's message.
        message: String,
    },
    /// Something is larger than a device limit (or the `max_binding_bytes` cap) allows.
    #[error("{what} needs {needed} bytes, more than the limit {limit_name} = {limit} bytes")]
    TooLarge {
        /// What was too large.
        what: String,
        /// Bytes it needs.
        needed: u64,
        /// The limit it exceeds: a wgpu limit's name, or for a scene array split over the most
        /// bindings `4 × ` that of the per-binding cap (a wgpu limit or
        /// `GpuOptions::max_binding_bytes`).
        limit_name: &'static str,
        /// The limit's value on this device (for a split array: the bytes four bindings hold).
        limit: u64,
    },
    /// The scene's arrays need more storage bindings than a shader stage may have.
    #[error(
        "the scene needs {needed} storage bindings ({nodes} for nodes, {tris} for triangles, 2 for \
         a slot), more than the device limit max_storage_buffers_per_shader_stage = {limit}"
    )]
    TooManyBindings {
        /// Bindings needed in all.
        needed: u32,
        /// Of those, for the node array.
        nodes: usize,
        /// Of those, for the triangle array.
        tris: usize,
        /// The device's limit.
        limit: u32,
    },
    /// The layout cannot address this many nodes or triangles.
    #[error("the {layout} layout can address at most {max} {what}; this scene has {count}")]
    Unaddressable {
        /// The layout.
        layout: GpuLayout,
        /// "nodes" or "triangles".
        what: &'static str,
        /// How many the scene has.
        count: usize,
        /// How many the layout can address.
        max: usize,
    },
    /// The BVH is deeper than the kernel's traversal stack.
    #[error("BVH depth {depth} exceeds the GPU traversal stack of {max} entries")]
    TooDeep {
        /// Depth of the BVH.
        depth: usize,
        /// Stack entries per thread.
        max: usize,
    },
    /// Options out of range.
    #[error("invalid GPU options: {0}")]
    Options(String),
    /// wgpu reported an error while setting up.
    #[error("wgpu error while {stage}: {message}")]
    Wgpu {
        /// What was being done.
        stage: &'static str,
        /// wgpu's message.
        message: String,
    },
}

/// What was uploaded: the layout, its sizes and how the arrays were split over bindings.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneInfo {
    /// The node layout.
    pub layout: GpuLayout,
    /// Nodes uploaded.
    pub nodes: usize,
    /// Bytes per node.
    pub node_bytes: usize,
    /// Triangles uploaded (in BVH order; pre-split presets repeat some in the CWBVH layout).
    pub triangles: usize,
    /// Bytes per triangle.
    pub triangle_bytes: usize,
    /// Storage bindings the nodes are split over.
    pub node_bindings: usize,
    /// Storage bindings the triangles are split over.
    pub triangle_bindings: usize,
    /// Depth of the hierarchy as the kernel walks it (root = 1).
    pub depth: usize,
    /// Time spent building the layout on the CPU (for the CWBVH, the [`Bvh`]'s conversion on
    /// first request; about zero when the `Bvh` was built as `BvhKind::Cwbvh`).
    pub build: Duration,
}

impl SceneInfo {
    /// Bytes of the scene on the device (nodes and triangles).
    pub fn bytes(&self) -> usize {
        self.nodes * self.node_bytes + self.triangles * self.triangle_bytes
    }
}

/// A snapshot of what the GPU tracer did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GpuStats {
    /// Batches answered (by the GPU or, after a failure, the CPU fallback).
    pub batches: u64,
    /// Submissions (chunks of at most `batch_size` rays).
    pub submissions: u64,
    /// Closest-hit rays traced on the GPU.
    pub closest_rays: u64,
    /// Occlusion rays traced on the GPU.
    pub shadow_rays: u64,
    /// Bytes written to the device (rays and parameters).
    pub bytes_up: u64,
    /// Bytes read back (hits, occlusion answers and timestamps).
    pub bytes_down: u64,
    /// Time the device had at least one submission outstanding (submit to completion, merged).
    pub busy: Duration,
    /// Kernel time by timestamp queries, when the adapter supports them.
    pub kernel: Option<Duration>,
    /// Time the driver thread spent blocked waiting for a submission.
    pub wait: Duration,
    /// Time spent copying results out of mapped memory.
    pub copy_out: Duration,
    /// Batches traced on the CPU because the GPU failed.
    pub fell_back_batches: u64,
}

/// Counters the driver thread and the queues update.
#[derive(Default)]
pub(crate) struct Counters {
    pub batches: AtomicU64,
    pub submissions: AtomicU64,
    pub closest_rays: AtomicU64,
    pub shadow_rays: AtomicU64,
    pub bytes_up: AtomicU64,
    pub bytes_down: AtomicU64,
    pub busy_ns: AtomicU64,
    pub kernel_ns: AtomicU64,
    pub wait_ns: AtomicU64,
    pub copy_ns: AtomicU64,
    pub fell_back: AtomicU64,
}

/// State shared by the tracer, its queues and the driver thread.
pub(crate) struct Shared {
    pub bvh: Arc<Bvh>,
    pub counters: Counters,
    /// Set once the device is lost or a submission failed; never cleared.
    pub failed: AtomicBool,
    /// What went wrong first.
    pub failure: Mutex<Option<String>>,
    pub timestamps: bool,
}

impl Shared {
    pub(crate) fn fail(&self, why: String) {
        if let Ok(mut f) = self.failure.lock() {
            f.get_or_insert(why);
        }
        self.failed.store(true, Ordering::SeqCst);
    }
}

/// The adapters wgpu finds on this machine (all backends compiled in), software ones included.
pub fn adapters() -> Vec<AdapterInfo> {
    let instance = driver::instance();
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
        .iter()
        .map(|a| a.get_info())
        .collect()
}

/// Whether `info` describes a software implementation (lavapipe, SwiftShader, WARP).
pub fn is_software(info: &AdapterInfo) -> bool {
    info.device_type == wgpu::DeviceType::Cpu
}

/// Whether a hardware (non-software) adapter exists: what `--mode auto` asks.
pub fn hardware_adapter_available() -> bool {
    adapters().iter().any(|a| !is_software(a))
}

/// Which tracer a render uses: what `--mode cpu|hybrid|auto` selects.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mode {
    /// The CPU BVH only.
    Cpu,
    /// The GPU tracer; failing to set it up is an error.
    Hybrid,
    /// The GPU tracer when a hardware adapter (matching `--adapter`, if given) exists, else CPU.
    #[default]
    Auto,
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Mode, String> {
        match s {
            "cpu" => Ok(Mode::Cpu),
            "hybrid" => Ok(Mode::Hybrid),
            "auto" => Ok(Mode::Auto),
            _ => Err(format!("unknown mode {s:?}: expected cpu, hybrid or auto")),
        }
    }
}

impl Mode {
    /// Whether this mode traces on the GPU with `options` on this machine. `Auto` asks for a
    /// hardware adapter whose name contains `options.adapter` (any, if `None`); software adapters
    /// count only with `allow_software`.
    pub fn uses_gpu(self, options: &GpuOptions) -> bool {
        match self {
            Mode::Cpu => false,
            Mode::Hybrid => true,
            Mode::Auto => adapters().iter().any(|a| {
                (options.allow_software || !is_software(a))
                    && options
                        .adapter
                        .as_ref()
                        .is_none_or(|w| a.name.to_lowercase().contains(&w.to_lowercase()))
            }),
        }
    }
}

/// The GPU tracer: a driver thread owning a wgpu device with the scene uploaded.
pub struct GpuTracer {
    shared: Arc<Shared>,
    jobs: Option<Sender<driver::Job>>,
    thread: Option<JoinHandle<()>>,
    info: AdapterInfo,
    device: wgpu::Device,
    options: GpuOptions,
    scene: SceneInfo,
}

impl GpuTracer {
    /// Picks an adapter, creates the device, uploads `bvh`'s nodes and triangles and starts the
    /// driver thread. The BVH is kept for the CPU fallback.
    pub fn new(bvh: Arc<Bvh>, options: GpuOptions) -> Result<GpuTracer, GpuError> {
        if options.batch_size == 0 {
            return Err(GpuError::Options("batch_size must be at least 1".into()));
        }
        if options.slots == 0 {
            return Err(GpuError::Options("slots must be at least 1".into()));
        }
        let ctx = driver::Context::new(&bvh, &options)?;
        let info = ctx.info.clone();
        let scene = ctx.scene_info.clone();
        let device = ctx.device.clone();
        let shared = Arc::new(Shared {
            bvh,
            counters: Counters::default(),
            failed: AtomicBool::new(false),
            failure: Mutex::new(None),
            timestamps: ctx.timestamps,
        });
        {
            let s = shared.clone();
            device.on_uncaptured_error(Arc::new(move |e| s.fail(format!("wgpu error: {e}"))));
            let s = shared.clone();
            device.set_device_lost_callback(move |reason, msg| {
                s.fail(format!("device lost ({reason:?}): {msg}"))
            });
        }
        let (tx, rx) = crossbeam_channel::unbounded();
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("tandem-gpu-driver".into())
            .spawn(move || driver::run(ctx, s, rx))
            .map_err(|e| GpuError::Wgpu {
                stage: "starting the driver thread",
                message: e.to_string(),
            })?;
        Ok(GpuTracer {
            shared,
            jobs: Some(tx),
            thread: Some(thread),
            info,
            device,
            options,
            scene,
        })
    }

    /// What was uploaded: layout, node and triangle counts and sizes, bindings.
    pub fn scene(&self) -> &SceneInfo {
        &self.scene
    }

    /// The adapter in use.
    pub fn adapter_info(&self) -> &AdapterInfo {
        &self.info
    }

    /// The options it was created with.
    pub fn options(&self) -> &GpuOptions {
        &self.options
    }

    /// Whether timestamp queries time the kernels ([`GpuStats::kernel`]).
    pub fn has_timestamps(&self) -> bool {
        self.shared.timestamps
    }

    /// Whether the GPU failed and batches have been (or will be) traced on the CPU instead.
    pub fn fell_back(&self) -> bool {
        self.shared.failed.load(Ordering::SeqCst)
    }

    /// What made the tracer fall back, if it did.
    pub fn failure(&self) -> Option<String> {
        self.shared.failure.lock().ok().and_then(|f| f.clone())
    }

    /// A snapshot of the counters.
    pub fn stats(&self) -> GpuStats {
        let c = &self.shared.counters;
        let ld = |a: &AtomicU64| a.load(Ordering::Relaxed);
        GpuStats {
            batches: ld(&c.batches),
            submissions: ld(&c.submissions),
            closest_rays: ld(&c.closest_rays),
            shadow_rays: ld(&c.shadow_rays),
            bytes_up: ld(&c.bytes_up),
            bytes_down: ld(&c.bytes_down),
            busy: Duration::from_nanos(ld(&c.busy_ns)),
            kernel: self
                .shared
                .timestamps
                .then(|| Duration::from_nanos(ld(&c.kernel_ns))),
            wait: Duration::from_nanos(ld(&c.wait_ns)),
            copy_out: Duration::from_nanos(ld(&c.copy_ns)),
            fell_back_batches: ld(&c.fell_back),
        }
    }

    /// Destroys the device as a driver reset would, so that tests and drills can check that the
    /// render goes on on the CPU and loses no batch.
    pub fn simulate_device_loss(&self) {
        self.device.destroy();
    }
}

impl Drop for GpuTracer {
    fn drop(&mut self) {
        self.jobs.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Traces `batch` on the CPU with `bvh` (the fallback path).
fn trace_on_cpu(bvh: &Bvh, batch: &mut RayBatch) {
    batch.hits.resize(batch.closest.len(), Hit::MISS);
    batch.occluded.resize(batch.shadow.len(), 0);
    bvh.intersect_batch(&batch.closest, &mut batch.hits);
    bvh.occluded_batch(&batch.shadow, &mut batch.occluded);
}

impl Tracer for GpuTracer {
    fn name(&self) -> String {
        format!(
            "gpu: {} ({:?}, {})",
            self.info.name, self.info.backend, self.scene.layout
        )
    }

    fn trace(&self, batch: &mut RayBatch) {
        let mut q = self.queue();
        q.submit(0, std::mem::take(batch));
        if let Some((_, b)) = q.receive() {
            *batch = b;
        }
    }

    fn queue(&self) -> Box<dyn TraceQueue + '_> {
        let (reply_tx, reply_rx) = crossbeam_channel::unbounded();
        Box::new(GpuQueue {
            shared: &self.shared,
            jobs: self.jobs.clone(),
            reply_tx,
            reply_rx,
            in_flight: 0,
        })
    }
}

/// One worker's queue to the driver thread; replies come back on its own channel, in order.
struct GpuQueue<'a> {
    shared: &'a Shared,
    jobs: Option<Sender<driver::Job>>,
    reply_tx: Sender<driver::Reply>,
    reply_rx: Receiver<driver::Reply>,
    in_flight: usize,
}

impl TraceQueue for GpuQueue<'_> {
    fn submit(&mut self, tag: usize, batch: RayBatch) {
        self.in_flight += 1;
        let job = driver::Job {
            tag,
            batch,
            reply: self.reply_tx.clone(),
        };
        let job = match &self.jobs {
            Some(tx) => match tx.send(job) {
                Ok(()) => return,
                Err(e) => e.0,
            },
            None => job,
        };
        // The driver thread is gone: answer on the CPU, in order.
        self.shared.fail("the GPU driver thread stopped".into());
        let _ = self.reply_tx.send(driver::Reply {
            tag: job.tag,
            batch: job.batch,
            traced: false,
        });
    }

    fn receive(&mut self) -> Option<(usize, RayBatch)> {
        if self.in_flight == 0 {
            return None;
        }
        // The queue holds a sender of its own channel, so this only fails if it was dropped.
        let mut reply = self.reply_rx.recv().ok()?;
        self.in_flight -= 1;
        if !reply.traced {
            trace_on_cpu(&self.shared.bvh, &mut reply.batch);
            let c = &self.shared.counters;
            c.fell_back.fetch_add(1, Ordering::Relaxed);
            c.batches.fetch_add(1, Ordering::Relaxed);
        }
        Some((reply.tag, reply.batch))
    }

    fn in_flight(&self) -> usize {
        self.in_flight
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse() {
        assert_eq!("cpu".parse::<Mode>(), Ok(Mode::Cpu));
        assert_eq!("hybrid".parse::<Mode>(), Ok(Mode::Hybrid));
        assert_eq!("auto".parse::<Mode>(), Ok(Mode::Auto));
        assert!("gpu".parse::<Mode>().is_err());
        assert!(!Mode::Cpu.uses_gpu(&GpuOptions::default()));
        assert!(Mode::Hybrid.uses_gpu(&GpuOptions::default()));
    }

    #[test]
    fn layouts_parse() {
        for l in GpuLayout::ALL {
            assert_eq!(l.name().parse::<GpuLayout>(), Ok(l));
        }
        assert!("bvh4".parse::<GpuLayout>().is_err());
        assert_eq!(GpuLayout::default(), GpuLayout::Cwbvh);
    }

    #[test]
    fn bad_options_are_errors() {
        let bvh = Arc::new(Bvh::build(&[], tandem::accel::BvhKind::Cwbvh));
        let zero_batch = GpuOptions {
            batch_size: 0,
            ..Default::default()
        };
        assert!(matches!(
            GpuTracer::new(bvh.clone(), zero_batch),
            Err(GpuError::Options(_))
        ));
        let zero_slots = GpuOptions {
            slots: 0,
            ..Default::default()
        };
        assert!(matches!(
            GpuTracer::new(bvh, zero_slots),
            Err(GpuError::Options(_))
        ));
    }
}
