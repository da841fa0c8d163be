//! The device and the drawing: an offscreen RGBA target and a stencil, three pipelines of one shader (plain;
//! marking a capsule's pixels in the stencil; drawing where they are marked), the colour maps as a texture, and
//! the read-back of the pixels.
//!
//! Software rendering is the expected case (a batch node, CI): the adapter is asked for on Vulkan first (Mesa's
//! lavapipe where there is no GPU), then GL, then any fallback adapter. The picture is the same bytes on the same
//! adapter every time: no multisampling, no dithering, opaque or plainly blended colours.

use crate::colormap::{self, Map};
use crate::compose::Layers;
use crate::shapes::{Shapes, Vertex};
use crate::RenderError;
use wgpu::util::DeviceExt;

/// The shader: positions in pixels to clip space; a colour-mapped vertex's value rounded to the nearest of the
/// map's 256 entries, as the page's `colorIndex` does (`floor(x + 0.5)`: WGSL's `round` takes halves to even).
const SHADER: &str = r#"
struct View { size: vec4<f32> };
@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var maps: texture_2d<f32>;

struct Out {
    @builtin(position) position: vec4<f32>,
    @location(0) value: f32,
    @location(1) @interpolate(flat) map: f32,
    @location(2) color: vec4<f32>,
};

@vertex
fn vs(@location(0) position: vec2<f32>, @location(1) value: f32, @location(2) map: f32,
      @location(3) color: vec4<f32>) -> Out {
    var o: Out;
    o.position = vec4<f32>(position.x / view.size.x * 2.0 - 1.0, 1.0 - position.y / view.size.y * 2.0, 0.0, 1.0);
    o.value = value;
    o.map = map;
    o.color = color;
    return o;
}

@fragment
fn fs(i: Out) -> @location(0) vec4<f32> {
    if (i.map < 0.0) {
        return i.color;
    }
    let k = i32(clamp(floor(i.value * 255.0 + 0.5), 0.0, 255.0));
    return textureLoad(maps, vec2<i32>(k, i32(i.map + 0.5)), 0);
}
"#;

const TARGET: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const STENCIL: wgpu::TextureFormat = wgpu::TextureFormat::Stencil8;
/// The colour maps' rows in the texture, in `Map`'s order.
const MAPS: [Map; 2] = [Map::Viridis, Map::Plasma];

/// A device ready to draw pictures.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: wgpu::AdapterInfo,
    layout: wgpu::BindGroupLayout,
    maps: wgpu::TextureView,
    plain: wgpu::RenderPipeline,
    mark: wgpu::RenderPipeline,
    masked: wgpu::RenderPipeline,
}

/// The first adapter found: Vulkan, then GL, then a fallback (software) adapter of any backend; only among the
/// backends `WGPU_BACKEND` lists when it is set (wgpu's own variable, e.g. `gl` or `vulkan,gl`).
async fn adapter() -> Result<wgpu::Adapter, RenderError> {
    let allowed = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all());
    let mut tried = Vec::new();
    for (backends, fallback) in
        [(wgpu::Backends::VULKAN, false), (wgpu::Backends::GL, false), (wgpu::Backends::all(), true)]
    {
        let backends = backends & allowed;
        if backends.is_empty() {
            continue;
        }
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let options = wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: fallback,
            compatible_surface: None,
            apply_limit_buckets: false,
        };
        match instance.request_adapter(&options).await {
            Ok(a) => return Ok(a),
            Err(e) => tried.push(format!("{backends:?}{}: {e}", if fallback { " (fallback)" } else { "" })),
        }
    }
    if tried.is_empty() {
        tried.push(format!(
            "WGPU_BACKEND={:?} allows none of Vulkan, GL or a fallback",
            std::env::var("WGPU_BACKEND").unwrap_or_default()
        ));
    }
    Err(RenderError::NoAdapter(tried.join("; ")))
}

fn pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    stencil: wgpu::StencilState,
    write: wgpu::ColorWrites,
) -> wgpu::RenderPipeline {
    let attributes = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32, 2 => Float32, 3 => Float32x4];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("capflow picture"),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attributes,
            })],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: Some(wgpu::DepthStencilState::stencil(STENCIL, stencil)),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: TARGET,
                blend: Some(wgpu::BlendState::ALPHA_BLENDING),
                write_mask: write,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// A stencil state whose both faces do `compare` and then `pass`, on bit 0 only.
fn stencil(compare: wgpu::CompareFunction, pass: wgpu::StencilOperation) -> wgpu::StencilState {
    let face = wgpu::StencilFaceState {
        compare,
        fail_op: wgpu::StencilOperation::Keep,
        depth_fail_op: wgpu::StencilOperation::Keep,
        pass_op: pass,
    };
    wgpu::StencilState { front: face, back: face, read_mask: 1, write_mask: 1 }
}

impl Gpu {
    /// Finds an adapter, opens a device on it and builds the pipelines.
    ///
    /// # Errors
    /// [`RenderError::NoAdapter`] when no backend offers an adapter; [`RenderError::Device`] when the adapter
    /// refuses a device.
    pub fn new() -> Result<Gpu, RenderError> {
        pollster::block_on(Self::open())
    }

