//! The batch interface between integrators and ray tracers.
//!
//! Integrators never trace one ray at a time: they fill a [`RayBatch`] with closest-hit and
//! occlusion queries and hand it to a [`Tracer`]. The CPU tracer answers inside the worker that
//! asked; a GPU tracer (crate `tandem-gpu`) answers asynchronously through the same trait.

use std::sync::Arc;

use crate::accel::Bvh;
use crate::geometry::{Hit, Ray};

/// A batch of queries and, once traced, their answers.
///
/// `closest` rays get a [`Hit`] each in `hits`; `shadow` rays get an occlusion answer each in
/// `occluded` (1 when something lies strictly inside `[tmin, tmax]`, else 0). The buffers are
/// reused from batch to batch, so steady-state rendering allocates nothing.
#[derive(Default, Debug, Clone)]
pub struct RayBatch {
    /// Closest-hit queries.
    pub closest: Vec<Ray>,
    /// Answers to `closest`, same order and length once traced.
    pub hits: Vec<Hit>,
    /// Occlusion (any-hit) queries.
    pub shadow: Vec<Ray>,
    /// Answers to `shadow`, same order and length once traced.
    pub occluded: Vec<u32>,
}

impl RayBatch {
    /// Empties the queries and answers, keeping the allocations.
    pub fn clear(&mut self) {
        self.closest.clear();
        self.hits.clear();
        self.shadow.clear();
        self.occluded.clear();
    }

    /// Number of queries of both kinds.
    pub fn len(&self) -> usize {
        self.closest.len() + self.shadow.len()
    }

    /// Whether the batch holds no query.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Something that answers ray queries in batches.
///
/// Implementations must be callable from many worker threads at once.
pub trait Tracer: Send + Sync {
    /// A short name for summaries ("cpu", "gpu: NVIDIA H100", …).
    fn name(&self) -> String;

    /// Answers every query of `batch`, filling `hits` and `occluded`, before returning.
    fn trace(&self, batch: &mut RayBatch);

    /// Opens a queue through which one worker submits batches and receives them traced.
    ///
    /// The default answers each batch at submission in the calling thread; asynchronous tracers
    /// (a GPU driver thread) return a queue whose batches are traced while the worker shades.
    fn queue(&self) -> Box<dyn TraceQueue + '_> {
        Box::new(SyncQueue {
            tracer: self,
            done: std::collections::VecDeque::new(),
        })
    }
}

/// One worker's connection to a tracer: batches go in tagged, and come back traced in the
/// order they were submitted.
pub trait TraceQueue {
    /// Hands `batch` over for tracing; it comes back from [`TraceQueue::receive`] with `tag`.
    fn submit(&mut self, tag: usize, batch: RayBatch);

    /// Blocks until the oldest outstanding batch is traced and returns it, or `None` when
    /// nothing is outstanding.
    fn receive(&mut self) -> Option<(usize, RayBatch)>;

    /// Number of batches submitted and not yet received.
    fn in_flight(&self) -> usize;
}

/// The synchronous queue: traces at submission, in the submitting thread.
struct SyncQueue<'a, T: Tracer + ?Sized> {
    tracer: &'a T,
    done: std::collections::VecDeque<(usize, RayBatch)>,
}

impl<T: Tracer + ?Sized> TraceQueue for SyncQueue<'_, T> {
    fn submit(&mut self, tag: usize, mut batch: RayBatch) {
        self.tracer.trace(&mut batch);
        self.done.push_back((tag, batch));
    }

    fn receive(&mut self) -> Option<(usize, RayBatch)> {
        self.done.pop_front()
    }

    fn in_flight(&self) -> usize {
        self.done.len()
    }
}

/// The CPU tracer: BVH traversal in the calling thread.
pub struct CpuTracer {
    bvh: Arc<Bvh>,
}

impl CpuTracer {
    /// A tracer over a built BVH.
    pub fn new(bvh: Bvh) -> Self {
        CpuTracer { bvh: Arc::new(bvh) }
    }

    /// A tracer over a BVH shared with others (a GPU tracer's CPU fallback, for instance).
    pub fn shared(bvh: Arc<Bvh>) -> Self {
        CpuTracer { bvh }
    }

    /// The BVH it traverses.
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }
}

impl Tracer for CpuTracer {
    fn name(&self) -> String {
        "cpu".to_string()
    }

    fn trace(&self, batch: &mut RayBatch) {
        batch.hits.resize(batch.closest.len(), Hit::MISS);
        batch.occluded.resize(batch.shadow.len(), 0);
        self.bvh.intersect_batch(&batch.closest, &mut batch.hits);
        self.bvh.occluded_batch(&batch.shadow, &mut batch.occluded);
    }
}
