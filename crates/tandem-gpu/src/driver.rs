//! The GPU driver thread and its ring of slots.
//!
//! One thread owns the wgpu device. Worker queues send it [`Job`]s (a batch and the channel to
//! answer on); it splits each into chunks of at most `batch_size` rays, and for each chunk takes a
//! free slot (packing in the pieces of every job waiting, up to `batch_size` rays) and, with that
//! slot's own buffers:
//!
//! 1. writes the rays (closest-hit rays first, then occlusion rays) and a [`Params`] record
//!    (`queue.write_buffer`),
//! 2. dispatches the closest-hit and the occlusion kernel in one compute pass,
//! 3. copies the results into the slot's read-back buffer, asks for the mapping at submit
//!    (`map_buffer_on_submit`) and submits.
//!
//! While slots are free and work is waiting it keeps submitting; then it blocks in
//! `device.poll(Wait { submission_index: oldest })` (it never spins), copies the oldest slot's
//! results into its batch, unmaps, and frees the slot. A batch goes back to its worker when all its
//! chunks are in. Buffers are made once, at start; nothing is allocated per batch on this side.
//!
//! On a lost device or a failed submission the thread stops using the GPU and returns every
//! unanswered batch marked untraced; the worker's queue traces it on the CPU.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use std::time::Instant;

use crossbeam_channel::{Receiver, Sender, TryRecvError};
use tandem::accel::Bvh;
use tandem::geometry::{Hit, Ray};
use tandem::tracer::RayBatch;
use wgpu::util::DeviceExt;

use crate::layout::{
    shader_source, Bvh2Node, GpuTriangle, Params, Split, BVH2_REF_INDEX, BVH2_STACK_SIZE,
    MAX_SCENE_BINDINGS, STACK_SIZE, WORKGROUP_SIZE,
};
use crate::{is_software, GpuError, GpuLayout, GpuOptions, SceneInfo, Shared};

/// A batch on its way to the driver thread.
pub struct Job {
    /// The worker's tag, returned with the batch.
    pub tag: usize,
    /// The queries.
    pub batch: RayBatch,
    /// Where to send it back.
    pub reply: Sender<Reply>,
}

/// A batch on its way back.
pub struct Reply {
    /// The worker's tag.
    pub tag: usize,
    /// The batch, with `hits` and `occluded` filled when `traced`.
    pub batch: RayBatch,
    /// False when the GPU failed: the receiver must trace the batch itself.
    pub traced: bool,
}

/// The wgpu instance Tandem uses: every compiled-in backend, flags from the environment.
///
/// Probes quietly: see [`quiet_device_select`].
pub(crate) fn instance() -> wgpu::Instance {
    quiet_device_select();
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

/// Keeps Mesa's device-select Vulkan layer from printing `error: XDG_RUNTIME_DIR is invalid or
/// not set in the environment.` on every instance (twice per `--mode auto` run, thirty times
/// in a test run). wgpu enables `VK_KHR_wayland_surface` wherever the driver offers it, and the
/// layer then asks libwayland for a compositor to learn the default GPU; without a runtime
/// folder there is no compositor to reach, so the attempt can only fail, loudly. Where
/// `XDG_RUNTIME_DIR` is unset or not an absolute path, this sets `NODEVICE_SELECT=1` (the
/// layer's own switch) once, before the first instance: the layer only reorders adapters, and
/// Tandem chooses its adapter by its own rule. A `NODEVICE_SELECT` already set is left alone.
fn quiet_device_select() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let runtime_dir = std::env::var_os("XDG_RUNTIME_DIR");
        let usable = runtime_dir.is_some_and(|d| std::path::Path::new(&d).is_absolute());
        if !usable && std::env::var_os("NODEVICE_SELECT").is_none() {
            // Set before any Vulkan instance exists (every instance is made here, after this
            // `Once`), so no Vulkan loader code reads the environment meanwhile.
            std::env::set_var("NODEVICE_SELECT", "1");
        }
    });
}

