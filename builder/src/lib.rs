//! # kamae-builder
//!
//! The maintainers' side of Kamae: it turns motion-capture files into Kamae's pose database
//! (the `kamae-builder` command line tool is a thin layer over this library).
//!
//! * [`acclaim`]: reading Acclaim ASF skeletons and AMC motions (the CMU database's format) into
//!   [`kamae_core::skeleton::Skeleton`]s and [`acclaim::Motion`]s of channel values, with
//!   errors that name the file, the line and what was expected.

pub mod acclaim;
pub mod build;
pub mod cmu;
pub mod dedup;
pub mod eval;
pub mod inspect;
pub mod query;
pub mod sketches;