    async fn open() -> Result<Gpu, RenderError> {
        let adapter = adapter().await?;
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("capflow pictures"),
                required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
                ..Default::default()
            })
            .await
            .map_err(|e| RenderError::Device(e.to_string()))?;
        // Validation errors would otherwise panic (wgpu's default handler): they become this call's error.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("capflow picture shader"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("view and colour maps"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("capflow picture"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        use wgpu::{ColorWrites, CompareFunction as C, StencilOperation as S};
        let plain = pipeline(&device, &pipeline_layout, &module, stencil(C::Always, S::Keep), ColorWrites::ALL);
        // A fan over a polygon covers each inside pixel an odd number of times: inverting bit 0 marks them.
        let mark = pipeline(&device, &pipeline_layout, &module, stencil(C::Always, S::Invert), ColorWrites::empty());
        let masked = pipeline(&device, &pipeline_layout, &module, stencil(C::Equal, S::Keep), ColorWrites::ALL);

        let texels: Vec<u8> =
            MAPS.iter().flat_map(|&m| colormap::table(m).into_iter().flat_map(|[r, g, b]| [r, g, b, 255])).collect();
        let size = wgpu::Extent3d { width: 256, height: MAPS.len() as u32, depth_or_array_layers: 1 };
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("colour maps"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            &texels,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(256 * 4), rows_per_image: None },
            size,
        );
        let maps = texture.create_view(&Default::default());
        if let Some(e) = scope.pop().await {
            return Err(RenderError::Device(e.to_string()));
        }
        Ok(Gpu { adapter: adapter.get_info(), device, queue, layout, maps, plain, mark, masked })
    }

    /// The adapter's name and backend, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) on Vulkan (Cpu)`.
    pub fn adapter(&self) -> String {
        let a = &self.adapter;
        format!("{} on {:?} ({:?})", a.name, a.backend, a.device_type)
    }

    /// The largest width or height of a picture (pixels).
    pub fn max_size_px(&self) -> u32 {
        self.device.limits().max_texture_dimension_2d
    }

    /// Draws `layers` on a white `width x height` picture and reads back its RGBA bytes, row by row from the top.
    ///
    /// # Errors
    /// [`RenderError::Size`] beyond [`Gpu::max_size_px`]; [`RenderError::Readback`] when the pixels cannot be read.
    pub fn draw(&self, layers: &Layers, width: u32, height: u32) -> Result<Vec<u8>, RenderError> {
        let max = self.max_size_px();
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Size { width, height, max });
        }
        let device = &self.device;
        let memory = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let extent = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let target = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("picture"),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: TARGET,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let stencil = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("capsule marks"),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: STENCIL,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let view_size = [width as f32, height as f32, 0.0, 0.0];
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("view"),
            contents: bytemuck::cast_slice(&view_size),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("view and colour maps"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&self.maps) },
            ],
        });

        // One vertex buffer; each draw is a range of it.
        let mut all: Vec<Vertex> = Vec::new();
        let mut range = |s: &Shapes| {
            let start = all.len() as u32;
            all.extend_from_slice(&s.vertices);
            start..all.len() as u32
        };
        let base = range(&layers.base);
        let masked: Vec<_> = layers.masked.iter().map(|(fan, fill)| (range(fan), range(fill))).collect();
        let overlay = range(&layers.overlay);
        all.push(Vertex::default()); // a buffer is never empty
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("triangles"),
            contents: bytemuck::cast_slice(&all),
            usage: wgpu::BufferUsages::VERTEX,
        });

        let target_view = target.create_view(&Default::default());
        let stencil_view = stencil.create_view(&Default::default());
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("picture") });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("picture"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::WHITE),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &stencil_view,
                    depth_ops: None,
                    stencil_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0), store: wgpu::StoreOp::Discard }),
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &bind, &[]);
            pass.set_vertex_buffer(0, vertices.slice(..));
            pass.set_stencil_reference(1);
            pass.set_pipeline(&self.plain);
            pass.draw(base, 0..1);
            for (fan, fill) in masked {
                pass.set_pipeline(&self.mark);
                pass.draw(fan.clone(), 0..1);
                pass.set_pipeline(&self.masked);
                pass.draw(fill, 0..1);
                // The same fan again clears the marks for the next capsule.
                pass.set_pipeline(&self.mark);
                pass.draw(fan, 0..1);
            }
            pass.set_pipeline(&self.plain);
            pass.draw(overlay, 0..1);
        }

        let row = 4 * width;
        let padded = row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pixels"),
            size: u64::from(padded) * u64::from(height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &target,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &readback,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: None },
            },
            extent,
        );
        self.queue.submit([encoder.finish()]);
        for scope in [validation, memory] {
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(RenderError::Readback(e.to_string()));
            }
        }
        let slice = readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let mapped = slice.get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
        let mut pixels = Vec::with_capacity((row * height) as usize);
        for r in 0..height as usize {
            let start = r * padded as usize;
            pixels.extend_from_slice(&mapped[start..start + row as usize]);
        }
        drop(mapped);
        readback.unmap();
        Ok(pixels)
    }
}
