//! Reading user-named files with a size bound: a path such as `/dev/zero` or a named pipe has
//! no length to check beforehand, so the bound is applied while reading.

use std::io::Read;
use std::path::Path;

/// Largest world, model or package file read as text (16 MiB).
pub const MAX_TEXT_BYTES: u64 = 16 * 1024 * 1024;

/// Largest data file (CSV reference or plan) read (256 MiB).
pub const MAX_DATA_BYTES: u64 = 256 * 1024 * 1024;

/// The file's text, or an error when it is longer than `max` bytes, not UTF-8 or unreadable.
pub fn read_to_string(path: &Path, max: u64) -> std::io::Result<String> {
    let bytes = read(path, max)?;
    String::from_utf8(bytes).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "stream did not contain valid UTF-8",
        )
    })
}

/// The file's bytes, or an error when it is longer than `max` bytes or unreadable.
pub fn read(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    let file = std::fs::File::open(path)?;
    if file.metadata()?.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "is a folder, not a file",
        ));
    }
    let mut bytes = Vec::new();
    file.take(max + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("longer than the limit of {max} bytes"),
        ));
    }
    Ok(bytes)
}

/// A mesh file's bytes, at most [`MAX_DATA_BYTES`] (the mesh loader's reader).
pub fn read_mesh(path: &Path) -> std::io::Result<Vec<u8>> {
    read(path, MAX_DATA_BYTES)
}
