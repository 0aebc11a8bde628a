//! The `Viewer` class the page drives (see the crate docs).

use std::future::Future;
use std::path::Path;
use std::pin::pin;
use std::task::{Context, Poll, Waker};

use mobivis_data::gpu_volume::{Compress, VolumeRequest};
use mobivis_data::hybrid::{Situation, SlowFrames};
use mobivis_data::message::{Applied, DatasetMessage, parse_client};
use mobivis_data::quality::FramePlan;
use mobivis_data::view::View;
use mobivis_gpu::{FrameEncoder, Gpu, TargetView, Tier};
use mobivis_io::{ReadOptions, VolumeFiles};
use mobivis_render::VolumeRaycaster;
use mobivis_render::volume::{LoadedVolume, VolumeShow};
use serde_json::json;
use wasm_bindgen::prelude::*;

/// The most voxel bytes a page reads (wasm32 has 4 GiB of memory in all).
const MAX_READ_BYTES: u64 = 1 << 30;
/// The GPU memory budget of a volume under WebGL2: a 1024³ allocation lost
/// the WebGL2 context and restarted Chromium's GPU process, where WebGPU
/// gave a clean out-of-memory error (../shared/notes/browser.md).
const WEBGL2_BUDGET: u64 = 512 << 20;
/// The budget under WebGPU.
const WEBGPU_BUDGET: u64 = 1 << 30;

fn err(e: impl std::fmt::Display) -> JsError {
    JsError::new(&e.to_string())
}

/// Yields to the event loop once (a resolved promise's continuation runs
/// after the browser's pending tasks: GPU callbacks among them).
async fn yield_now() {
    let p = js_sys::Promise::new(&mut |resolve, _| {
        let global = js_sys::global();
        let set_timeout = js_sys::Reflect::get(&global, &JsValue::from_str("setTimeout"))
            .ok()
            .and_then(|f| f.dyn_into::<js_sys::Function>().ok());
        match set_timeout {
            Some(f) => {
                let _ = f.call2(&global, &resolve, &JsValue::from(0));
            }
            None => {
                let _ = resolve.call0(&JsValue::NULL);
            }
        }
    });
    let _ = wasm_bindgen_futures::JsFuture::from(p).await;
}

/// Drives `fut` to completion, polling `device` between turns of the
/// event loop (WebGL2 completes maps and work-done callbacks only in
/// `poll`; WebGPU's promises resolve as the loop turns). It owns what it
/// uses, so the page may call the viewer while it runs.
async fn settle<T>(device: wgpu::Device, fut: impl Future<Output = T>) -> T {
    let mut fut = pin!(fut);
    loop {
        if let Poll::Ready(v) = fut.as_mut().poll(&mut Context::from_waker(Waker::noop())) {
            return v;
        }
        let _ = device.poll(wgpu::PollType::Poll);
        yield_now().await;
    }
}

/// The viewer of one canvas (see the crate docs).
#[wasm_bindgen]
pub struct Viewer {
    gpu: Gpu,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    caster: VolumeRaycaster,
    loaded: Option<LoadedVolume>,
    show: VolumeShow,
    view: View,
    backend: &'static str,
    frames: u64,
    /// The frame submitted and not yet reported.
    pending: Option<FramePlan>,
    slow: SlowFrames,
    /// The last MPR slice asked for: its pixels.
    slice: Vec<u8>,
    /// Why the dataset does not fit the device, if the upload reduced it.
    does_not_fit: Option<String>,
}

