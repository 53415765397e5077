//! # kamae-core
//!
//! The engine of Kamae, a pose finder for artists: sketch a stick figure, get back real 3D human
//! poses that match it, seen from the angle you drew. This crate has no GUI and no CLI; the app
//! (`kamae`) and the maintainers' tool (`kamae-builder`) are thin layers over it.
//!
//! ## Brief overview, bottom up
//! The modules are in layers (ARCHITECTURE.md, "Core's layers"): each uses only its own layer
//! and those below, so the list below can be read in order.
//! * Layer 0: [`joints`] (the ten major joints, their names and the order the app asks for
//!   them), [`feature`] (the 90-bit joint-order feature, the paper's "joint-order
//!   relationships"), [`view`] (camera directions, the paper's 24-view set and orthographic
//!   projection), [`fsutil`] (atomic file writes), [`display`] (numbers written for people,
//!   `1,234,567`), [`serde_bounds`] (deserialisers that never trust a length field) and
//!   [`yielding`] (long loops that give the core up every so often on a thread that asks).
//! * Layer 1: [`query`] (a partial sketch as a code plus mask, with the near-tie tolerance),
//!   [`skeleton`] (Acclaim skeletons, forward kinematics, normalised pose joints) and [`align`]
//!   (similarity fits that lay a result over the sketch, and 3D Procrustes).
//! * Layer 2: [`columns`] (every pose's joints column by column, and whitened, for scans over
//!   all poses) and [`ranges`] (the joint ranges the captures show, for the refinement).
//! * Layer 3: [`kernels`] (the scoring loops, compiled per CPU feature and chosen at run time).
//! * Layer 4: [`search`] (the bitset scan: top k distinct poses at their best view, plus the
//!   histogram).
//! * Layer 5: [`db`] (the pose database and its versioned, validated file format).
//! * Layer 6: [`fit`] (the continuous view fit that re-ranks candidates, the affine pool, and
//!   diversity).
//! * Layer 7: [`refine`] (bend a result into the pose that was drawn: joint angles of its own
//!   skeleton that put its joints on the sketch, within the ranges, near the captured pose).
//! * Layer 8: [`render`] (the tiny-skia thumbnail renderer, off the GPU, usable from any
//!   thread), [`bvh`] (a pose or the motion around it as a BVH file for Blender and other 3D
//!   tools) and [`synthetic`] (reproducible synthetic skeletons, databases and traced sketches
//!   for tests and benchmarks).
//!
//! Data flow: the builder turns AMC frames into [`db::NewPose`]s (channel values of a
//! [`skeleton::Skeleton`]); [`db::Database`] runs forward kinematics, turns each figure to face
//! +z, projects its ten joints from every [`view::View`] and stores one [`feature::Feature`] per
//! (pose, view) in a [`search::FeatureIndex`]. A sketch becomes a [`query::Query`]; the search
//! returns [`search::Hit`]s; [`render`] draws each hit's figure from its view.

pub mod align;
pub mod bvh;
pub mod columns;
pub mod db;
pub mod display;
pub mod feature;
pub mod fit;
pub mod fsutil;
pub mod joints;
pub mod kernels;
pub mod query;
pub mod ranges;
pub mod refine;
pub mod render;
pub mod search;
pub mod serde_bounds;
pub mod skeleton;
pub mod synthetic;
pub mod view;
pub mod yielding;

pub use db::Database;
pub use feature::Feature;
pub use joints::{INPUT_ORDER, JOINT_COUNT, Joint};
pub use kernels::{AffineKernel, FeatureKernel, Kernel};
pub use query::{Query, QueryOptions, Sketch};
pub use search::{FeatureIndex, Hit, SearchOptions, SearchResult};
pub use view::{View, ViewSet};
