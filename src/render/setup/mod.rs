//! What a render starts from: its options, the scene and camera, the context
//! every stage reads, and the stop condition.

pub(crate) mod bound_search;
pub(crate) mod camera;
pub(crate) mod context;
pub(crate) mod framing;
pub(crate) mod options;
pub(crate) mod scene;
pub(crate) mod stop;
