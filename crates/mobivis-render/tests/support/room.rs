//! The built-in room's test camera for the shadow and reflection tests
//! (shared with `#[path]`): the GPU's view and the CPU's pixel rays through
//! the same pixel centres, and the sRGB decoding of the GPU's pixels.

use glam::Vec3;
use mobivis_bake::local_cubemap::RoomView;
use mobivis_data::synthetic::ShadowRoom;
use mobivis_render::scene::SceneView;

/// From near the +Z wall towards the windows, the floor and the ball in
/// view: the GPU's camera and the CPU's (its light the room's, no shading).
pub(crate) fn room_camera(room: &ShadowRoom) -> (SceneView, RoomView) {
    let view = SceneView {
        eye: Vec3::new(0.4, 1.8, 3.4),
        target: Vec3::new(0.0, 0.6, -1.2),
        up: Vec3::Y,
        fov_y_deg: 60.0,
        near: 0.05,
        far: 100.0,
    };
    let camera = RoomView {
        eye: view.eye,
        target: view.target,
        fov_y_deg: view.fov_y_deg,
        light: room.light,
        light_radius: room.light_radius,
        intensity: 0.0,
        ambient: 0.0,
    };
    (view, camera)
}

/// An 8-bit sRGB value, linear.
pub(crate) fn srgb_to_linear(c: u8) -> f32 {
    let v = c as f32 / 255.0;
    if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) }
}