#[wasm_bindgen]
impl Viewer {
    /// Opens the page's GPU (`backend`: `webgpu`, `webgl2` or `auto`) with
    /// a surface on `canvas`.
    pub async fn create(canvas: web_sys::HtmlCanvasElement, backend: String) -> Result<Viewer, JsError> {
        std::panic::set_hook(Box::new(|info| web_sys::console::error_1(&JsValue::from_str(&info.to_string()))));
        let backends = match backend.as_str() {
            "webgpu" => wgpu::Backends::BROWSER_WEBGPU,
            "webgl2" => wgpu::Backends::GL,
            "auto" | "" => wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL,
            other => return Err(err(format!("backend '{other}': use webgpu, webgl2 or auto"))),
        };
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        // `auto` asks the browser for a WebGPU adapter first and falls back to WebGL2.
        let instance = if backends.contains(wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL) {
            wgpu::util::new_instance_with_webgpu_detection(desc).await
        } else {
            wgpu::Instance::new(desc)
        };
        let (w, h) = (canvas.width().max(1), canvas.height().max(1));
        let surface = instance.create_surface(wgpu::SurfaceTarget::Canvas(canvas)).map_err(err)?;
        let gpu = Gpu::open(&instance, Some(&surface), Tier::Full)
            .await
            .map_err(|e| err(format!("{e} (asked for {backend})")))?;
        gpu.record_uncaptured_errors();
        let backend = match gpu.adapter.get_info().backend {
            wgpu::Backend::BrowserWebGpu => "webgpu",
            _ => "webgl2",
        };
        let caps = surface.get_capabilities(&gpu.adapter);
        // A format that stores the frame's bytes as they are (the frames are
        // display-encoded already): the non-sRGB one where offered.
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| !f.is_srgb())
            .or(caps.formats.first().copied())
            .ok_or_else(|| err("the canvas offers no surface format"))?;
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            color_space: wgpu::SurfaceColorSpace::Auto,
            width: w,
            height: h,
            present_mode: wgpu::PresentMode::Fifo,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps.alpha_modes.first().copied().unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
        };
        surface.configure(&gpu.device, &config);
        let caster = VolumeRaycaster::new(&gpu).map_err(err)?;
        Ok(Viewer {
            gpu,
            surface,
            config,
            caster,
            loaded: None,
            show: VolumeShow::default(),
            view: View::default(),
            backend,
            frames: 0,
            pending: None,
            slow: SlowFrames::default(),
            slice: vec![],
            does_not_fit: None,
        })
    }

    /// What renders: `webgpu` or `webgl2`.
    #[wasm_bindgen(getter)]
    pub fn backend(&self) -> String {
        self.backend.into()
    }

    /// The device as the renderer sees it (JSON: adapter, limits, formats).
    pub fn capabilities(&self) -> String {
        serde_json::to_string(self.gpu.capabilities()).unwrap_or_default()
    }

    /// Reads a volume from the files `names[i]` holding `data[i]` (see
    /// `mobivis_io::read_volume_files`), uploads it and answers the
    /// protocol's `dataset` message (JSON).
    pub fn load(&mut self, names: Vec<String>, data: Vec<js_sys::Uint8Array>) -> Result<String, JsError> {
        let files: Vec<(String, Vec<u8>)> = names.into_iter().zip(data.iter().map(|d| d.to_vec())).collect();
        let opts = ReadOptions { max_bytes: MAX_READ_BYTES, raw: None };
        let (name, read) = mobivis_io::read_volume_files(files, &opts).map_err(err)?;
        let budget = if self.backend == "webgl2" { WEBGL2_BUDGET } else { WEBGPU_BUDGET };
        // No block encoders in the page: over the budget the planner
        // stores fewer bits or downsamples (and says so).
        let req = VolumeRequest { compress: Compress::None, budget: Some(budget), ..Default::default() };
        let no_codec = |_| None;
        let short = Path::new(&name).file_name().map_or(name.clone(), |n| n.to_string_lossy().into_owned());
        let loaded = match read {
            VolumeFiles::Volume(v) => LoadedVolume::upload(&self.gpu, &short, v, &req, &no_codec).map_err(err)?,
            VolumeFiles::Baked(asset, _) => {
                let volume = asset.decode(None).map_err(|e| {
                    err(format!("{name}: {e} (the page has no block decoders: bake it with --compress none)"))
                })?;
                LoadedVolume::from_asset(&self.gpu, &short, &asset, volume, &req, &no_codec).map_err(err)?
            }
        };
        self.gpu.check("upload").map_err(err)?;
        self.does_not_fit = loaded.texture.notes.iter().find(|n| n.contains("downsampl")).cloned();
        self.show = VolumeShow::default();
        self.slow.reset();
        self.pending = None;
        self.view.dataset = Some(short);
        (self.view.planes, self.view.crop, self.view.window, self.view.iso) = (vec![], None, None, None);
        let msg = DatasetMessage::volume(
            &loaded.name,
            &loaded.facts,
            loaded.volume.spacing(),
            &loaded.histogram,
            &self.view,
            &loaded.texture.choice,
        );
        self.loaded = Some(loaded);
        self.apply()?;
        let mut v = serde_json::to_value(msg).map_err(err)?;
        v["type"] = json!("dataset");
        Ok(v.to_string())
    }

    /// Takes one protocol client message (JSON). Answers the messages a
    /// server would send back (JSON array): the preset's points after a
    /// `preset`, a `slice` status (its pixels in [`Self::slice_pixels`]).
    pub fn input(&mut self, text: &str) -> Result<String, JsError> {
        let m = parse_client(text).map_err(|e| err(format!("{}: {e}", e.code())))?;
        let before = (self.view.mode, self.view.size, self.view.exact);
        let preset = matches!(m.input, mobivis_data::message::Input::Preset { .. });
        let mut out = vec![];
        match self.view.apply(m.input).map_err(|e| err(format!("{}: {e}", e.code())))? {
            Applied::View => {
                if before != (self.view.mode, self.view.size, self.view.exact) {
                    self.slow.reset();
                }
                self.apply()?;
                if let (true, Some(l)) = (preset, &self.loaded) {
                    let tf = l.transfer_function(&self.view).map_err(err)?;
                    out.push(json!({"type": "tf", "tf": tf}));
                }
            }
            Applied::Slice(req) => {
                let Some(l) = &self.loaded else { return Err(err("no volume loaded")) };
                let window = req.window.unwrap_or(l.facts.default_window());
                let s = mobivis_data::slices::axis_slice(&l.volume, &req, window);
                let axis = ["x", "y", "z"][req.axis.min(2)];
                out.push(json!({"type": "slice", "axis": axis, "index": s.index,
                    "count": s.count, "width": s.width, "height": s.height}));
                self.slice = s.rgba;
            }
            Applied::Ack(_) => {}
        }
        Ok(serde_json::Value::Array(out).to_string())
    }

    /// The pixels (RGBA8) of the last MPR slice `input` answered.
    pub fn slice_pixels(&self) -> js_sys::Uint8Array {
        js_sys::Uint8Array::from(self.slice.as_slice())
    }

    /// The frame size of the current view, `[width, height]` (the exact
    /// mode's is the volume's face): the page sizes the canvas to it.
    pub fn frame_size(&self) -> Vec<u32> {
        let s = self.show.settings().map_or(self.view.size, |s| (s.width, s.height));
        vec![s.0, s.1]
    }

    /// Records the next planned frame, blits it to the canvas and submits
    /// it; answers its status (JSON, like the server's `frame` message) or
    /// `null` when no frame is due.
    pub fn frame(&mut self) -> Result<Option<String>, JsError> {
        let Some(loaded) = &self.loaded else { return Ok(None) };
        if self.pending.is_some() {
            return Ok(None);
        }
        let mut enc = FrameEncoder::new(&self.gpu, "page frame", 2);
        let Some(plan) = self.show.record_next(&self.gpu, &mut enc, &self.caster, loaded).map_err(err)? else {
            return Ok(None);
        };
        let (w, h) = (plan.width.max(1), plan.height.max(1));
        let full = self.show.output().map_or((w, h), |o| (o.width, o.height));
        if (self.config.width, self.config.height) != full {
            (self.config.width, self.config.height) = full;
            self.surface.configure(&self.gpu.device, &self.config);
        }
        let frame = self.surface.get_current_texture();
        let texture = match frame {
            wgpu::CurrentSurfaceTexture::Success(t) | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            other => return Err(err(format!("the canvas gave no texture to draw: {other:?}"))),
        };
        let view = texture
            .texture
            .create_view(&wgpu::TextureViewDescriptor { label: Some("canvas view"), ..Default::default() });
        let target = TargetView { view: &view, format: self.config.format, width: full.0, height: full.1 };
        if let Some(pr) = self.show.renderer() {
            pr.record_blit(&self.gpu, &mut enc.encoder, target).map_err(err)?;
        }
        let (commands, _) = enc.finish();
        self.gpu.queue.submit([commands]);
        self.gpu.queue.present(texture);
        self.gpu.check("frame").map_err(err)?;
        self.frames += 1;
        self.pending = Some(plan);
        Ok(Some(
            json!({"type": "frame", "frame": self.frames, "width": plan.width, "height": plan.height,
                "scale": plan.scale, "interactive": plan.interactive, "pass": plan.sampling.pass,
                "converged": plan.converges(), "backend": self.backend})
            .to_string(),
        ))
    }

    /// A promise that resolves when the GPU has finished the work
    /// submitted so far.
    pub fn done(&self) -> js_sys::Promise {
        let work = self.gpu.work_done();
        let device = self.gpu.device.clone();
        wasm_bindgen_futures::future_to_promise(async move {
            settle(device, work).await.map_err(|e| JsValue::from(err(e)))?;
            Ok(JsValue::UNDEFINED)
        })
    }

    /// Tells the quality controller (and the hybrid policy) what the frame
    /// `frame()` submitted cost, ms, as the page measured it.
    pub fn report(&mut self, ms: f64) {
        if let Some(plan) = self.pending.take() {
            self.show.report(&plan, ms);
            if plan.interactive {
                self.slow.observe(ms, plan.scale, self.show.min_scale());
            }
        }
    }

    /// Renders the current view again as an interactive frame next: the
    /// page probes what interaction costs (the hybrid policy's measure).
    pub fn probe(&mut self) {
        self.show.redo();
    }

    /// Whether the frame shown is final: converged, nothing pending.
    pub fn is_final(&self) -> bool {
        self.pending.is_none() && self.show.is_final()
    }

    /// The hybrid policy's decision (JSON `{renderer, reason}`) in the
    /// situation `situation` (JSON of `mobivis_data::hybrid::Situation`,
    /// without `local_backend` and `does_not_fit`, which the viewer knows).
    pub fn decide(&self, situation: &str) -> Result<String, JsError> {
        let mut s: Situation = serde_json::from_str(situation).map_err(err)?;
        s.local_backend = Some(self.backend.into());
        s.does_not_fit = self.does_not_fit.clone();
        if s.target_ms <= 0.0 {
            s.target_ms = self.view.target_ms as f64;
        }
        let d = self.slow.decide(&s);
        serde_json::to_string(&d).map_err(err)
    }

    /// The samples a full-resolution frame of the current view takes
    /// before early termination and skipping (`count_samples`, computed on
    /// request: a statistic, never per frame).
    pub fn samples_per_frame(&self) -> f64 {
        match (self.show.settings(), &self.loaded) {
            (Some(s), Some(l)) => mobivis_render::count_samples(l.texture.extent, s) as f64,
            _ => 0.0,
        }
    }

    /// The current view's rays (JSON: `eye`, `forward`, `right`, `up` as in
    /// `mobivis_data::camera::ray_from_params`, `ortho`, `size`, `step`,
    /// `half_extent`, `dims`, `range`): what a benchmark's hand-written ray
    /// march needs to take the same samples.
    pub fn ray_setup(&self) -> Result<String, JsError> {
        let (Some(s), Some(l)) = (self.show.settings(), &self.loaded) else {
            return Err(err("no view yet"));
        };
        let r = s.camera.ray_params(s.width, s.height);
        let v = |v: glam::Vec3| [v.x, v.y, v.z];
        let setup = json!({"eye": v(r.eye), "forward": v(r.forward), "right": v(r.right), "up": v(r.up),
            "ortho": r.ortho, "size": [s.width, s.height], "step": s.step,
            "half_extent": v(l.texture.extent * 0.5), "dims": l.texture.dims,
            "range": [l.texture.range.0, l.texture.range.1]});
        Ok(setup.to_string())
    }

    /// A promise of the shown frame (read back from the render target, at
    /// the frame's own size) as PNG bytes.
    pub fn snapshot(&self) -> Result<js_sys::Promise, JsError> {
        let out = self.show.output().ok_or_else(|| err("no frame rendered yet"))?;
        let (w, h) = (out.width, out.height);
        let pending = out.start_read(&self.gpu).map_err(err)?;
        let device = self.gpu.device.clone();
        Ok(wasm_bindgen_futures::future_to_promise(async move {
            let rgba = settle(device, pending.finish()).await.map_err(|e| JsValue::from(err(e)))?;
            let mut png = Vec::new();
            use image::ImageEncoder;
            image::codecs::png::PngEncoder::new(&mut png)
                .write_image(&rgba, w, h, image::ExtendedColorType::Rgba8)
                .map_err(|e| JsValue::from(err(e)))?;
            Ok(js_sys::Uint8Array::from(png.as_slice()).into())
        }))
    }
}

impl Viewer {
    /// Applies the view to the loaded volume, if any.
    fn apply(&mut self) -> Result<(), JsError> {
        if let Some(l) = &self.loaded {
            self.show.apply(&self.gpu, &self.caster, l, &self.view).map_err(err)?;
            self.gpu.check("view").map_err(err)?;
        }
        Ok(())
    }
}

/// The files beside the volume file `name` that its header names (JSON
/// array of names relative to it): what the page fetches before
/// `Viewer.load` — a detached NRRD header's data file, a MetaImage
/// header's `ElementDataFile`.
#[wasm_bindgen]
pub fn companion_files(name: &str, head: &[u8]) -> Result<String, JsError> {
    let files = mobivis_io::companion_files(Path::new(name), head).map_err(err)?;
    serde_json::to_string(&files).map_err(err)
}

/// The built-in transfer-function presets' names (JSON array).
#[wasm_bindgen]
pub fn presets() -> String {
    serde_json::to_string(mobivis_data::transfer::PRESET_NAMES).unwrap_or_default()
}
