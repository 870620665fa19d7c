//! From hits to pixels: per-pixel buffers, normals, lighting, shadows,
//! anti-aliasing, previews and the final image.

pub(crate) mod antialias;
pub(crate) mod image;
pub(crate) mod lighting;
pub(crate) mod normals;
pub(crate) mod occlusion;
pub(crate) mod pixels;
pub(crate) mod preview;
pub(crate) mod shadow;
