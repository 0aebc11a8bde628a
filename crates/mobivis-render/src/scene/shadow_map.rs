//! Shadow maps for the first point light: a depth pass from the light over
//! the caster meshes (a perspective frustum fitted to their bounding
//! sphere), filtered with PCF (a `k × k` grid of bilinear comparison taps)
//! or PCSS (Fernando 2005: a blocker search, then a comparison filter as
//! wide as the penumbra the light's radius gives). Casting only what moves
//! and keeping the static environment's shadows in a local cubemap is the
//! hybrid Bala & Lopez Mendez (2016) recommend.

use glam::{Mat4, Vec3};
use mobivis_data::mesh::Aabb;
use mobivis_gpu::{Gpu, GpuError, wgpu};

use super::target_2d;

/// How the shadow map is filtered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShadowFilter {
    /// Percentage-closer filtering: `kernel × kernel` bilinear comparison
    /// taps one texel apart (5: the usual 5×5 kernel), a penumbra of fixed
    /// width in texels.
    Pcf {
        /// Taps per side (odd, 1 to 9).
        kernel: u32,
    },
    /// Percentage-closer soft shadows: the mean depth of the blockers found
    /// in `blocker_samples` taps of the region the light can be seen
    /// through, then `filter_samples` comparison taps over a disc as wide as
    /// the penumbra of a spherical light of the point light's radius.
    Pcss {
        /// Taps of the blocker search (4 to 64).
        blocker_samples: u32,
        /// Taps of the filter (4 to 64).
        filter_samples: u32,
    },
}

impl ShadowFilter {
    /// PCF with the usual 5 × 5 kernel.
    pub const PCF5: ShadowFilter = ShadowFilter::Pcf { kernel: 5 };
    /// PCSS with 16 blocker-search and 32 filter taps.
    pub const PCSS: ShadowFilter = ShadowFilter::Pcss { blocker_samples: 16, filter_samples: 32 };

    /// Texture fetches per shaded pixel.
    pub fn taps(&self) -> u32 {
        match *self {
            ShadowFilter::Pcf { kernel } => kernel * kernel,
            ShadowFilter::Pcss { blocker_samples, filter_samples } => blocker_samples + filter_samples,
        }
    }
}

/// A shadow map for [`super::SceneRenderer::set_shadow_map`].
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowMapSettings {
    /// Texels per side of the square depth map.
    pub size: u32,
    /// The filter.
    pub filter: ShadowFilter,
    /// Indices (into the scene's meshes) of the meshes that cast shadows
    /// into the map; the shadows fall on every mesh.
    pub casters: Vec<usize>,
}

/// The light's frustum around its casters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightFrustum {
    /// World → light clip space (WebGPU depth in [0, 1]).
    pub view_proj: Mat4,
    /// Near and far plane distances along the light's axis.
    pub near: f32,
    /// See `near`.
    pub far: f32,
    /// tan of half the field of view.
    pub tan_half: f32,
}

/// The perspective frustum from `light` that holds the bounding sphere of
/// `casters` (any shadow they cast lies inside it too: a receiver is
/// shadowed only where its ray to the light crosses a caster). `None` when
/// the light is inside (or nearly on) the sphere, or the box is empty.
pub fn light_frustum(light: Vec3, casters: &Aabb) -> Option<LightFrustum> {
    if casters.is_empty() {
        return None;
    }
    let centre = casters.center();
    let radius = (casters.size().length() * 0.5).max(1e-6);
    let d = (centre - light).length();
    if d.is_nan() || d <= radius * 1.02 {
        return None;
    }
    let half = (radius / d).asin() * 1.01;
    let tan_half = half.tan();
    let near = (d - radius) * 0.99;
    let far = (d + radius) * 1.01;
    let axis = (centre - light) / d;
    let up = if axis.y.abs() > 0.9 { Vec3::X } else { Vec3::Y };
    let view = mobivis_data::camera::look_at_rh(light, centre, up);
    let proj = mobivis_data::camera::perspective_rh_zo(2.0 * half, 1.0, near, far);
    Some(LightFrustum { view_proj: proj * view, near, far, tan_half })
}

/// A shadow map on the GPU: its settings, depth texture, pass and the
/// bounds of its casters.
pub(crate) struct ShadowMap {
    pub(crate) settings: ShadowMapSettings,
    /// Indices into the renderer's uploaded meshes.
    pub(crate) casters: Vec<usize>,
    pub(crate) bounds: Aabb,
    pub(crate) view: wgpu::TextureView,
    uniform: wgpu::Buffer,
    group: wgpu::BindGroup,
    pipeline: wgpu::RenderPipeline,
}

const DEPTH_WGSL: &str = "
@group(0) @binding(0) var<uniform> light_view_proj: mat4x4<f32>;

@vertex
fn vs_depth(@location(0) position: vec3<f32>) -> @builtin(position) vec4<f32> {
    return light_view_proj * vec4<f32>(position, 1.0);
}
";

