//! GPU timestamps per pass, where the adapter supports them.

use crate::target::{block_on, map_read_async};
use crate::{Gpu, GpuError};

/// How long one pass took.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PassTime {
    /// Pass label.
    pub label: String,
    /// GPU milliseconds (from timestamps), or `None` where the adapter has none.
    pub gpu_ms: Option<f64>,
}

/// A set of begin/end timestamp pairs, one per pass, resolved after submit.
#[derive(Debug)]
pub struct GpuTimer {
    set: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer)>,
    labels: Vec<String>,
    capacity: u32,
    period_ns: f64,
}

impl GpuTimer {
    /// A timer for up to `passes` passes. Without timestamp support it
    /// records labels only.
    pub fn new(gpu: &Gpu, passes: u32) -> Self {
        let period_ns = gpu.queue.get_timestamp_period() as f64;
        let set = gpu.capabilities().timestamps.then(|| {
            let count = passes * 2;
            let qs = gpu.device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("pass timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count,
            });
            let size = count as u64 * 8;
            let resolve = gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamp resolve"),
                size,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let read = gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamp readback"),
                size,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            });
            (qs, resolve, read)
        });
        GpuTimer { set, labels: Vec::new(), capacity: passes, period_ns }
    }

    /// A timer that records labels only (no timestamp queries).
    pub fn new_disabled(gpu: &Gpu) -> Self {
        GpuTimer { set: None, labels: Vec::new(), capacity: 0, period_ns: gpu.queue.get_timestamp_period() as f64 }
    }

    /// Whether GPU timestamps are recorded.
    pub fn enabled(&self) -> bool {
        self.set.is_some()
    }

    /// Timestamp writes for the next pass (call once per pass, in order).
    pub fn pass(&mut self, label: &str) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
        let i = self.labels.len() as u32;
        self.labels.push(label.to_string());
        let (qs, _, _) = self.set.as_ref()?;
        (i < self.capacity).then_some(wgpu::RenderPassTimestampWrites {
            query_set: qs,
            beginning_of_pass_write_index: Some(2 * i),
            end_of_pass_write_index: Some(2 * i + 1),
        })
    }

    /// Records the resolve of every timestamp into `enc` (after the passes).
    pub fn resolve(&self, enc: &mut wgpu::CommandEncoder) {
        if let Some((qs, resolve, read)) = &self.set {
            let n = (self.labels.len() as u32).min(self.capacity);
            if n == 0 {
                return;
            }
            enc.resolve_query_set(qs, 0..2 * n, resolve, 0);
            enc.copy_buffer_to_buffer(resolve, 0, read, 0, 16 * n as u64);
        }
    }

    /// Reads the pass times (after the encoder with [`GpuTimer::resolve`]
    /// was submitted; blocks).
    pub fn read(&mut self, gpu: &Gpu) -> Result<Vec<PassTime>, GpuError> {
        block_on(gpu, self.read_async(gpu))
    }

    /// [`Self::read`] without blocking: the form a page awaits.
    pub async fn read_async(&mut self, gpu: &Gpu) -> Result<Vec<PassTime>, GpuError> {
        let labels = std::mem::take(&mut self.labels);
        let Some((_, _, read)) = &self.set else {
            return Ok(labels.into_iter().map(|label| PassTime { label, gpu_ms: None }).collect());
        };
        let bytes = map_read_async(gpu, read).await?;
        let ts: Vec<u64> = bytes.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect();
        Ok(labels
            .into_iter()
            .enumerate()
            .map(|(i, label)| {
                let gpu_ms = (i < self.capacity as usize).then(|| {
                    let (a, b) = (ts[2 * i], ts[2 * i + 1]);
                    b.saturating_sub(a) as f64 * self.period_ns / 1e6
                });
                PassTime { label, gpu_ms }
            })
            .collect())
    }
}

/// A frame being recorded: the command encoder passes record into and the
/// timestamps of those passes. Passes only record; whoever owns the frame
/// loop submits ([`FrameEncoder::finish`]).
#[derive(Debug)]
pub struct FrameEncoder {
    /// The encoder.
    pub encoder: wgpu::CommandEncoder,
    /// The passes' timestamps (labels only where the adapter has none).
    pub timer: GpuTimer,
}

impl FrameEncoder {
    /// An encoder labelled `label` with timestamps for up to `passes` passes.
    pub fn new(gpu: &Gpu, label: &str, passes: u32) -> Self {
        let encoder = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        FrameEncoder { encoder, timer: GpuTimer::new(gpu, passes) }
    }

    /// Wraps a host program's own encoder (no timestamps): mobivis passes
    /// record into it, and the host takes it back (`.encoder`) to submit
    /// with its own work.
    pub fn wrap(gpu: &Gpu, encoder: wgpu::CommandEncoder) -> Self {
        FrameEncoder { encoder, timer: GpuTimer::new_disabled(gpu) }
    }

    /// Resolves the timestamps and finishes the encoder: the command buffer
    /// to submit, and the timer to read after it ran.
    pub fn finish(mut self) -> (wgpu::CommandBuffer, GpuTimer) {
        self.timer.resolve(&mut self.encoder);
        (self.encoder.finish(), self.timer)
    }
}
