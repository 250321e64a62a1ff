//! Mesh URIs to files, as ROS tools resolve them: `package://<pkg>/<rest>` through
//! `ROS_PACKAGE_PATH`, the `share/<pkg>` folders of `AMENT_PREFIX_PATH` and `CMAKE_PREFIX_PATH`,
//! and the nearest ancestor folder of the URDF named `<pkg>` or holding `<pkg>`'s package.xml;
//! `file://` and plain paths (relative ones against the URDF's folder).

use std::path::{Path, PathBuf};

/// How deep below a `ROS_PACKAGE_PATH` entry packages are looked for (rospack crawls the tree;
/// a bound keeps a wrong entry such as `/` from scanning the disk).
const CRAWL_DEPTH: usize = 4;

/// The places `package://` URIs are looked up in, read once from the environment.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PackagePaths {
    /// `ROS_PACKAGE_PATH` entries (each a package or a folder of packages).
    pub ros_package_path: Vec<PathBuf>,
    /// `AMENT_PREFIX_PATH` then `CMAKE_PREFIX_PATH` entries (packages at `<prefix>/share/<pkg>`).
    pub prefixes: Vec<PathBuf>,
}

impl PackagePaths {
    /// The search paths of this process's environment.
    pub fn from_env() -> Self {
        let split = |var: &str| -> Vec<PathBuf> {
            std::env::var_os(var)
                .map(|v| {
                    std::env::split_paths(&v)
                        .filter(|p| !p.as_os_str().is_empty())
                        .collect()
                })
                .unwrap_or_default()
        };
        let mut prefixes = split("AMENT_PREFIX_PATH");
        prefixes.extend(split("CMAKE_PREFIX_PATH"));
        PackagePaths {
            ros_package_path: split("ROS_PACKAGE_PATH"),
            prefixes,
        }
    }
}

/// A mesh URI that names no existing file: the URI and every place looked in.
#[derive(Debug, Clone, PartialEq)]
pub struct Unresolved {
    pub uri: String,
    pub searched: Vec<String>,
}

impl std::fmt::Display for Unresolved {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "mesh '{}' not found (searched: {})",
            self.uri,
            self.searched.join("; ")
        )
    }
}

/// Resolves `uri` for a URDF in folder `urdf_dir`: the file, or what was searched.
pub fn resolve_uri(
    uri: &str,
    urdf_dir: &Path,
    paths: &PackagePaths,
) -> Result<PathBuf, Unresolved> {
    let mut searched = Vec::new();
    if let Some(rest) = uri.strip_prefix("package://") {
        let (pkg, sub) = rest.split_once('/').unwrap_or((rest, ""));
        for dir in package_dirs(pkg, urdf_dir, paths, &mut searched) {
            let file = dir.join(sub);
            if file.is_file() {
                return Ok(file);
            }
            searched.push(format!(
                "{} (package '{pkg}' found, no such file)",
                file.display()
            ));
        }
    } else {
        let f = uri.strip_prefix("file://").unwrap_or(uri);
        let p = Path::new(f);
        let file = if p.is_absolute() {
            p.to_path_buf()
        } else {
            urdf_dir.join(p)
        };
        if file.is_file() {
            return Ok(file);
        }
        searched.push(file.display().to_string());
    }
    Err(Unresolved {
        uri: uri.to_string(),
        searched,
    })
}

/// Every folder that is package `pkg`, in ROS's order of precedence; `searched` gets each place
/// looked in that held no such package.
fn package_dirs(
    pkg: &str,
    urdf_dir: &Path,
    paths: &PackagePaths,
    searched: &mut Vec<String>,
) -> Vec<PathBuf> {
    let mut found = Vec::new();
    if paths.ros_package_path.is_empty() {
        searched.push("ROS_PACKAGE_PATH (unset)".into());
    }
    for entry in &paths.ros_package_path {
        match crawl(entry, pkg, CRAWL_DEPTH) {
            Some(d) => found.push(d),
            None => searched.push(format!("ROS_PACKAGE_PATH entry {}", entry.display())),
        }
    }
    if paths.prefixes.is_empty() {
        searched.push("AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH (unset)".into());
    }
    for prefix in &paths.prefixes {
        let d = prefix.join("share").join(pkg);
        if d.is_dir() {
            found.push(d);
        } else {
            searched.push(d.display().to_string());
        }
    }
    match ancestor_package(urdf_dir, pkg) {
        Some(d) => found.push(d),
        None => searched.push(format!(
            "ancestors of {} (none named '{pkg}' or holding its package.xml)",
            urdf_dir.display()
        )),
    }
    found
}

/// The package's name in `dir/package.xml`, if that file exists and names one.
fn package_name(dir: &Path) -> Option<String> {
    let text =
        crate::bounded::read_to_string(&dir.join("package.xml"), crate::bounded::MAX_TEXT_BYTES)
            .ok()?;
    let doc = roxmltree::Document::parse(&text).ok()?;
    let name = doc
        .root_element()
        .children()
        .find(|c| c.has_tag_name("name"))?
        .text()?
        .trim()
        .to_string();
    Some(name)
}

/// True when `dir` is package `pkg`: its package.xml names it, or it has none and is named so.
fn is_package(dir: &Path, pkg: &str) -> bool {
    match package_name(dir) {
        Some(name) => name == pkg,
        None => dir.file_name().is_some_and(|n| n == pkg),
    }
}

/// The nearest folder at or above `start` that is package `pkg`.
fn ancestor_package(start: &Path, pkg: &str) -> Option<PathBuf> {
    let start = start.canonicalize().unwrap_or_else(|_| start.to_path_buf());
    start
        .ancestors()
        .find(|d| is_package(d, pkg))
        .map(Path::to_path_buf)
}

/// Package `pkg` at or below `dir` (breadth first, `depth` levels); a package's own subfolders
/// are not entered, as rospack does not.
fn crawl(dir: &Path, pkg: &str, depth: usize) -> Option<PathBuf> {
    let mut level = vec![dir.to_path_buf()];
    for _ in 0..=depth {
        let mut next = Vec::new();
        for d in level {
            if !d.is_dir() {
                continue;
            }
            if is_package(&d, pkg) {
                return Some(d);
            }
            if d.join("package.xml").is_file() {
                continue;
            }
            let Ok(entries) = std::fs::read_dir(&d) else {
                continue;
            };
            let mut subs: Vec<PathBuf> = entries
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect();
            subs.sort();
            next.extend(subs);
        }
        level = next;
    }
    None
}