/// One slot of the ring: its own ray, result and read-back buffers.
struct Slot {
    rays: wgpu::Buffer,
    results: wgpu::Buffer,
    readback: wgpu::Buffer,
    params: wgpu::Buffer,
    bind: wgpu::BindGroup,
    queries: Option<(wgpu::QuerySet, wgpu::Buffer)>,
    /// 0 pending, 1 mapped, 2 mapping failed.
    mapped: Arc<AtomicU8>,
}

/// The device with the scene uploaded and the slots made: everything the driver thread owns.
pub(crate) struct Context {
    pub info: wgpu::AdapterInfo,
    pub device: wgpu::Device,
    queue: wgpu::Queue,
    closest: wgpu::ComputePipeline,
    occlusion: wgpu::ComputePipeline,
    scene: wgpu::BindGroup,
    slots: Vec<Slot>,
    node_count: u32,
    pub scene_info: SceneInfo,
    capacity: usize,
    pub timestamps: bool,
    timestamp_period_ns: f64,
    max_workgroups: u32,
}

/// Depth of the CWBVH (root = 1), which bounds the traversal stack.
fn bvh_depth(nodes: &[obvhs::cwbvh::node::CwBvhNode]) -> usize {
    if nodes.is_empty() {
        return 0;
    }
    let mut depth = 0;
    let mut todo = vec![(0usize, 1usize)];
    while let Some((n, d)) = todo.pop() {
        depth = depth.max(d);
        let node = &nodes[n];
        for k in 0..node.imask.count_ones() as usize {
            let child = node.child_base_idx as usize + k;
            if child < nodes.len() {
                todo.push((child, d + 1));
            }
        }
    }
    depth
}

fn choose_adapter(options: &GpuOptions) -> Result<wgpu::Adapter, GpuError> {
    let instance = instance();
    let mut all = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let names: Vec<String> = all
        .iter()
        .map(|a| {
            let i = a.get_info();
            format!("{} ({:?}, {:?})", i.name, i.device_type, i.backend)
        })
        .collect();
    if let Some(want) = &options.adapter {
        let w = want.to_lowercase();
        all.retain(|a| a.get_info().name.to_lowercase().contains(&w));
    }
    let rank = |t: wgpu::DeviceType| match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    all.sort_by_key(|a| rank(a.get_info().device_type));
    let Some(first) = all.first() else {
        return Err(GpuError::NoAdapter {
            wanted: options.adapter.clone(),
            available: names,
        });
    };
    let info = first.get_info();
    if is_software(&info) && !options.allow_software {
        return Err(GpuError::SoftwareOnly {
            name: info.name,
            device_type: info.device_type,
        });
    }
    Ok(all.swap_remove(0))
}

fn check_limit(
    what: impl Into<String>,
    needed: u64,
    limit_name: &'static str,
    limit: u64,
) -> Result<(), GpuError> {
    if needed > limit {
        return Err(GpuError::TooLarge {
            what: what.into(),
            needed,
            limit_name,
            limit,
        });
    }
    Ok(())
}

/// The scene's two arrays as they are uploaded, in the chosen layout.
struct SceneArrays<'a> {
    /// Node bytes (at least one node's worth: bindings can't be empty).
    nodes: std::borrow::Cow<'a, [u8]>,
    node_size: usize,
    /// Real nodes (0: no hittable triangle, every ray misses).
    node_count: usize,
    /// Triangles (at least one).
    tris: Vec<GpuTriangle>,
    info: SceneInfo,
}