impl ShadowMap {
    /// The depth map, its pass and uniform; `casters` and `bounds` as given.
    pub(crate) fn new(
        gpu: &Gpu,
        settings: &ShadowMapSettings,
        casters: Vec<usize>,
        bounds: Aabb,
    ) -> Result<ShadowMap, GpuError> {
        let max = gpu.device.limits().max_texture_dimension_2d;
        if !(16..=max.min(8192)).contains(&settings.size) {
            return Err(GpuError::Unsupported(format!(
                "a shadow map of {}² texels: this GPU takes 16 to {}",
                settings.size,
                max.min(8192)
            )));
        }
        match settings.filter {
            ShadowFilter::Pcf { kernel } if kernel % 2 == 0 || !(1..=9).contains(&kernel) => {
                return Err(GpuError::Unsupported(format!("a PCF kernel of {kernel}: expected 1, 3, 5, 7 or 9")));
            }
            ShadowFilter::Pcss { blocker_samples: b, filter_samples: f }
                if !(4..=64).contains(&b) || !(4..=64).contains(&f) =>
            {
                return Err(GpuError::Unsupported(format!(
                    "PCSS with {b} blocker and {f} filter taps: expected 4 to 64"
                )));
            }
            _ => {}
        }
        let dev = &gpu.device;
        let texture = target_2d(
            gpu,
            "shadow map depth",
            settings.size,
            settings.size,
            wgpu::TextureFormat::Depth32Float,
            wgpu::TextureUsages::TEXTURE_BINDING,
        )?;
        let view = texture
            .create_view(&wgpu::TextureViewDescriptor { label: Some("shadow map depth view"), ..Default::default() });
        let uniform = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("shadow map light uniform"),
            size: 64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow map pass layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow map pass group"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }],
        });
        let pipeline = gpu.scoped("shadow map pipeline", || {
            let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("shadow map depth shader"),
                source: wgpu::ShaderSource::Wgsl(DEPTH_WGSL.into()),
            });
            let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("shadow map pipeline layout"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let position_only =
                [wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 0, shader_location: 0 }];
            let mut vertex = super::renderer::vertex_layout();
            vertex.attributes = &position_only;
            dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("shadow map pipeline"),
                layout: Some(&pl),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_depth"),
                    compilation_options: Default::default(),
                    buffers: &[Some(vertex)],
                },
                // Both faces cast: the room's walls are single planes.
                primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: wgpu::TextureFormat::Depth32Float,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: wgpu::DepthBiasState { constant: 0, slope_scale: 0.0, clamp: 0.0 },
                }),
                multisample: Default::default(),
                fragment: None,
                multiview_mask: None,
                cache: None,
            })
        })?;
        Ok(ShadowMap { settings: settings.clone(), casters, bounds, view, uniform, group, pipeline })
    }

    /// The uniform words of the lookup (`shadow_vp`, `shadow_map` and
    /// `shadow_map_light` in shade.wgsl) for a light of `radius` seen
    /// through `f`.
    pub(crate) fn words(&self, f: &LightFrustum, radius: f32) -> Vec<f32> {
        let (mode, taps, blockers) = match self.settings.filter {
            ShadowFilter::Pcf { kernel } => (1.0, kernel as f32, 0.0),
            ShadowFilter::Pcss { blocker_samples, filter_samples } => {
                (2.0, filter_samples as f32, blocker_samples as f32)
            }
        };
        let mut u = f.view_proj.to_cols_array().to_vec();
        u.extend([mode, self.settings.size as f32, taps, blockers]);
        u.extend([f.near, f.far, f.tan_half, radius]);
        u
    }

    /// Records the depth pass from the light through `f` over the casters
    /// (`draw(pass, mesh)` binds and draws one uploaded mesh), with
    /// `timestamps` where given.
    pub(crate) fn record<'a>(
        &'a self,
        gpu: &Gpu,
        enc: &'a mut wgpu::CommandEncoder,
        f: &LightFrustum,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
        mut draw: impl FnMut(&mut wgpu::RenderPass<'_>, usize),
    ) {
        gpu.queue.write_buffer(&self.uniform, 0, bytemuck::cast_slice(&f.view_proj.to_cols_array()));
        let depth = Some(super::renderer::depth_attachment(&self.view, wgpu::StoreOp::Store));
        let mut pass = super::begin_timed_pass(enc, "shadow map pass", &[], depth, timestamps);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.group, &[]);
        for &i in &self.casters {
            draw(&mut pass, i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frustum_holds_every_corner_of_the_casters() {
        let b = Aabb::from_points([Vec3::new(-1.0, 0.0, -2.0), Vec3::new(3.0, 2.0, 1.0)]);
        let light = Vec3::new(2.0, 9.0, -8.0);
        let f = light_frustum(light, &b).expect("the light is outside");
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { b.min.x } else { b.max.x },
                if i & 2 == 0 { b.min.y } else { b.max.y },
                if i & 4 == 0 { b.min.z } else { b.max.z },
            );
            let p = f.view_proj * c.extend(1.0);
            let n = p / p.w;
            assert!(n.x.abs() <= 1.0 && n.y.abs() <= 1.0 && (0.0..=1.0).contains(&n.z), "corner {c} → {n}");
        }
        assert!(light_frustum(b.center(), &b).is_none(), "a light inside its casters has no single frustum");
    }
}
