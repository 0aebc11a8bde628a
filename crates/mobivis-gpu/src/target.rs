//! Render targets — any colour view of the host's ([`TargetView`]) or an
//! [`OffscreenTarget`] of our own — and readback to CPU images, blocking
//! (native) or async (a page, where buffer maps complete only after
//! yielding to the event loop).

use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Waker};

use crate::{Gpu, GpuError};

/// Where a pass draws: a colour attachment view of `format`, `width ×
/// height` pixels — an [`OffscreenTarget`], a canvas's surface texture or a
/// host program's own texture. Pipelines are made per format.
#[derive(Debug, Clone, Copy)]
pub struct TargetView<'a> {
    /// The view to draw into (mip 0 of a 2D texture).
    pub view: &'a wgpu::TextureView,
    /// Its format.
    pub format: wgpu::TextureFormat,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// A colour texture to render into and read back (RGBA8 by default, linear values).
#[derive(Debug)]
pub struct OffscreenTarget {
    /// The texture.
    pub texture: wgpu::Texture,
    /// A view of mip 0.
    pub view: wgpu::TextureView,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Its format.
    pub format: wgpu::TextureFormat,
}

impl OffscreenTarget {
    /// The format of offscreen targets unless another is asked for.
    pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

    /// Creates a `width × height` RGBA8 target; sizes beyond the tier's 2D
    /// limit are an error, not a panic.
    pub fn new(gpu: &Gpu, width: u32, height: u32, label: &str) -> Result<Self, GpuError> {
        Self::with_format(gpu, width, height, Self::FORMAT, label)
    }

    /// [`Self::new`] in `format` (a renderable colour format).
    pub fn with_format(
        gpu: &Gpu,
        width: u32,
        height: u32,
        format: wgpu::TextureFormat,
        label: &str,
    ) -> Result<Self, GpuError> {
        let max = gpu.capabilities().max_texture_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(GpuError::Unsupported(format!(
                "image size {width}×{height} is outside 1…{max} per side on this device and tier"
            )));
        }
        let texture = gpu.scoped(label, || {
            gpu.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                    | wgpu::TextureUsages::COPY_SRC
                    | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            })
        })?;
        let view = texture.create_view(&wgpu::TextureViewDescriptor { label: Some(label), ..Default::default() });
        Ok(OffscreenTarget { texture, view, width, height, format })
    }

    /// The target as a pass draws into it.
    pub fn target(&self) -> TargetView<'_> {
        TargetView { view: &self.view, format: self.format, width: self.width, height: self.height }
    }

    /// Reads the target back as tightly packed rows of 4-byte texels (RGBA8
    /// or BGRA8 as the format stores them), top row first (blocks).
    pub fn read(&self, gpu: &Gpu) -> Result<Vec<u8>, GpuError> {
        read_texture_rgba8(gpu, &self.texture, self.width, self.height)
    }

    /// [`Self::read`] without blocking: the form a page awaits.
    pub async fn read_async(&self, gpu: &Gpu) -> Result<Vec<u8>, GpuError> {
        read_region_async(gpu, &self.texture, self.region(), 4).await
    }

    /// Starts a readback whose future owns everything it needs (a page
    /// awaits it without holding the target or the GPU).
    pub fn start_read(&self, gpu: &Gpu) -> Result<PendingRead, GpuError> {
        PendingRead::start(gpu, &self.texture, self.region(), 4)
    }

    fn region(&self) -> Region {
        Region { mip: 0, layer: 0, width: self.width, height: self.height }
    }
}

/// The part of a texture [`read_region_async`] copies.
#[derive(Debug, Clone, Copy)]
struct Region {
    mip: u32,
    layer: u32,
    width: u32,
    height: u32,
}

/// Copies an RGBA8 texture to the CPU, removing the 256-byte row padding
/// wgpu requires for buffer copies.
pub fn read_texture_rgba8(gpu: &Gpu, texture: &wgpu::Texture, width: u32, height: u32) -> Result<Vec<u8>, GpuError> {
    read_texture_region(gpu, texture, 0, 0, width, height, 4)
}

/// Copies one layer of one mip level of a texture with uncompressed texels
/// of `bytes_per_texel` bytes to the CPU, tightly packed, top row first
/// (blocks until the copy is done).
pub fn read_texture_region(
    gpu: &Gpu,
    texture: &wgpu::Texture,
    mip: u32,
    layer: u32,
    width: u32,
    height: u32,
    bytes_per_texel: u32,
) -> Result<Vec<u8>, GpuError> {
    block_on(gpu, read_region_async(gpu, texture, Region { mip, layer, width, height }, bytes_per_texel))
}

