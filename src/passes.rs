//! How a render is divided: into passes over the whole image (so that any prefix of
//! passes is a valid image), and into parts (disjoint subsets of every pixel's samples,
//! rendered on different machines and merged exactly).
//!
//! Pass `k` holds the camera samples `[S_k, S_{k+1})` of every pixel, where the pass
//! sizes are [`pass_sizes`]. For the depository integrators it also
//! traces its share of light paths: after pass `k`, each light has traced
//! `ceil(r * S_{k+1} / spp)` of its `r` paths, so light work keeps step with camera work
//! and the depositories (normalized by the paths traced so far) are valid at every
//! pass. Both divisions depend on the settings only, never on the machine, the time or
//! the part, which is what makes resumed and merged renders identical to one render.
//!
//! Under adaptive sampling a pass gives its `S_{k+1} - S_k` samples only to the pixels
//! chosen before it, each taking its own next samples; the light paths of the pass are
//! traced all the same, so the depositories keep this schedule.

use std::ops::Range;

/// The largest pass of an ordinary render: the passes' fixed costs stay small.
pub const LARGEST_PASS: u64 = 64;
/// The largest pass of a render that stops at a target error: it looks at its error
/// after every pass, and so stops at most 8 samples per pixel late.
pub const LARGEST_TARGET_PASS: u64 = 8;

/// Splits `spp` samples into passes: a first pass of one sample (a quick full preview),
/// then doubling passes of at most [`LARGEST_PASS`].
pub fn pass_sizes(spp: u64) -> Vec<u64> {
    pass_sizes_up_to(spp, LARGEST_PASS)
}

/// Splits `spp` samples into passes: a first pass of one sample, then doubling passes
/// of at most `largest`.
pub fn pass_sizes_up_to(spp: u64, largest: u64) -> Vec<u64> {
    let mut out = Vec::new();
    let mut left = spp;
    let mut n = 1;
    while left > 0 {
        let k = n.min(left);
        out.push(k);
        left -= k;
        n = (n * 2).min(largest.max(1));
    }
    out
}

/// One pass: which samples of each pixel, and which light paths of each light.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pass {
    /// Sample indices (of every pixel's sequence) this pass renders.
    pub samples: Range<u64>,
    /// Light path indices (of every light) this pass traces; empty without a light pass.
    pub light: Range<u64>,
}

/// The passes of a render, fixed by the samples per pixel and the light paths per light.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Schedule {
    /// The passes, in order.
    pub passes: Vec<Pass>,
}

impl Schedule {
    /// The passes of `spp` samples per pixel, with `rays_per_light` light paths per light
    /// for the depository integrators (None: no light pass).
    pub fn new(spp: u64, rays_per_light: Option<u64>) -> Schedule {
        Schedule::with_largest_pass(spp, rays_per_light, LARGEST_PASS)
    }

    /// As [`Schedule::new`], with passes of at most `largest` samples.
    pub fn with_largest_pass(spp: u64, rays_per_light: Option<u64>, largest: u64) -> Schedule {
        let mut passes = Vec::new();
        let mut start = 0u64;
        let mut light_done = 0u64;
        for n in pass_sizes_up_to(spp, largest) {
            let end = start + n;
            let light_end = match rays_per_light {
                // Rounding up gives every pass at least one path in all, so that no
                // pass looks into empty depositories.
                Some(r) => (r as u128 * end as u128).div_ceil(spp.max(1) as u128) as u64,
                None => 0,
            };
            passes.push(Pass { samples: start..end, light: light_done..light_end.max(light_done) });
            light_done = light_end.max(light_done);
            start = end;
        }
        Schedule { passes }
    }

    /// Number of passes.
    pub fn len(&self) -> usize {
        self.passes.len()
    }

    /// Whether there are no passes (0 samples per pixel).
    pub fn is_empty(&self) -> bool {
        self.passes.is_empty()
    }

    /// Samples per pixel in the first `passes` passes of part `subset`.
    pub fn samples_before(&self, passes: usize, subset: Subset) -> u64 {
        self.passes.iter().take(passes).map(|p| subset.samples_in(p.samples.clone()).len()).sum()
    }
}

/// Part `index` of `count`: the samples whose index is congruent to `index` modulo
/// `count`, in every pixel and every pass.
///
/// Interleaving (rather than cutting the sample range into blocks) gives every part an
/// equal share of every pass and of every stratification cell whenever a cell holds at
/// least `count` samples, so each part is a well-spread image of its own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Subset {
    /// Which part, from 0.
    pub index: u32,
    /// How many parts.
    pub count: u32,
}