impl<'a> SceneArrays<'a> {
    fn new(bvh: &'a Bvh, layout: GpuLayout) -> Result<SceneArrays<'a>, GpuError> {
        let (nodes, node_size, node_count, mut tris, depth, max_depth, build) = match layout {
            GpuLayout::Cwbvh => {
                // The `Bvh` builds its CWBVH on this first request unless it is its CPU layout.
                let start = std::time::Instant::now();
                let nodes = bvh.cwbvh_nodes();
                let build = start.elapsed();
                let tris: Vec<GpuTriangle> = bvh
                    .triangles_bvh_order()
                    .iter()
                    .zip(bvh.original_indices())
                    .map(|(t, &i)| GpuTriangle::new(t, i))
                    .collect();
                let count = if tris.is_empty() { 0 } else { nodes.len() };
                let bytes: &[u8] = bytemuck::cast_slice(&nodes[..count]);
                let size = std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>();
                (
                    std::borrow::Cow::Borrowed(bytes),
                    size,
                    count,
                    tris,
                    bvh_depth(nodes),
                    STACK_SIZE,
                    build,
                )
            }
            GpuLayout::Bvh2 => {
                let b = crate::bvh2::build(bvh).map_err(|e| match e {
                    crate::bvh2::Bvh2Error::TooMany { what, count } => GpuError::Unaddressable {
                        layout,
                        what,
                        count,
                        max: BVH2_REF_INDEX as usize,
                    },
                })?;
                let bytes: &[u8] = bytemuck::cast_slice(&b.nodes);
                (
                    std::borrow::Cow::Owned(bytes.to_vec()),
                    std::mem::size_of::<Bvh2Node>(),
                    b.nodes.len(),
                    b.tris,
                    b.depth,
                    BVH2_STACK_SIZE,
                    b.build,
                )
            }
        };
        if depth > max_depth {
            return Err(GpuError::TooDeep {
                depth,
                max: max_depth,
            });
        }
        let info = SceneInfo {
            layout,
            nodes: node_count,
            node_bytes: node_size,
            triangles: if node_count == 0 { 0 } else { tris.len() },
            triangle_bytes: std::mem::size_of::<GpuTriangle>(),
            node_bindings: 1,
            triangle_bindings: 1,
            depth,
            build,
        };
        // Bindings can't be empty: an empty scene gets one zeroed node and triangle, never read
        // (node_count = 0 makes every ray miss).
        let nodes = if node_count == 0 {
            std::borrow::Cow::Owned(vec![0u8; node_size])
        } else {
            nodes
        };
        if node_count == 0 {
            tris = vec![GpuTriangle::default()];
        }
        Ok(SceneArrays {
            nodes,
            node_size,
            node_count,
            tris,
            info,
        })
    }
}

/// How an array of `len` elements of `elem` bytes is spread over bindings of at most
/// `cap.0` bytes (`cap.1` names the limit): one binding if it fits, else up to
/// [`MAX_SCENE_BINDINGS`]; else the error names the limit and the size.
fn split_array(
    what: String,
    len: usize,
    elem: usize,
    cap: (u64, &'static str),
) -> Result<Split, GpuError> {
    let bytes = (len * elem) as u64;
    if bytes <= cap.0 {
        return Ok(Split::ONE);
    }
    let per = (cap.0 / elem as u64) as usize;
    let bindings = if per == 0 {
        usize::MAX
    } else {
        len.div_ceil(per)
    };
    if bindings > MAX_SCENE_BINDINGS {
        return Err(GpuError::TooLarge {
            what: format!("{what}, split over at most {MAX_SCENE_BINDINGS} storage bindings,"),
            needed: bytes,
            limit_name: match cap.1 {
                "max_buffer_size" => "4 × max_buffer_size",
                "max_binding_bytes" => "4 × GpuOptions::max_binding_bytes",
                _ => "4 × max_storage_buffer_binding_size",
            },
            limit: (MAX_SCENE_BINDINGS * per * elem) as u64,
        });
    }
    Ok(Split {
        bindings,
        per_binding: per,
    })
}

impl Context {
    /// Opens the device, checks the scene against its limits, uploads it and makes the slots.
    pub(crate) fn new(bvh: &Bvh, options: &GpuOptions) -> Result<Context, GpuError> {
        let adapter = choose_adapter(options)?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let mut scene = SceneArrays::new(bvh, options.layout)?;

        let binding = limits.max_storage_buffer_binding_size;
        let max_buffer = limits.max_buffer_size;
        // The most bytes one scene binding may hold, and the limit that sets it.
        let mut scene_cap = (binding, "max_storage_buffer_binding_size");
        if max_buffer < scene_cap.0 {
            scene_cap = (max_buffer, "max_buffer_size");
        }
        if let Some(m) = options.max_binding_bytes {
            if m < scene_cap.0 {
                scene_cap = (m, "max_binding_bytes");
            }
        }
        let node_split = split_array(
            format!(
                "the BVH ({} {} nodes of {} B)",
                scene.info.nodes, options.layout, scene.node_size
            ),
            scene.nodes.len() / scene.node_size,
            scene.node_size,
            scene_cap,
        )?;
        let tri_split = split_array(
            format!("the triangles ({} of 48 B)", scene.tris.len()),
            scene.tris.len(),
            std::mem::size_of::<GpuTriangle>(),
            scene_cap,
        )?;
        let storage_needed = (node_split.bindings + tri_split.bindings + 2) as u32;
        if storage_needed > limits.max_storage_buffers_per_shader_stage {
            return Err(GpuError::TooManyBindings {
                needed: storage_needed,
                nodes: node_split.bindings,
                tris: tri_split.bindings,
                limit: limits.max_storage_buffers_per_shader_stage,
            });
        }
        scene.info.node_bindings = node_split.bindings;
        scene.info.triangle_bindings = tri_split.bindings;
        let cap = options.batch_size;
        let ray_bytes = (cap * std::mem::size_of::<Ray>()) as u64;
        let result_bytes = (cap * std::mem::size_of::<Hit>()) as u64;
        for (what, bytes) in [
            (
                format!("a slot's rays (batch_size {cap} × 32 B)"),
                ray_bytes,
            ),
            (
                format!("a slot's results (batch_size {cap} × 16 B)"),
                result_bytes,
            ),
        ] {
            check_limit(
                what.clone(),
                bytes,
                "max_storage_buffer_binding_size",
                binding,
            )?;
            check_limit(what, bytes, "max_buffer_size", max_buffer)?;
        }
        let max_workgroups = limits.max_compute_workgroups_per_dimension;
        let groups = cap.div_ceil(WORKGROUP_SIZE as usize) as u64;
        let grid = max_workgroups as u64 * max_workgroups as u64;
        check_limit(
            format!("a slot's dispatch ({groups} workgroups)"),
            groups,
            "max_compute_workgroups_per_dimension squared",
            grid,
        )?;

        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut features = wgpu::Features::empty();
        if timestamps {
            features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("tandem-gpu"),
            required_features: features,
            required_limits: limits.clone(),
            experimental_features: Default::default(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::Device {
            adapter: info.name.clone(),
            message: e.to_string(),
        })?;

        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let internal = device.push_error_scope(wgpu::ErrorFilter::Internal);

        let source = shader_source(options.layout, node_split, tri_split);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("trace.wgsl"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let scene_bindings = (node_split.bindings + tri_split.bindings) as u32;
        let scene_entries: Vec<_> = (0..scene_bindings).map(|b| storage(b, true)).collect();
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene"),
            entries: &scene_entries,
        });
        let slot_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("slot"),
            entries: &[
                storage(0, true),
                storage(1, false),
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("trace"),
            bind_group_layouts: &[Some(&scene_layout), Some(&slot_layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let closest = pipeline("closest_hit");
        let occlusion = pipeline("occlusion");

        // Scene buffers, uploaded once, one per binding.
        let mut scene_buffers = Vec::new();
        let node_count = scene.nodes.len() / scene.node_size;
        for (k, r) in node_split.ranges(node_count).into_iter().enumerate() {
            let bytes = &scene.nodes[r.start * scene.node_size..r.end * scene.node_size];
            scene_buffers.push(
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(&format!("nodes {k}")),
                    contents: bytes,
                    usage: wgpu::BufferUsages::STORAGE,
                }),
            );
        }
        for (k, r) in tri_split.ranges(scene.tris.len()).into_iter().enumerate() {
            scene_buffers.push(
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(&format!("triangles {k}")),
                    contents: bytemuck::cast_slice(&scene.tris[r]),
                    usage: wgpu::BufferUsages::STORAGE,
                }),
            );
        }
        let entries: Vec<_> = scene_buffers
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let scene_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene"),
            layout: &scene_layout,
            entries: &entries,
        });

