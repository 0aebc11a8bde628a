//! # mobivis-data — the CPU data model
//!
//! Owns the plain values every other crate exchanges: [`Volume`] (voxels as
//! loaded, spacing, world transform), [`TransferFunction`] (control points →
//! RGBA lookup table, with presets), [`Camera`] (perspective / orthographic
//! views of a volume) and built-in [`synthetic`] datasets (Shepp–Logan head
//! phantom, Marschner–Lobb signal). [`mesh`] holds triangle meshes: a
//! [`Scene`] of world-space [`Mesh`]es with glTF metallic-roughness
//! [`Material`]s and decoded [`Texture`]s, and normal / tangent generation.
//!
//! [`view`] is the view of a volume a user sets and its one conversion into
//! ray-cast settings; [`message`] the inputs a client sends any volume
//! renderer (the server's protocol and the page's local renderer alike).
//!
//! Contract: no GPU, no file formats, no I/O beyond parsing transfer-function
//! JSON and client messages handed in as text. Depends on `glam`, `half`, `serde` only.
//! Errors are typed (`thiserror`); constructors validate their inputs and
//! never panic on user data.

pub mod ao;
pub mod bricks;
pub mod camera;
pub mod capture;
pub mod env;
pub mod gbuffer;
pub mod gpu_volume;
pub mod hybrid;
pub mod local_cubemap;
pub mod mesh;
pub mod message;
pub mod quality;
pub mod slices;
pub mod synthetic;
pub mod texel;
pub mod transfer;
pub mod transfer2d;
pub mod view;
pub mod volume;

pub use camera::{Camera, Orbit, Projection, RayParams, ViewAxis};
pub use env::{Cubemap, EnvError, EnvLight, Face, HdrImage, Sh9};
pub use gbuffer::{GBufferLayout, NormalEncoding};
pub use mesh::{Aabb, AlphaMode, Material, Mesh, MeshError, Scene, Texture, TextureRef, Wrap};
pub use transfer::{TfError, TransferFunction};
pub use volume::{Volume, VolumeError, VoxelData, VoxelType};
pub mod raycast;
pub use raycast::{Lighting, RaycastSettings, RenderMode};
