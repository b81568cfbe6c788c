//! Arbitrary output variables: what the camera ray's first hit is, besides the light it
//! brings back, for denoisers and compositing.
//!
//! Every camera sample's primary ray is traced once more, by [`first_hit`], before the
//! integrator gets it, so the AOVs are the same whatever integrator renders the image,
//! and a render that asks for none pays nothing. Each is the mean of its samples' values
//! over the pixel's samples, summed in the film's exact fixed point like the image:
//!
//! ```text
//! albedo  (1 - kt) D of the side hit, with its texture; through delta-only surfaces
//!         (mirrors, sharp glass) the ray follows the sampled delta lobe, to at most
//!         MAX_DELTA_CHAIN bounces, and the albedo is the product of the lobes' weights
//!         f |cos| / p times the albedo of the first surface that is not delta-only
//! normal  the shading normal at the first hit, world space, on the side facing the ray
//! depth   the distance along the primary ray to the first hit
//! spp     the number of samples the pixel holds
//! ```
//!
//! A ray that hits nothing gives 0 to albedo, normal and depth (the mean over a pixel
//! whose samples partly miss is the coverage-weighted mean); the chain through delta
//! surfaces ending in nothing gives albedo 0, and one still going after
//! `MAX_DELTA_CHAIN` bounces gives the product of the lobe weights so far (the chain's
//! specular colour). Normals are means of unit vectors, not normalised again.

use crate::base::Rgb;
use crate::film::Film;
use crate::geometry::Ray;
use crate::integrator::Counters;
use crate::material::{TransportMode, scattering_cosine};
use crate::sampler::Rng;
use crate::world::World;
use glam::Vec3;

/// Delta bounces the albedo follows at most (a ray caught between two mirrors ends).
pub const MAX_DELTA_CHAIN: u32 = 8;

/// One output variable besides the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Aov {
    /// First-hit diffuse colour.
    Albedo = 0,
    /// First-hit shading normal.
    Normal = 1,
    /// Distance to the first hit.
    Depth = 2,
    /// Samples per pixel.
    Spp = 3,
}

impl Aov {
    /// Every AOV, in the order files and viewers list them.
    pub const ALL: [Aov; 4] = [Aov::Albedo, Aov::Normal, Aov::Depth, Aov::Spp];

    /// The name on the command line, in channel names and in file names.
    pub fn name(self) -> &'static str {
        match self {
            Aov::Albedo => "albedo",
            Aov::Normal => "normal",
            Aov::Depth => "depth",
            Aov::Spp => "spp",
        }
    }

    /// The channels' suffixes: `albedo.R`, `normal.X`, `depth.Z`, `spp.Y`.
    pub fn channels(self) -> &'static [&'static str] {
        match self {
            Aov::Albedo => &["R", "G", "B"],
            Aov::Normal => &["X", "Y", "Z"],
            Aov::Depth => &["Z"],
            Aov::Spp => &["Y"],
        }
    }

    fn bit(self) -> u8 {
        1 << (self as u8)
    }
}

/// A set of AOVs; it lists them in [`Aov::ALL`]'s order whatever order they were asked in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AovSet(u8);

impl AovSet {
    /// No AOV.
    pub const NONE: AovSet = AovSet(0);

    /// Whether `aov` is in the set.
    pub fn contains(self, aov: Aov) -> bool {
        self.0 & aov.bit() != 0
    }

    /// The set with `aov` added.
    pub fn with(self, aov: Aov) -> AovSet {
        AovSet(self.0 | aov.bit())
    }

    /// Whether the set is empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The AOVs in the set, in [`Aov::ALL`]'s order.
    pub fn iter(self) -> impl Iterator<Item = Aov> {
        Aov::ALL.into_iter().filter(move |a| self.contains(*a))
    }

    /// Whether some AOV needs the first hit of every camera sample (all but `spp`).
    pub fn needs_first_hit(self) -> bool {
        self.iter().any(|a| a != Aov::Spp)
    }

    /// The set as one byte, for state files.
    pub fn bits(self) -> u8 {
        self.0
    }

    /// The set of a byte written by [`AovSet::bits`]; None for bits that name no AOV.
    pub fn from_bits(bits: u8) -> Option<AovSet> {
        let all = Aov::ALL.iter().fold(0, |b, a| b | a.bit());
        (bits & !all == 0).then_some(AovSet(bits))
    }
}

impl std::fmt::Display for AovSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_empty() {
            return f.write_str("none");
        }
        let names: Vec<&str> = self.iter().map(Aov::name).collect();
        f.write_str(&names.join(","))
    }
}

/// A list of AOVs that does not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadAovList(String);

impl std::str::FromStr for AovSet {
    type Err = BadAovList;
    /// Parses a comma-separated list such as `albedo,normal,depth,spp`.
    fn from_str(s: &str) -> Result<AovSet, BadAovList> {
        let mut set = AovSet::NONE;
        for word in s.split(',').map(str::trim) {
            let Some(aov) = Aov::ALL.into_iter().find(|a| a.name() == word) else {
                let known: Vec<&str> = Aov::ALL.iter().map(|a| a.name()).collect();
                return Err(BadAovList(format!(
                    "unknown AOV `{word}` in `{s}`: the AOVs are {}",
                    known.join(", ")
                )));
            };
            set = set.with(aov);
        }
        Ok(set)
    }
}

