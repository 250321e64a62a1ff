//! Controllers, one module per family.

pub mod classic;