        let timestamp_bytes = if timestamps { 16 } else { 0 };
        let slots = (0..options.slots)
            .map(|i| {
                let buf = |label: &str, size: u64, usage| {
                    device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some(label),
                        size,
                        usage,
                        mapped_at_creation: false,
                    })
                };
                use wgpu::BufferUsages as U;
                let rays = buf("slot rays", ray_bytes, U::STORAGE | U::COPY_DST);
                let results = buf("slot results", result_bytes, U::STORAGE | U::COPY_SRC);
                let readback = buf(
                    "slot read-back",
                    result_bytes + timestamp_bytes,
                    U::MAP_READ | U::COPY_DST,
                );
                let params = buf(
                    "slot params",
                    std::mem::size_of::<Params>() as u64,
                    U::UNIFORM | U::COPY_DST,
                );
                let queries = timestamps.then(|| {
                    let set = device.create_query_set(&wgpu::QuerySetDescriptor {
                        label: Some("slot timestamps"),
                        ty: wgpu::QueryType::Timestamp,
                        count: 2,
                    });
                    let resolve = buf("slot timestamp resolve", 16, U::QUERY_RESOLVE | U::COPY_SRC);
                    (set, resolve)
                });
                let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("slot"),
                    layout: &slot_layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: rays.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: results.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 2,
                            resource: params.as_entire_binding(),
                        },
                    ],
                });
                let _ = i;
                Slot {
                    rays,
                    results,
                    readback,
                    params,
                    bind,
                    queries,
                    mapped: Arc::new(AtomicU8::new(0)),
                }
            })
            .collect();

        let errors = [
            pollster::block_on(internal.pop()),
            pollster::block_on(validation.pop()),
            pollster::block_on(oom.pop()),
        ];
        if let Some(e) = errors.into_iter().flatten().next() {
            return Err(GpuError::Wgpu {
                stage: "uploading the scene and creating the pipelines",
                message: e.to_string(),
            });
        }
        let timestamp_period_ns = queue.get_timestamp_period() as f64;
        Ok(Context {
            info,
            device,
            queue,
            closest,
            occlusion,
            scene: scene_group,
            slots,
            node_count: scene.node_count as u32,
            scene_info: scene.info,
            capacity: cap,
            timestamps,
            timestamp_period_ns,
            max_workgroups,
        })
    }

    /// Workgroup grid covering `n` threads.
    fn grid(&self, n: usize) -> (u32, u32) {
        let groups = n.div_ceil(WORKGROUP_SIZE as usize) as u64;
        let max = self.max_workgroups as u64;
        if groups <= max {
            (groups as u32, 1)
        } else {
            (max as u32, groups.div_ceil(max) as u32)
        }
    }
}