/// What one camera sample's first hit gives the AOVs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FirstHit {
    /// Diffuse colour, through delta surfaces.
    pub albedo: Rgb,
    /// Shading normal on the side facing the ray (zero for a miss).
    pub normal: Vec3,
    /// Distance along the ray (zero for a miss).
    pub depth: f32,
}

/// The first hit of the primary ray `ray`; `rng` chooses the delta lobes the albedo
/// follows (a stream of its own, so that the integrator's numbers are untouched).
/// Every ray traced is counted.
#[inline(never)]
pub fn first_hit(world: &World, ray: Ray, rng: &mut Rng, counters: &mut Counters) -> FirstHit {
    counters.rays += 1;
    let Some(sp) = world.intersect(&ray) else { return FirstHit::default() };
    let wo = -ray.d;
    let bsdf = world.bsdf(&sp, wo);
    let depth = (sp.p - ray.o).length();
    let normal = bsdf.normal();
    // Through delta-only surfaces the albedo is what lies behind them, as the lobes
    // weigh it: denoisers then see the edges of what a mirror shows.
    let (mut sp, mut wo, mut bsdf, mut weight) = (sp, wo, bsdf, Rgb::ONE);
    let mut bounces = 0;
    let albedo = loop {
        // A surface that does not scatter (an emitter's, say) has no diffuse colour.
        if bsdf.is_black() || !bsdf.is_delta_only() {
            break weight * bsdf.diffuse_reflectance();
        }
        if bounces == MAX_DELTA_CHAIN {
            break weight;
        }
        let (u_lobe, u_dir) = (rng.uniform(), rng.uniform2());
        let Some(s) = bsdf.sample(wo, u_lobe, u_dir, TransportMode::Radiance) else { break Rgb::ZERO };
        weight *= s.f * (scattering_cosine(&sp, wo, s.wi, TransportMode::Radiance) / s.pdf);
        bounces += 1;
        counters.rays += 1;
        let Some(next) = world.intersect(&world.spawn(&sp, s.wi)) else { break Rgb::ZERO };
        (sp, wo) = (next, -s.wi);
        bsdf = world.bsdf(&sp, wo);
    };
    FirstHit { albedo, normal, depth }
}

/// The fixed-point sums of the AOVs of every pixel that need them (`spp` needs none).
#[derive(Clone, Debug, PartialEq)]
pub struct AovFilms {
    /// The AOVs asked for.
    pub set: AovSet,
    /// Albedo sums, if asked for.
    pub albedo: Option<Film>,
    /// Normal sums (x, y, z), if asked for.
    pub normal: Option<Film>,
    /// Depth sums (in the first channel; the others stay zero), if asked for.
    pub depth: Option<Film>,
}

impl AovFilms {
    /// Empty sums for the AOVs of `set`.
    pub fn new(set: AovSet, width: u32, height: u32) -> AovFilms {
        let film = |a: Aov| set.contains(a).then(|| Film::new(width, height));
        AovFilms { set, albedo: film(Aov::Albedo), normal: film(Aov::Normal), depth: film(Aov::Depth) }
    }

    /// The films, with the AOV each holds, in [`Aov::ALL`]'s order.
    pub fn films(&self) -> impl Iterator<Item = (Aov, &Film)> {
        [(Aov::Albedo, &self.albedo), (Aov::Normal, &self.normal), (Aov::Depth, &self.depth)]
            .into_iter()
            .filter_map(|(a, f)| f.as_ref().map(|f| (a, f)))
    }

    /// The films, mutably, with the AOV each holds.
    pub fn films_mut(&mut self) -> impl Iterator<Item = (Aov, &mut Film)> {
        [(Aov::Albedo, &mut self.albedo), (Aov::Normal, &mut self.normal), (Aov::Depth, &mut self.depth)]
            .into_iter()
            .filter_map(|(a, f)| f.as_mut().map(|f| (a, f)))
    }

    /// Adds sums of the same AOVs and size.
    pub fn merge(&mut self, other: &AovFilms) {
        for ((_, a), (_, b)) in self.films_mut().zip(other.films()) {
            a.merge(b);
        }
    }
}

/// The per-sample values of one first hit, as the three films' samples, by [`Aov`]
/// number (albedo, normal, depth).
pub fn sample_values(hit: &FirstHit) -> [Rgb; 3] {
    [hit.albedo, hit.normal, Rgb::new(hit.depth, 0.0, 0.0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_parse_in_any_order_and_print_in_one() {
        let a: AovSet = "spp,albedo, depth".parse().expect("parses");
        let b: AovSet = "depth,spp,albedo,albedo".parse().expect("parses");
        assert_eq!(a, b);
        assert_eq!(a.to_string(), "albedo,depth,spp");
        assert_eq!(a.iter().collect::<Vec<_>>(), vec![Aov::Albedo, Aov::Depth, Aov::Spp]);
        assert!(a.needs_first_hit());
        assert!(!"spp".parse::<AovSet>().expect("parses").needs_first_hit());
        let e = "albedo,colour".parse::<AovSet>().unwrap_err().to_string();
        assert!(e.contains("unknown AOV `colour`") && e.contains("albedo, normal, depth, spp"), "{e}");
        assert!("".parse::<AovSet>().is_err());
        assert_eq!(AovSet::from_bits(a.bits()), Some(a));
        assert_eq!(AovSet::from_bits(0x80), None);
        assert_eq!(AovSet::NONE.to_string(), "none");
    }
}
