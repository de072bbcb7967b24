//! Images of the simulated world: textured planar patches seen by a pinhole camera.
//!
//! - [`texture`]: gray textures with mipmaps, the seeded procedural noise texture, and the
//!   texture-coordinate convention (texel centres at integers);
//! - [`scene`]: patches (finite rectangles or infinite planes) with pose, size, texture and
//!   velocity, and the patch-frame convention (texture upright along `+x_p`, `+y_p`);
//! - [`lens`]: the same scenes through a calibrated camera with lens distortion
//!   (plumb_bob, rational_polynomial, equidistant fisheye), resampled from pinhole renders
//!   of cube faces;
//! - [`renderer`]: the gray image (and optional depth and labels) for a camera pose
//!   `w_m_c`, trilinear-mipmapped, with optional sensor noise.
//!
//! A scenario builds a [`Scene`] once, a [`Renderer`] once, then per time step calls
//! [`Renderer::render`] with the camera pose and the time, and reads [`Renderer::image`].

pub mod lens;
mod noise;
pub mod renderer;
pub mod scene;
mod span;
pub mod texture;

pub use lens::LensRenderer;
pub use renderer::{FrameInfo, RenderSettings, Renderer, TextureFilter};
pub use scene::{benchmark_scene, Extent, Patch, Scene};
pub use texture::{Addressing, Texture};
