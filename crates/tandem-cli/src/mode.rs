//! `--mode cpu|hybrid|auto` and `--adapter`: choosing the tracer.

use std::sync::Arc;

use anyhow::{bail, Result};
use clap::ValueEnum;
use tandem::accel::Bvh;
use tandem::tracer::{CpuTracer, Tracer};
use tandem_gpu::{GpuLayout, GpuOptions, GpuStats, GpuTracer};

/// Where rays are traced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// CPU BVH traversal in the worker threads.
    Cpu,
    /// Workers shade, a GPU (any adapter, software ones included) traces.
    Hybrid,
    /// Hybrid when a hardware GPU adapter exists, else CPU.
    Auto,
}

/// GPU settings from the command line.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct GpuArgs {
    /// GPU adapter to use in hybrid mode (a substring of its name).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Rays per GPU slot (default measured, see docs/hybrid.md).
    #[arg(long = "gpu-batch")]
    pub batch_size: Option<usize>,
    /// Slots in the GPU ring.
    #[arg(long = "gpu-slots")]
    pub slots: Option<usize>,
    /// Node layout the GPU kernels traverse: cwbvh (compressed wide BVH8) or bvh2 (binary BVH,
    /// 64-byte nodes); default cwbvh (see docs/hybrid.md).
    #[arg(long = "gpu-layout", value_parser = parse_layout)]
    pub layout: Option<GpuLayout>,
}

fn parse_layout(s: &str) -> Result<GpuLayout, String> {
    s.parse()
}

/// The tracer a render uses.
pub enum ActiveTracer {
    /// CPU traversal.
    Cpu(CpuTracer),
    /// The GPU driver thread.
    Gpu(Box<GpuTracer>),
}

impl ActiveTracer {
    /// As the trait object the integrator takes.
    pub fn as_tracer(&self) -> &dyn Tracer {
        match self {
            ActiveTracer::Cpu(t) => t,
            ActiveTracer::Gpu(t) => t.as_ref(),
        }
    }

    /// GPU statistics, in hybrid mode.
    pub fn gpu_stats(&self) -> Option<GpuStats> {
        match self {
            ActiveTracer::Cpu(_) => None,
            ActiveTracer::Gpu(t) => Some(t.stats()),
        }
    }

    /// Why the GPU tracer fell back to the CPU, if it did.
    pub fn failure(&self) -> Option<String> {
        match self {
            ActiveTracer::Cpu(_) => None,
            ActiveTracer::Gpu(t) => t.failure().filter(|_| t.fell_back()),
        }
    }
}

/// Builds the tracer for `mode`; returns it and a sentence saying what was chosen and why.
pub fn make_tracer(mode: Mode, gpu: &GpuArgs, bvh: Arc<Bvh>) -> Result<(ActiveTracer, String)> {
    let options = |allow_software| {
        let d = GpuOptions::default();
        GpuOptions {
            adapter: gpu.adapter.clone(),
            batch_size: gpu.batch_size.unwrap_or(d.batch_size),
            slots: gpu.slots.unwrap_or(d.slots),
            allow_software,
            layout: gpu.layout.unwrap_or(d.layout),
            max_binding_bytes: None,
        }
    };
    match mode {
        Mode::Cpu => Ok((
            ActiveTracer::Cpu(CpuTracer::shared(bvh)),
            "mode cpu: CPU BVH traversal".into(),
        )),
        Mode::Hybrid => match GpuTracer::new(Arc::clone(&bvh), options(true)) {
            Ok(t) => {
                let info = t.adapter_info();
                let note = format!(
                    "mode hybrid: GPU adapter {} ({:?}, {:?}), {} layout",
                    info.name,
                    info.device_type,
                    info.backend,
                    t.scene().layout
                );
                Ok((ActiveTracer::Gpu(Box::new(t)), note))
            }
            Err(e) => bail!("--mode hybrid needs a usable GPU adapter: {e}"),
        },
        Mode::Auto => {
            let adapters = tandem_gpu::adapters();
            let hardware: Vec<_> = adapters
                .iter()
                .filter(|a| !tandem_gpu::is_software(a))
                .collect();
            if hardware.is_empty() {
                let names: Vec<String> = adapters
                    .iter()
                    .map(|a| format!("{} ({:?})", a.name, a.device_type))
                    .collect();
                let why = if names.is_empty() {
                    "no GPU adapter found".to_string()
                } else {
                    format!("only software adapters found: {}", names.join(", "))
                };
                return Ok((
                    ActiveTracer::Cpu(CpuTracer::shared(bvh)),
                    format!("mode auto chose cpu: {why}"),
                ));
            }
            match GpuTracer::new(Arc::clone(&bvh), options(false)) {
                Ok(t) => {
                    let info = t.adapter_info();
                    let note = format!(
                        "mode auto chose hybrid: hardware adapter {} ({:?}), {} layout",
                        info.name,
                        info.device_type,
                        t.scene().layout
                    );
                    Ok((ActiveTracer::Gpu(Box::new(t)), note))
                }
                Err(e) => Ok((
                    ActiveTracer::Cpu(CpuTracer::shared(bvh)),
                    format!("mode auto chose cpu: the GPU tracer could not start: {e}"),
                )),
            }
        }
    }
}
