//! The same build-machine facts as the `tandem` crate's (`crates/tandem/build.rs`), for the
//! tests of this package that read `../shared/data`.

include!("../tandem/build.rs");