/// A job being split into pieces and answered.
struct Active {
    job: Job,
    /// Closest and shadow rays already handed to slots.
    next_closest: usize,
    next_shadow: usize,
    /// Pieces submitted and not yet read back.
    outstanding: usize,
}

impl Active {
    fn split_done(&self) -> bool {
        self.next_closest == self.job.batch.closest.len()
            && self.next_shadow == self.job.batch.shadow.len()
    }
}

/// The part of one job that one submission carries.
struct Piece {
    /// Sequence number of the job (jobs ever received, counting from 0).
    job: u64,
    closest: std::ops::Range<usize>,
    shadow: std::ops::Range<usize>,
}

/// A submission in flight.
struct Chunk {
    slot: usize,
    /// Closest and shadow rays it carries in all (closest first in the slot's buffers).
    closest: usize,
    shadow: usize,
    index: wgpu::SubmissionIndex,
    submitted: Instant,
}

struct Driver {
    ctx: Context,
    shared: Arc<Shared>,
    active: VecDeque<Active>,
    /// Sequence number of `active[0]` (jobs retired so far).
    retired: u64,
    /// Sequence number of the first job not yet fully handed to slots.
    split: u64,
    free: Vec<usize>,
    /// The pieces each slot carries; reused.
    pieces: Vec<Vec<Piece>>,
    in_flight: VecDeque<Chunk>,
    /// When the device last became idle (for merged busy time).
    busy_until: Instant,
    open: bool,
}

