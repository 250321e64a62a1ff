//! Profiles of the world file ([`ProfileSpec`]) turned into the controllers crate's [`Profile`],
//! with CSV columns read relative to the world file.

use super::schema::{InterpolationSpec, ProfileSpec};
use mpc_controllers::{Interpolation, Profile};
use std::path::{Path, PathBuf};

/// A profile that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// A number of the profile is NaN or infinite.
    #[error("numbers must be finite, got {0:?}")]
    NotFinite(Vec<f64>),
    /// The profile is inconsistent (e.g. table times not increasing).
    #[error("{0}")]
    Invalid(String),
    /// The CSV file cannot be read or has no such column.
    #[error("{}: {message}", file.display())]
    Csv {
        /// The file.
        file: PathBuf,
        /// What is wrong (with the line where known).
        message: String,
    },
}

impl ProfileSpec {
    /// The profile, with CSV files read relative to `dir`.
    pub fn to_profile(&self, dir: &Path) -> Result<Profile, ProfileError> {
        let interp = |i: &InterpolationSpec| match i {
            InterpolationSpec::Linear => Interpolation::Linear,
            InterpolationSpec::Hold => Interpolation::Hold,
            InterpolationSpec::Smooth => Interpolation::Smooth,
        };
        let p = match self {
            ProfileSpec::Constant { value } => Profile::Constant(*value),
            ProfileSpec::Step {
                time,
                before,
                after,
            } => Profile::Step {
                time: *time,
                before: *before,
                after: *after,
            },
            ProfileSpec::Sinusoid {
                amplitude,
                frequency,
                phase,
                offset,
            } => Profile::Sinusoid {
                amplitude: *amplitude,
                frequency: *frequency,
                phase: *phase,
                offset: *offset,
            },
            ProfileSpec::Piecewise {
                times,
                values,
                interpolation,
            } => Profile::Table {
                times: times.clone(),
                values: values.clone(),
                interpolation: interp(interpolation),
            },
            ProfileSpec::Csv {
                file,
                column,
                interpolation,
            } => {
                let (times, values) = read_csv_column(&dir.join(file), column)?;
                Profile::Table {
                    times,
                    values,
                    interpolation: interp(interpolation),
                }
            }
        };
        let nums: Vec<f64> = match &p {
            Profile::Constant(v) => vec![*v],
            Profile::Step {
                time,
                before,
                after,
            } => vec![*time, *before, *after],
            Profile::Sinusoid {
                amplitude,
                frequency,
                phase,
                offset,
            } => vec![*amplitude, *frequency, *phase, *offset],
            Profile::Table { .. } => vec![],
        };
        if nums.iter().any(|v| !v.is_finite()) {
            return Err(ProfileError::NotFinite(nums));
        }
        p.validate().map_err(ProfileError::Invalid)?;
        Ok(p)
    }
}

/// Reads column `column` against column `t` of a CSV file with a header row.
pub fn read_csv_column(path: &Path, column: &str) -> Result<(Vec<f64>, Vec<f64>), ProfileError> {
    let fail = |message: String| ProfileError::Csv {
        file: path.to_path_buf(),
        message,
    };
    let bytes = crate::bounded::read(path, crate::bounded::MAX_DATA_BYTES)
        .map_err(|e| fail(e.to_string()))?;
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    let headers = r.headers().map_err(|e| fail(e.to_string()))?.clone();
    let find = |name: &str| {
        headers
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| {
                fail(format!(
                    "no column '{name}' (columns: {})",
                    headers.iter().collect::<Vec<_>>().join(", ")
                ))
            })
    };
    let (it, ic) = (find("t")?, find(column)?);
    let (mut times, mut values) = (Vec::new(), Vec::new());
    for (row, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| fail(e.to_string()))?;
        let num = |i: usize| {
            rec.get(i)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .ok_or_else(|| {
                    fail(format!(
                        "line {}: column {}: not a number",
                        row + 2,
                        headers.get(i).unwrap_or("?")
                    ))
                })
        };
        times.push(num(it)?);
        values.push(num(ic)?);
    }
    Ok((times, values))
}
