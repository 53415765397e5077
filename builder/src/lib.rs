//! # kamae-builder
//!
//! The maintainers' side of Kamae: it turns motion-capture files into Kamae's pose database
//! (the `kamae-builder` command line tool is a thin layer over this library).
//!
//! * [`acclaim`]: reading Acclaim ASF skeletons and AMC motions (the CMU database's format) into
//!   [`kamae_core::skeleton::Skeleton`]s and [`acclaim::Motion`]s of channel values, with
//!   errors that name the file, the line and what was expected.
//! * [`located`]: the error at a file's line that the ASF/AMC and BVH readers share.
//! * [`build`]: the whole build, from folders of mocap files to the database file.
//! * [`export`]: a pose or the motion around it as BVH, with the reference joints that check
//!   an importer (`kamae-builder bvh`).
//! * [`bvh`]: reading BVH files into the same skeletons and channel values, with joint maps for
//!   the common namings, unit and up-axis detection, and the same kind of errors.

pub mod acclaim;
pub mod build;
pub mod bvh;
pub mod cmu;
pub mod dedup;
pub mod eval;
pub mod export;
pub mod inspect;
pub mod located;
pub mod query;
pub mod sketches;