/// The driver thread's body: serves jobs until every sender is gone and all work is answered.
///
/// Jobs waiting when a slot frees up are packed into it together (pieces of several workers'
/// batches in one submission), so many small batches still make full dispatches.
pub(crate) fn run(ctx: Context, shared: Arc<Shared>, jobs: Receiver<Job>) {
    let free = (0..ctx.slots.len()).rev().collect();
    let pieces = (0..ctx.slots.len()).map(|_| Vec::new()).collect();
    let mut d = Driver {
        ctx,
        shared,
        active: VecDeque::new(),
        retired: 0,
        split: 0,
        free,
        pieces,
        in_flight: VecDeque::new(),
        busy_until: Instant::now(),
        open: true,
    };
    loop {
        if d.shared.failed.load(Ordering::SeqCst) {
            d.fall_back(&jobs);
            return;
        }
        // Take in everything already waiting, without blocking.
        while d.open {
            match jobs.try_recv() {
                Ok(job) => d.push(job),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => d.open = false,
            }
        }
        let unsplit = d.split < d.retired + d.active.len() as u64;
        if !unsplit && d.in_flight.is_empty() {
            // Idle: block for the next job (never spin), or stop when all senders are gone.
            if !d.open {
                return;
            }
            match jobs.recv() {
                Ok(job) => d.push(job),
                Err(_) => d.open = false,
            }
            continue;
        }
        // Keep every free slot busy while work is waiting.
        while d.split < d.retired + d.active.len() as u64 {
            let Some(slot) = d.free.pop() else { break };
            d.submit(slot);
        }
        if d.shared.failed.load(Ordering::SeqCst) {
            continue;
        }
        if !d.in_flight.is_empty() {
            d.complete_oldest();
        }
    }
}

impl Driver {
    /// Accepts a job: sizes its answers and queues it.
    fn push(&mut self, mut job: Job) {
        job.batch.hits.resize(job.batch.closest.len(), Hit::MISS);
        job.batch.occluded.resize(job.batch.shadow.len(), 0);
        self.active.push_back(Active {
            job,
            next_closest: 0,
            next_shadow: 0,
            outstanding: 0,
        });
        self.advance_split();
        self.retire();
    }

    /// Moves `split` past jobs with nothing left to hand out (empty batches included).
    fn advance_split(&mut self) {
        while let Some(a) = self.active.get((self.split - self.retired) as usize) {
            if !a.split_done() {
                break;
            }
            self.split += 1;
        }
    }

