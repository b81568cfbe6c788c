//! `rayfile merge`: adds the sums of part files rendered separately (`--passes i/n`)
//! into one image.
//!
//! Parts hold exact fixed-point sums of disjoint sample subsets, so adding them in any
//! order gives the very sums, and the very image, that one render of all the samples
//! gives.

use crate::checkpoint::{self, Fingerprint, Kind, PART_EXTENSION, StateError};
use crate::passes::Subset;
use crate::render::Accumulator;
use std::path::{Path, PathBuf};

/// The sum of some parts of a render.
pub struct Merged {
    /// Summed film and splat sums, samples per pixel and counters.
    pub acc: Accumulator,
    /// What was rendered (equal in every part).
    pub fingerprint: Fingerprint,
    /// Part count of the split.
    pub count: u32,
    /// Samples per pixel of a complete render.
    pub target_samples_per_pixel: u64,
    /// What the image lacks (missing or incomplete parts), one line each.
    pub warnings: Vec<String>,
}

/// Why parts could not be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// No file was given.
    #[error("merge needs at least one part file")]
    NoParts,
    /// A file could not be read.
    #[error(transparent)]
    State(#[from] StateError),
    /// A checkpoint among the parts.
    #[error(
        "`{}` is a {}, not a part file (parts are written by `rayfile render --passes I/N -o FILE.{PART_EXTENSION}`)",
        path.display(),
        kind.name()
    )]
    NotAPart {
        /// The file.
        path: PathBuf,
        /// What it is.
        kind: Kind,
    },
    /// Parts of two renders.
    #[error(
        "`{}` and `{}` are parts of different renders:\n  {}",
        first.display(),
        other.display(),
        differences.join("\n  ")
    )]
    OtherRender {
        /// The first part given.
        first: PathBuf,
        /// The part that differs from it.
        other: PathBuf,
        /// What differs, one line each.
        differences: Vec<String>,
    },
    /// Parts of two splits.
    #[error(
        "`{}` is part {subset} but `{}` is part {first_subset}: parts of different splits cannot be merged",
        other.display(),
        first.display()
    )]
    OtherSplit {
        /// The first part given.
        first: PathBuf,
        /// Its part.
        first_subset: Subset,
        /// The part of another split.
        other: PathBuf,
        /// Its part.
        subset: Subset,
    },
    /// The same part twice.
    #[error(
        "`{}` and `{}` both hold part {subset}: they overlap (the same samples would count twice)",
        first.display(),
        second.display()
    )]
    Overlap {
        /// One file.
        first: PathBuf,
        /// The other.
        second: PathBuf,
        /// The part both hold.
        subset: Subset,
    },
}

/// Reads and adds the part files `paths`. Refuses files that are not parts, parts of
/// different renders or splits, and overlapping parts, naming the files; missing and
/// incomplete parts only give warnings, since the sum is still a valid image.
pub fn merge_parts(paths: &[PathBuf]) -> Result<Merged, MergeError> {
    let first_path = paths.first().ok_or(MergeError::NoParts)?;
    let mut merged: Option<(Merged, Vec<Option<PathBuf>>)> = None;
    let mut first_subset = crate::passes::Subset::ALL;
    for path in paths {
        let part = checkpoint::load(path)?;
        if part.kind != Kind::Part {
            return Err(MergeError::NotAPart { path: path.clone(), kind: part.kind });
        }
        let Some((m, seen)) = merged.as_mut() else {
            let mut seen = vec![None; part.subset.count as usize];
            seen[part.subset.index as usize] = Some(path.clone());
            let complete = part.complete();
            let mut warnings = Vec::new();
            if !complete {
                warnings.push(incomplete(path, &part));
            }
            let count = part.subset.count;
            first_subset = part.subset;
            merged = Some((
                Merged {
                    target_samples_per_pixel: part.fingerprint.spp,
                    fingerprint: part.fingerprint,
                    acc: part.acc,
                    count,
                    warnings,
                },
                seen,
            ));
            continue;
        };
        let differences = part.fingerprint.differences(
            &format!("`{}`", path.display()),
            &m.fingerprint,
            &format!("`{}`", first_path.display()),
        );
        if !differences.is_empty() {
            return Err(MergeError::OtherRender {
                first: first_path.clone(),
                other: path.clone(),
                differences,
            });
        }
        if part.subset.count != m.count {
            return Err(MergeError::OtherSplit {
                first: first_path.clone(),
                first_subset,
                other: path.clone(),
                subset: part.subset,
            });
        }
        let slot = &mut seen[part.subset.index as usize];
        if let Some(other) = slot {
            return Err(MergeError::Overlap {
                first: other.clone(),
                second: path.clone(),
                subset: part.subset,
            });
        }
        *slot = Some(path.clone());
        if !part.complete() {
            m.warnings.push(incomplete(path, &part));
        }
        add(&mut m.acc, &part.acc);
    }
    let (mut m, seen) = merged.ok_or(MergeError::NoParts)?;
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_none())
        .map(|(i, _)| format!("{i}/{}", m.count))
        .collect();
    if !missing.is_empty() {
        m.warnings.insert(
            0,
            format!(
                "part{} {} {} missing: the image holds {} of {} samples per pixel",
                if missing.len() > 1 { "s" } else { "" },
                missing.join(", "),
                if missing.len() > 1 { "are" } else { "is" },
                m.acc.samples,
                m.target_samples_per_pixel
            ),
        );
    }
    Ok(m)
}

fn incomplete(path: &Path, part: &checkpoint::Saved) -> String {
    format!(
        "`{}` (part {}) holds {} of {} passes: it was stopped early",
        path.display(),
        part.subset,
        part.passes_done,
        part.fingerprint.passes
    )
}

/// Adds `b`'s sums and counts to `a` (of the same size and outputs).
pub fn add(a: &mut Accumulator, b: &Accumulator) {
    a.merge(b);
}