impl Default for Subset {
    fn default() -> Self {
        Subset::ALL
    }
}

impl std::fmt::Display for Subset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// A part written other than `I/N` with 0 <= I < N.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadSubset(String);

impl std::str::FromStr for Subset {
    type Err = BadSubset;
    /// Parses `i/n` (parts are numbered from 0).
    fn from_str(s: &str) -> Result<Subset, BadSubset> {
        let bad = |msg: String| BadSubset(msg);
        let (i, n) = s.split_once('/').ok_or_else(|| bad(format!("expected I/N (e.g. 0/4), not `{s}`")))?;
        let index: u32 = i.trim().parse().map_err(|_| bad(format!("bad part number `{i}` in `{s}`")))?;
        let count: u32 = n.trim().parse().map_err(|_| bad(format!("bad part count `{n}` in `{s}`")))?;
        if count == 0 {
            return Err(bad(format!("`{s}`: the part count must be at least 1")));
        }
        if index >= count {
            let last = count - 1;
            return Err(bad(format!(
                "`{s}`: parts are numbered from 0, so the part number must be 0 to {last}"
            )));
        }
        Ok(Subset { index, count })
    }
}

impl Subset {
    /// The whole render.
    pub const ALL: Subset = Subset { index: 0, count: 1 };

    /// The samples of `range` that belong to this part.
    pub fn samples_in(self, range: Range<u64>) -> SampleSet {
        let (i, n) = (self.index as u64, self.count.max(1) as u64);
        let first = range.start + (i + n - range.start % n) % n;
        SampleSet { first, end: range.end.max(first), step: n }
    }
}

/// Sample indices `first, first + step, ...` below `end`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SampleSet {
    /// The first index.
    pub first: u64,
    /// One past the last index that may belong.
    pub end: u64,
    /// Distance between indices (at least 1).
    pub step: u64,
}

impl SampleSet {
    /// Every index of a range.
    pub fn range(range: Range<u64>) -> SampleSet {
        SampleSet { first: range.start, end: range.end.max(range.start), step: 1 }
    }

    /// The indices, in increasing order.
    #[inline]
    pub fn iter(&self) -> std::iter::StepBy<Range<u64>> {
        (self.first..self.end).step_by(self.step.max(1) as usize)
    }

    /// How many indices there are.
    pub fn len(&self) -> u64 {
        if self.first >= self.end { 0 } else { (self.end - 1 - self.first) / self.step.max(1) + 1 }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_cover_every_sample_and_light_path_once() {
        for spp in [1, 2, 16, 64, 100, 1000] {
            for r in [1, 7, 1000, 1_000_003] {
                let s = Schedule::new(spp, Some(r));
                let mut next = (0, 0);
                for p in &s.passes {
                    assert_eq!(p.samples.start, next.0);
                    assert_eq!(p.light.start, next.1);
                    assert!(p.light.end >= 1, "every pass sees some light");
                    next = (p.samples.end, p.light.end);
                }
                assert_eq!(next, (spp, r));
            }
        }
        assert!(Schedule::new(16, None).passes.iter().all(|p| p.light.is_empty()));
    }

    #[test]
    fn parts_split_every_pass_exactly() {
        let s = Schedule::new(100, None);
        for n in 1..6u32 {
            for p in &s.passes {
                let mut all: Vec<u64> = (0..n)
                    .flat_map(|i| Subset { index: i, count: n }.samples_in(p.samples.clone()).iter())
                    .collect();
                all.sort_unstable();
                assert_eq!(all, p.samples.clone().collect::<Vec<_>>());
                for i in 0..n {
                    let set = Subset { index: i, count: n }.samples_in(p.samples.clone());
                    assert_eq!(set.len() as usize, set.iter().count());
                }
            }
        }
    }

    #[test]
    fn part_numbers_parse_and_are_checked() {
        assert_eq!("2/4".parse::<Subset>(), Ok(Subset { index: 2, count: 4 }));
        assert!("4/4".parse::<Subset>().unwrap_err().to_string().contains("0 to 3"));
        assert!("1/0".parse::<Subset>().is_err());
        assert!("x".parse::<Subset>().is_err());
    }
}