    /// Fills `slot` with as much waiting work as fits and submits it.
    fn submit(&mut self, slot: usize) {
        let cap = self.ctx.capacity;
        let mut pieces = std::mem::take(&mut self.pieces[slot]);
        pieces.clear();
        let (mut nc, mut ns) = (0, 0);
        while nc + ns < cap {
            let Some(a) = self.active.get_mut((self.split - self.retired) as usize) else {
                break;
            };
            let b = &a.job.batch;
            let room = cap - nc - ns;
            let c = (b.closest.len() - a.next_closest).min(room);
            let s = (b.shadow.len() - a.next_shadow).min(room - c);
            pieces.push(Piece {
                job: self.split,
                closest: a.next_closest..a.next_closest + c,
                shadow: a.next_shadow..a.next_shadow + s,
            });
            a.next_closest += c;
            a.next_shadow += s;
            a.outstanding += 1;
            nc += c;
            ns += s;
            self.advance_split();
        }

        let ctx = &self.ctx;
        let sl = &ctx.slots[slot];
        let q = &ctx.queue;
        let (mut oc, mut os) = (0, nc);
        for p in &pieces {
            let b = &self.active[(p.job - self.retired) as usize].job.batch;
            if !p.closest.is_empty() {
                let rays = &b.closest[p.closest.clone()];
                q.write_buffer(&sl.rays, (oc * 32) as u64, bytemuck::cast_slice(rays));
                oc += rays.len();
            }
            if !p.shadow.is_empty() {
                let rays = &b.shadow[p.shadow.clone()];
                q.write_buffer(&sl.rays, (os * 32) as u64, bytemuck::cast_slice(rays));
                os += rays.len();
            }
        }
        self.pieces[slot] = pieces;
        let params = Params {
            closest_count: nc as u32,
            shadow_count: ns as u32,
            node_count: ctx.node_count,
            pad: 0,
        };
        q.write_buffer(&sl.params, 0, bytemuck::bytes_of(&params));
        let mut enc = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("trace chunk"),
            });
        {
            let timestamp_writes =
                sl.queries
                    .as_ref()
                    .map(|(set, _)| wgpu::ComputePassTimestampWrites {
                        query_set: set,
                        beginning_of_pass_write_index: Some(0),
                        end_of_pass_write_index: Some(1),
                    });
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("trace"),
                timestamp_writes,
            });
            pass.set_bind_group(0, &ctx.scene, &[]);
            pass.set_bind_group(1, &sl.bind, &[]);
            if nc > 0 {
                let (x, y) = ctx.grid(nc);
                pass.set_pipeline(&ctx.closest);
                pass.dispatch_workgroups(x, y, 1);
            }
            if ns > 0 {
                let (x, y) = ctx.grid(ns);
                pass.set_pipeline(&ctx.occlusion);
                pass.dispatch_workgroups(x, y, 1);
            }
        }
        let result_bytes = (nc * 16 + ns * 4) as u64;
        if result_bytes > 0 {
            enc.copy_buffer_to_buffer(&sl.results, 0, &sl.readback, 0, result_bytes);
        }
        let ts_offset = (cap * 16) as u64;
        if let Some((set, resolve)) = &sl.queries {
            enc.resolve_query_set(set, 0..2, resolve, 0);
            enc.copy_buffer_to_buffer(resolve, 0, &sl.readback, ts_offset, 16);
        }
        let flag = sl.mapped.clone();
        flag.store(0, Ordering::SeqCst);
        enc.map_buffer_on_submit(&sl.readback, wgpu::MapMode::Read, .., move |r| {
            flag.store(if r.is_ok() { 1 } else { 2 }, Ordering::SeqCst);
        });
        let now = Instant::now();
        let index = q.submit([enc.finish()]);
        if self.in_flight.is_empty() {
            self.busy_until = now;
        }
        let c = &self.shared.counters;
        c.submissions.fetch_add(1, Ordering::Relaxed);
        c.closest_rays.fetch_add(nc as u64, Ordering::Relaxed);
        c.shadow_rays.fetch_add(ns as u64, Ordering::Relaxed);
        c.bytes_up.fetch_add(
            ((nc + ns) * 32 + std::mem::size_of::<Params>()) as u64,
            Ordering::Relaxed,
        );
        self.in_flight.push_back(Chunk {
            slot,
            closest: nc,
            shadow: ns,
            index,
            submitted: now,
        });
    }

    /// Blocks until the oldest submission is done, copies its results into its batches and frees
    /// its slot.
    fn complete_oldest(&mut self) {
        let chunk = self.in_flight.pop_front().expect("a chunk in flight");
        let wait_start = Instant::now();
        let polled = self.ctx.device.poll(wgpu::PollType::Wait {
            submission_index: Some(chunk.index.clone()),
            timeout: None,
        });
        let done = Instant::now();
        let c = &self.shared.counters;
        c.wait_ns
            .fetch_add((done - wait_start).as_nanos() as u64, Ordering::Relaxed);
        let start = chunk.submitted.max(self.busy_until);
        c.busy_ns.fetch_add(
            done.saturating_duration_since(start).as_nanos() as u64,
            Ordering::Relaxed,
        );
        self.busy_until = done;
        if let Err(e) = polled {
            self.shared.fail(format!("waiting for a submission: {e}"));
            return;
        }
        let sl = &self.ctx.slots[chunk.slot];
        if sl.mapped.load(Ordering::SeqCst) != 1 {
            self.shared
                .fail("the read-back buffer could not be mapped".into());
            return;
        }
        let copy_start = Instant::now();
        {
            let Ok(view) = sl.readback.get_mapped_range(..) else {
                self.shared
                    .fail("the read-back buffer's range could not be read".into());
                return;
            };
            let bytes: &[u8] = &view;
            let hits: &[Hit] = bytemuck::cast_slice(&bytes[..chunk.closest * 16]);
            let occ: &[u32] = bytemuck::cast_slice(
                &bytes[chunk.closest * 16..chunk.closest * 16 + chunk.shadow * 4],
            );
            let (mut oc, mut os) = (0, 0);
            for p in &self.pieces[chunk.slot] {
                let a = &mut self.active[(p.job - self.retired) as usize];
                let (nc, ns) = (p.closest.len(), p.shadow.len());
                a.job.batch.hits[p.closest.clone()].copy_from_slice(&hits[oc..oc + nc]);
                a.job.batch.occluded[p.shadow.clone()].copy_from_slice(&occ[os..os + ns]);
                a.outstanding -= 1;
                oc += nc;
                os += ns;
            }
            if sl.queries.is_some() {
                let off = self.ctx.capacity * 16;
                let ts: &[u64] = bytemuck::cast_slice(&bytes[off..off + 16]);
                let ticks = ts[1].saturating_sub(ts[0]);
                c.kernel_ns.fetch_add(
                    (ticks as f64 * self.ctx.timestamp_period_ns) as u64,
                    Ordering::Relaxed,
                );
            }
        }
        sl.readback.unmap();
        c.copy_ns
            .fetch_add(copy_start.elapsed().as_nanos() as u64, Ordering::Relaxed);
        let ts_bytes = if sl.queries.is_some() { 16 } else { 0 };
        c.bytes_down.fetch_add(
            (chunk.closest * 16 + chunk.shadow * 4 + ts_bytes) as u64,
            Ordering::Relaxed,
        );
        self.free.push(chunk.slot);
        self.retire();
    }

    /// Sends back every job at the front that is fully answered.
    fn retire(&mut self) {
        while self
            .active
            .front()
            .is_some_and(|a| a.split_done() && a.outstanding == 0)
        {
            let a = self.active.pop_front().expect("front job");
            self.retired += 1;
            self.shared.counters.batches.fetch_add(1, Ordering::Relaxed);
            let Job { tag, batch, reply } = a.job;
            let _ = reply.send(Reply {
                tag,
                batch,
                traced: true,
            });
        }
    }

    /// The GPU failed: hand every unanswered batch back untraced, now and until all senders go.
    fn fall_back(&mut self, jobs: &Receiver<Job>) {
        self.in_flight.clear();
        for a in self.active.drain(..) {
            let Job { tag, batch, reply } = a.job;
            let _ = reply.send(Reply {
                tag,
                batch,
                traced: false,
            });
        }
        for Job { tag, batch, reply } in jobs.iter() {
            let _ = reply.send(Reply {
                tag,
                batch,
                traced: false,
            });
        }
    }
}