/// Runs `f` to completion: natively by waiting for the device first (a
/// buffer map completes in `poll`), so the future is ready on its first
/// poll.
pub(crate) fn block_on<T>(gpu: &Gpu, f: impl Future<Output = Result<T, GpuError>>) -> Result<T, GpuError> {
    let mut f = std::pin::pin!(f);
    let mut cx = Context::from_waker(Waker::noop());
    if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
        return v;
    }
    #[cfg(target_arch = "wasm32")]
    {
        let _ = gpu;
        Err(GpuError::Readback("a page cannot block on the GPU: use the async readback".into()))
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        // A map completes in the first wait; a few more rounds are slack.
        for _ in 0..8 {
            gpu.wait()?;
            if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
                return v;
            }
        }
        Err(GpuError::Readback("the GPU never completed the buffer map".into()))
    }
}

async fn read_region_async(
    gpu: &Gpu,
    texture: &wgpu::Texture,
    r: Region,
    bytes_per_texel: u32,
) -> Result<Vec<u8>, GpuError> {
    let pending = PendingRead::start(gpu, texture, r, bytes_per_texel)?;
    let out = pending.finish().await;
    gpu.check("readback")?;
    out
}

/// A readback under way: the copy submitted, the buffer to map. It owns
/// what it needs, so a page can await it without holding the renderer.
#[derive(Debug)]
pub struct PendingRead {
    buffer: wgpu::Buffer,
    unpadded: usize,
    padded: usize,
    height: usize,
}

impl PendingRead {
    fn start(gpu: &Gpu, texture: &wgpu::Texture, r: Region, bytes_per_texel: u32) -> Result<Self, GpuError> {
        let Region { mip, layer, width, height } = r;
        let unpadded = (width * bytes_per_texel) as usize;
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT as usize;
        let padded = unpadded.div_ceil(align) * align;
        let buffer = gpu.scoped("readback buffer", || {
            gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback buffer"),
                size: (padded * height as usize) as u64,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        })?;
        let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: mip,
                origin: wgpu::Origin3d { x: 0, y: 0, z: layer },
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded as u32),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        );
        gpu.queue.submit([enc.finish()]);
        Ok(PendingRead { buffer, unpadded, padded, height: height as usize })
    }

    /// The texels once the map completes (natively after the device's next
    /// poll; in a page as the event loop runs), tightly packed.
    pub async fn finish(self) -> Result<Vec<u8>, GpuError> {
        let bytes = map_buffer(&self.buffer).await?;
        let mut out = Vec::with_capacity(self.unpadded * self.height);
        for row in bytes.chunks(self.padded).take(self.height) {
            out.extend_from_slice(&row[..self.unpadded]);
        }
        Ok(out)
    }
}

/// Maps a `MAP_READ` buffer and copies its contents out once the map completes.
async fn map_buffer(buffer: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
    let done = Completion::default();
    let signal = done.clone();
    buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| signal.complete(r.map_err(|e| e.to_string())));
    done.await.map_err(GpuError::Readback)?;
    let data = buffer.slice(..).get_mapped_range().map_err(|e| GpuError::Readback(e.to_string()))?.to_vec();
    buffer.unmap();
    Ok(data)
}

/// Maps a `MAP_READ` buffer and copies its contents out once the map
/// completes (natively in the next `poll`, in a page as the event loop runs).
pub(crate) async fn map_read_async(gpu: &Gpu, buffer: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
    let data = map_buffer(buffer).await?;
    gpu.check("readback")?;
    Ok(data)
}

/// A one-shot result a GPU callback sets and a future awaits.
#[derive(Debug, Default, Clone)]
pub(crate) struct Completion {
    state: Arc<Mutex<CompletionState>>,
}

/// The result once set, and the waker of the task awaiting it.
#[derive(Debug, Default)]
struct CompletionState {
    result: Option<Result<(), String>>,
    waker: Option<Waker>,
}

impl Completion {
    pub(crate) fn complete(&self, r: Result<(), String>) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.result = Some(r);
        if let Some(w) = s.waker.take() {
            w.wake();
        }
    }
}

impl Future for Completion {
    type Output = Result<(), String>;
    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        match s.result.take() {
            Some(r) => Poll::Ready(r),
            None => {
                s.waker = Some(cx.waker().clone());
                Poll::Pending
            }
        }
    }
}
