//! Checkpoints and part files: the accumulated state of a render, in a small versioned
//! binary format.
//!
//! Both kinds hold the exact fixed-point film and splat sums (never an image, so that
//! continuing or merging them is exact), those of the AOVs and of the odd samples when
//! the render keeps them, the samples of every pixel under adaptive sampling, a fingerprint of everything that affects the
//! image, and which passes and which part they hold. Checkpoints also hold the
//! depositories of the backward integrators, so that a resumed render goes on with the
//! very same light.
//!
//! Layout (all integers little-endian):
//!
//! ```text
//! magic     8 bytes  "RFSTATE\0"
//! version   u32      FORMAT_VERSION
//! kind      u8       1 = checkpoint, 2 = part
//! length    u64      bytes in the whole file, checksum included
//! fingerprint        (see Fingerprint::write)
//! part      u32 u32  index, count
//! passes    u32 u32  passes done, passes in all
//! seconds   f64      rendering time of all runs so far
//! samples   u64      samples per pixel taken
//! counters  u64 u64  rays, dropped samples
//! light     u64 x3   light paths, deposits, light rays
//! film      u32 u32, then width * height * 3 zigzag LEB128 sums (camera samples)
//! splats    the same
//! aovs      u8 AOV bits (albedo 1, normal 2, depth 4, spp 8), then a film as above for
//!           each of albedo, normal, depth that is set (depth in the first sum)
//! halves    u8 (0: none; 1: the odd samples' film, then their splats)
//! counts    u8 (0: none; 1: width * height zigzag LEB128 samples per pixel)
//! deps      u8 (0: none; 1: u64 paths per light, u64 count, count x (u64 key, 3 x f64))
//! checksum  u64      FNV-1a of every byte before it
//! ```
//!
//! Sums are varints because most of an i128's bits are zero: files are about a third of
//! the raw size.

use crate::aov::AovFilms;
use crate::aov::AovSet;
use crate::base::fs::{FileError, write_atomically};
use crate::base::hash::fnv1a;
use crate::convergence::Sampling;
use crate::film::Film;
use crate::guiding::Guide;
use crate::integrator::Counters;
use crate::integrator::backward::LightPassStats;
use crate::integrator::depository::FluxMap;
use crate::passes::Subset;
use crate::render::{Accumulator, Keep, OddSums};
use crate::scene::{DepositorySettings, IntegratorKind};
use crate::world::LoadedScene;
use std::path::{Path, PathBuf};

/// First bytes of every checkpoint and part file.
pub const MAGIC: &[u8; 8] = b"RFSTATE\0";
/// The version of the layout this program reads and writes.
pub const FORMAT_VERSION: u32 = 4;
/// The usual extension of checkpoints.
pub const CHECKPOINT_EXTENSION: &str = "rfck";
/// The extension of part files.
pub const PART_EXTENSION: &str = "rfpart";

/// Bytes before the fingerprint: magic, version, kind, length.
const PREAMBLE: usize = 8 + 4 + 1 + 8;

/// Which kind of file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A render's state, to resume from.
    Checkpoint,
    /// A finished (or stopped) part of a render, to merge.
    Part,
}

impl Kind {
    fn code(self) -> u8 {
        match self {
            Kind::Checkpoint => 1,
            Kind::Part => 2,
        }
    }

    /// "checkpoint" or "part file".
    pub fn name(self) -> &'static str {
        match self {
            Kind::Checkpoint => "checkpoint",
            Kind::Part => "part file",
        }
    }
}

/// What is wrong with the bytes of a checkpoint or part file; reads after the file's
/// name ("`ck.rfck` is truncated: ...").
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FormatProblem {
    /// Not a state file at all.
    #[error("is not a rayfile checkpoint or part file (it does not start with RFSTATE)")]
    NotAStateFile,
    /// Too short for a header.
    #[error("is truncated: {0} bytes, not even a header")]
    NoHeader(usize),
    /// Written by another version of the layout.
    #[error("has format version {0}, but this rayfile reads version {FORMAT_VERSION} only")]
    Version(u32),
    /// Shorter than its header says.
    #[error("is truncated: {len} of {expected} bytes (was it copied or written completely?)")]
    Truncated {
        /// Bytes in the file.
        len: usize,
        /// Bytes its header announces.
        expected: u64,
    },
    /// Damaged contents.
    #[error("is corrupt: {0}")]
    Corrupt(Corruption),
}

/// What a damaged state file holds wrongly.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Corruption(pub String);

impl From<String> for Corruption {
    fn from(s: String) -> Corruption {
        Corruption(s)
    }
}

/// Why a checkpoint or part file could not be read, written or resumed from.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// Reading or writing failed.
    #[error(transparent)]
    File(#[from] FileError),
    /// The file's bytes are not a valid state.
    #[error("`{}` {problem}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: FormatProblem,
    },
    /// A checkpoint that cannot be read back.
    #[error("cannot resume: checkpoint `{}` {problem}; delete it to start afresh", path.display())]
    Unresumable {
        /// The checkpoint.
        path: PathBuf,
        /// What is wrong.
        problem: FormatProblem,
    },
    /// A part file given as a checkpoint.
    #[error(
        "cannot resume from `{}`: it is a {}, not a checkpoint; give --checkpoint a file of its own",
        path.display(),
        kind.name()
    )]
    NotACheckpoint {
        /// The file.
        path: PathBuf,
        /// What it is.
        kind: Kind,
    },
    /// A checkpoint of another render.
    #[error(
        "cannot resume from `{}`: it was saved for a different render:\n  {}\ndelete it to start afresh, or choose another --checkpoint file",
        path.display(),
        differences.join("\n  ")
    )]
    OtherRender {
        /// The checkpoint.
        path: PathBuf,
        /// What differs, one line each.
        differences: Vec<String>,
    },
    /// A checkpoint of another part of the samples.
    #[error(
        "cannot resume from `{}`: it holds part {saved} of the samples, but this render is part {wanted}",
        path.display()
    )]
    OtherPart {
        /// The checkpoint.
        path: PathBuf,
        /// Its part.
        saved: Subset,
        /// This render's part.
        wanted: Subset,
    },
    /// A checkpoint whose state this render's schedule cannot have made.
    #[error("cannot resume from `{}`: it is corrupt: {problem}", path.display())]
    Inconsistent {
        /// The checkpoint.
        path: PathBuf,
        /// What does not fit.
        problem: String,
    },
}

/// Everything that affects the image of a render: if two renders have equal
/// fingerprints, their sample sums can be continued or added.
#[derive(Clone, Debug, PartialEq)]
pub struct Fingerprint {
    /// The program's version (another build may trace different paths).
    pub renderer: String,
    /// FNV-1a of the scene file's bytes.
    pub scene_hash: u64,
    /// Each file the scene names (textures, then meshes), as `texture NAME` or
    /// `mesh NAME` with the name as written, and FNV-1a of its bytes.
    pub files: Vec<(String, u64)>,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Samples per stratification cell (`#N` or `--samples`).
    pub samples_per_cell: u32,
    /// Stratification cells across and down a pixel.
    pub strata: (u32, u32),
    /// Samples per pixel.
    pub spp: u64,
    /// Seed of the random streams.
    pub seed: u64,
    /// Largest number of scattering events.
    pub max_depth: u32,
    /// Russian roulette probability (0: none).
    pub russian_roulette: f32,
    /// The integrator's name.
    pub integrator: String,
    /// Depository texels across and down, and light paths per light (0 when none).
    pub depositories: (u32, u32, u64),
    /// Number of passes (follows from the samples per pixel).
    pub passes: u32,
    /// The AOVs whose sums are kept.
    pub aovs: AovSet,
    /// How samples are spent: uniform, with error estimates, adaptive to a target.
    pub sampling: Sampling,
    /// How next-event estimation chooses lights, as the render resolved it (`power` or
    /// `tree`).
    pub light_sampler: String,
    /// Whether camera paths are guided (`on` or `off`), as the render resolved it.
    pub guiding: String,
}

impl Fingerprint {
    /// The fingerprint of a render of `loaded` with these effective settings (the
    /// scene's files by the hashes taken when they were loaded).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        loaded: &LoadedScene,
        width: u32,
        height: u32,
        samples_per_cell: u32,
        path: crate::world::PathSettings,
        integrator: IntegratorKind,
        depositories: Option<DepositorySettings>,
        seed: u64,
        passes: u32,
    ) -> Fingerprint {
        let s = &loaded.file.scene.settings;
        let (scene, assets) = (&loaded.file.scene, &loaded.assets);
        let textures = scene
            .textures
            .iter()
            .zip(assets.textures.iter())
            .map(|(t, tex)| (format!("texture {}", t.name), tex.file_hash));
        let meshes =
            scene.meshes.iter().zip(&assets.mesh_hashes).map(|(m, &h)| (format!("mesh {}", m.name), h));
        let files = textures.chain(meshes).collect();
        let name = integrator.name();
        let depositories = depositories.map_or((0, 0, 0), |d| (d.width, d.height, d.rays_per_light));
        Fingerprint {
            renderer: env!("CARGO_PKG_VERSION").to_string(),
            scene_hash: fnv1a(loaded.file.source.as_bytes()),
            files,
            width,
            height,
            samples_per_cell,
            strata: (s.strata_x, s.strata_y),
            spp: samples_per_cell as u64 * s.strata_x as u64 * s.strata_y as u64,
            seed,
            max_depth: path.max_depth,
            russian_roulette: path.russian_roulette,
            integrator: name.to_string(),
            depositories,
            passes,
            aovs: AovSet::NONE,
            sampling: Sampling::Uniform,
            light_sampler: "power".to_string(),
            guiding: "off".to_string(),
        }
    }

    /// This fingerprint for a render whose camera paths are guided (`on`) or not.
    pub fn with_guiding(self, on: bool) -> Fingerprint {
        Fingerprint { guiding: if on { "on" } else { "off" }.to_string(), ..self }
    }

    /// This fingerprint for a render whose next-event estimation chooses lights by the
    /// light tree (`tree`) or by power.
    pub fn with_light_tree(self, tree: bool) -> Fingerprint {
        let light_sampler = if tree { "tree" } else { "power" }.to_string();
        Fingerprint { light_sampler, ..self }
    }

    /// This fingerprint for a render that keeps the AOVs `aovs` and spends its samples
    /// by `sampling`.
    pub fn with_outputs(self, aovs: AovSet, sampling: Sampling) -> Fingerprint {
        Fingerprint { aovs, sampling, ..self }
    }

    /// Each field as (name, value) for messages; the scene's files one by one.
    fn fields(&self) -> Vec<(String, String)> {
        let mut f = vec![
            ("renderer version".to_string(), self.renderer.clone()),
            ("scene file".to_string(), format!("{:016x}", self.scene_hash)),
            ("number of files the scene names".to_string(), self.files.len().to_string()),
        ];
        for (i, (name, hash)) in self.files.iter().enumerate() {
            f.push((format!("file {i}"), format!("{name} with hash {hash:016x}")));
        }
        let (dw, dh, dr) = self.depositories;
        f.extend([
            ("resolution".to_string(), format!("{}x{}", self.width, self.height)),
            ("samples per cell".to_string(), self.samples_per_cell.to_string()),
            ("strata".to_string(), format!("{} x {}", self.strata.0, self.strata.1)),
            ("samples per pixel".to_string(), self.spp.to_string()),
            ("seed".to_string(), self.seed.to_string()),
            ("max depth".to_string(), self.max_depth.to_string()),
            ("russian roulette".to_string(), self.russian_roulette.to_string()),
            ("integrator".to_string(), self.integrator.clone()),
            (
                "depositories".to_string(),
                if dr == 0 { "none".to_string() } else { format!("{dw} x {dh} texels, {dr} rays per light") },
            ),
            ("passes".to_string(), self.passes.to_string()),
            ("AOVs".to_string(), self.aovs.to_string()),
            ("sampling".to_string(), self.sampling.describe()),
            ("light sampler".to_string(), self.light_sampler.clone()),
            ("guiding".to_string(), self.guiding.clone()),
        ]);
        f
    }

    /// What differs between `self` (described as `ours`) and `other` (`theirs`), one
    /// line per field: e.g. "seed: 3 in `ck.rfck`, 4 in this render". Empty when equal.
    pub fn differences(&self, ours: &str, other: &Fingerprint, theirs: &str) -> Vec<String> {
        if self == other {
            return Vec::new();
        }
        let (a, b) = (self.fields(), other.fields());
        // Compared by name, so that a texture present on one side only is reported too.
        let mut names: Vec<&str> = a.iter().map(|f| f.0.as_str()).collect();
        for (n, _) in &b {
            if !names.contains(&n.as_str()) {
                names.push(n);
            }
        }
        let value = |f: &[(String, String)], name: &str| -> String {
            f.iter().find(|x| x.0 == name).map_or("none".to_string(), |x| x.1.clone())
        };
        let mut out = Vec::new();
        for name in names {
            let (va, vb) = (value(&a, name), value(&b, name));
            if va == vb {
                continue;
            }
            if name == "scene file" {
                out.push(format!(
                    "scene file: its contents hash to {vb} in {theirs}, {va} in {ours} (the scene was edited, or is another one)"
                ));
            } else {
                out.push(format!("{name}: {vb} in {theirs}, {va} in {ours}"));
            }
        }
        if out.is_empty() {
            out.push("the settings differ".to_string());
        }
        out
    }

    fn write(&self, w: &mut Vec<u8>) {
        put_str(w, &self.renderer);
        put_u64(w, self.scene_hash);
        put_u32(w, self.files.len() as u32);
        for (name, hash) in &self.files {
            put_str(w, name);
            put_u64(w, *hash);
        }
        put_u32(w, self.width);
        put_u32(w, self.height);
        put_u32(w, self.samples_per_cell);
        put_u32(w, self.strata.0);
        put_u32(w, self.strata.1);
        put_u64(w, self.spp);
        put_u64(w, self.seed);
        put_u32(w, self.max_depth);
        put_u32(w, self.russian_roulette.to_bits());
        put_str(w, &self.integrator);
        put_u32(w, self.depositories.0);
        put_u32(w, self.depositories.1);
        put_u64(w, self.depositories.2);
        put_u32(w, self.passes);
        w.push(self.aovs.bits());
        match self.sampling {
            Sampling::Uniform => w.push(0),
            Sampling::Estimated => w.push(1),
            Sampling::Adaptive { target_error } => {
                w.push(2);
                put_u64(w, target_error.to_bits());
            }
        }
        put_str(w, &self.light_sampler);
        put_str(w, &self.guiding);
    }

    fn read(r: &mut Reader) -> Result<Fingerprint, Corruption> {
        let renderer = r.string("renderer version")?;
        let scene_hash = r.u64("scene hash")?;
        let n = r.u32("file count")? as usize;
        // Each file takes at least 12 bytes: refuse counts the file cannot hold before
        // allocating for them.
        r.need(n.saturating_mul(12), "files")?;
        let mut files = Vec::with_capacity(n);
        for _ in 0..n {
            files.push((r.string("file name")?, r.u64("file hash")?));
        }
        Ok(Fingerprint {
            renderer,
            scene_hash,
            files,
            width: r.u32("width")?,
            height: r.u32("height")?,
            samples_per_cell: r.u32("samples per cell")?,
            strata: (r.u32("strata")?, r.u32("strata")?),
            spp: r.u64("samples per pixel")?,
            seed: r.u64("seed")?,
            max_depth: r.u32("max depth")?,
            russian_roulette: f32::from_bits(r.u32("russian roulette")?),
            integrator: r.string("integrator")?,
            depositories: (r.u32("depositories")?, r.u32("depositories")?, r.u64("depositories")?),
            passes: r.u32("passes")?,
            aovs: {
                let bits = r.u8("AOVs")?;
                AovSet::from_bits(bits).ok_or_else(|| Corruption(format!("unknown AOV bits {bits:#x}")))?
            },
            sampling: match r.u8("sampling")? {
                0 => Sampling::Uniform,
                1 => Sampling::Estimated,
                2 => Sampling::Adaptive { target_error: f64::from_bits(r.u64("target error")?) },
                k => return Err(format!("unknown sampling {k}").into()),
            },
            light_sampler: r.string("light sampler")?,
            guiding: r.string("guiding")?,
        })
    }
}

/// The depositories as saved: paths traced per light and the flux of every texel that
/// received light.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedDepositories {
    /// Light paths traced from each light.
    pub paths: u64,
    /// (texel key, flux sums), by key.
    pub flux: Vec<(u64, [f64; 3])>,
}

/// A render's state as written to, or read from, a checkpoint or part file.
#[derive(Clone, Debug)]
pub struct Saved {
    /// Checkpoint or part.
    pub kind: Kind,
    /// What was rendered.
    pub fingerprint: Fingerprint,
    /// Which part of the samples.
    pub subset: Subset,
    /// Passes finished (of `fingerprint.passes`).
    pub passes_done: u32,
    /// Rendering time of all runs so far.
    pub seconds: f64,
    /// Film and splat sums, samples per pixel and counters.
    pub acc: Accumulator,
    /// Light pass counts.
    pub light: LightPassStats,
    /// Depositories (checkpoints of the backward integrators only).
    pub deps: Option<SavedDepositories>,
    /// Path guiding's distributions (checkpoints of guided renders only).
    pub guide: Option<Guide>,
}

impl Saved {
    /// Whether every pass of this part was rendered.
    pub fn complete(&self) -> bool {
        self.passes_done >= self.fingerprint.passes
    }
}

/// The state of a render in progress, borrowed for writing.
pub struct View<'a> {
    /// Checkpoint or part.
    pub kind: Kind,
    /// What is rendered.
    pub fingerprint: &'a Fingerprint,
    /// Which part.
    pub subset: Subset,
    /// Passes finished.
    pub passes_done: u32,
    /// Rendering time of all runs so far.
    pub seconds: f64,
    /// Sums so far.
    pub acc: &'a Accumulator,
    /// Light pass counts so far.
    pub light: LightPassStats,
    /// The depositories (paths traced per light, flux per texel), for checkpoints of
    /// the backward integrators.
    pub deps: Option<(u64, &'a FluxMap)>,
    /// Path guiding's distributions, for checkpoints of guided renders.
    pub guide: Option<&'a Guide>,
}

impl View<'_> {
    /// The file's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let film_bytes = self.acc.film.sum.len() * 3 * 8;
        let mut w = Vec::with_capacity(PREAMBLE + 256 + 2 * film_bytes);
        w.extend_from_slice(MAGIC);
        put_u32(&mut w, FORMAT_VERSION);
        w.push(self.kind.code());
        put_u64(&mut w, 0); // the length, filled in below
        self.fingerprint.write(&mut w);
        put_u32(&mut w, self.subset.index);
        put_u32(&mut w, self.subset.count);
        put_u32(&mut w, self.passes_done);
        put_u32(&mut w, self.fingerprint.passes);
        put_u64(&mut w, self.seconds.to_bits());
        put_u64(&mut w, self.acc.samples);
        put_u64(&mut w, self.acc.counters.rays);
        put_u64(&mut w, self.acc.counters.dropped);
        put_u64(&mut w, self.light.paths);
        put_u64(&mut w, self.light.deposits);
        put_u64(&mut w, self.light.rays);
        put_film(&mut w, &self.acc.film);
        put_film(&mut w, &self.acc.splats);
        put_outputs(&mut w, self.acc);
        match self.deps {
            None => w.push(0),
            Some((paths, flux)) => {
                w.push(1);
                put_u64(&mut w, paths);
                // Sorted, so that equal states give equal files.
                let mut entries: Vec<(&u64, &[f64; 3])> = flux.iter().collect();
                entries.sort_unstable_by_key(|e| *e.0);
                put_u64(&mut w, entries.len() as u64);
                for (k, v) in entries {
                    put_u64(&mut w, *k);
                    v.iter().for_each(|c| put_u64(&mut w, c.to_bits()));
                }
            }
        }
        match self.guide {
            None => w.push(0),
            Some(guide) => {
                w.push(1);
                guide.encode(&mut w);
            }
        }
        let len = (w.len() + 8) as u64;
        w[PREAMBLE - 8..PREAMBLE].copy_from_slice(&len.to_le_bytes());
        let sum = fnv1a(&w);
        put_u64(&mut w, sum);
        w
    }

    /// Writes the file atomically (a reader never sees half of it).
    pub fn save(&self, path: &Path) -> Result<(), StateError> {
        Ok(write_atomically(path, &self.encode())?)
    }
}

/// Reads a checkpoint or part file; every problem is an error naming the file.
pub fn load(path: &Path) -> Result<Saved, StateError> {
    let data = crate::base::fs::read(path)?;
    decode(&data).map_err(|problem| StateError::Invalid { path: path.to_path_buf(), problem })
}

/// Parses a checkpoint or part file's bytes. Errors read after the file's name.
pub fn decode(data: &[u8]) -> Result<Saved, FormatProblem> {
    use FormatProblem::Corrupt;
    let corrupt = |what: String| Corrupt(Corruption(what));
    if data.len() < MAGIC.len() || &data[..MAGIC.len()] != MAGIC {
        return Err(FormatProblem::NotAStateFile);
    }
    if data.len() < PREAMBLE {
        return Err(FormatProblem::NoHeader(data.len()));
    }
    let mut r = Reader { data, pos: MAGIC.len() };
    let version = r.u32("version").map_err(Corrupt)?;
    if version != FORMAT_VERSION {
        return Err(FormatProblem::Version(version));
    }
    let kind = match r.u8("kind").map_err(Corrupt)? {
        1 => Kind::Checkpoint,
        2 => Kind::Part,
        k => return Err(corrupt(format!("unknown kind {k}"))),
    };
    let len = r.u64("length").map_err(Corrupt)?;
    if (data.len() as u64) < len {
        return Err(FormatProblem::Truncated { len: data.len(), expected: len });
    }
    if data.len() as u64 != len {
        return Err(corrupt(format!("{} bytes, but its header says {len}", data.len())));
    }
    let body = data.len() - 8;
    let mut sum = [0u8; 8];
    sum.copy_from_slice(&data[body..]);
    if fnv1a(&data[..body]) != u64::from_le_bytes(sum) {
        return Err(corrupt("its checksum does not match its contents".into()));
    }
    let mut r = Reader { data: &data[..body], pos: PREAMBLE };
    let parse = |r: &mut Reader| -> Result<Saved, Corruption> {
        let fingerprint = Fingerprint::read(r)?;
        let subset = Subset { index: r.u32("part index")?, count: r.u32("part count")? };
        if subset.count == 0 || subset.index >= subset.count {
            return Err(format!("part {subset} does not exist").into());
        }
        let passes_done = r.u32("passes done")?;
        let passes = r.u32("passes")?;
        if passes != fingerprint.passes || passes_done > passes {
            return Err(format!("{passes_done} of {passes} passes done").into());
        }
        let seconds = f64::from_bits(r.u64("seconds")?);
        let samples = r.u64("samples")?;
        let counters = Counters { rays: r.u64("rays")?, dropped: r.u64("dropped samples")? };
        let light = LightPassStats {
            paths: r.u64("light paths")?,
            deposits: r.u64("deposits")?,
            rays: r.u64("light rays")?,
        };
        let size = (fingerprint.width, fingerprint.height);
        let film = r.film("film", size)?;
        let splats = r.film("splats", size)?;
        let mut acc = Accumulator { film, splats, samples, counters, ..Accumulator::new(0, 0) };
        r.outputs(&mut acc, size)?;
        if acc.keep() != keep_of(&fingerprint) {
            return Err("the sums it holds do not match its AOVs and sampling".to_string().into());
        }
        let deps = match r.u8("depository flag")? {
            0 => None,
            1 => {
                let paths = r.u64("depository paths")?;
                let n = r.u64("depository size")?;
                let n = usize::try_from(n).map_err(|_| Corruption("depository size overflows".into()))?;
                r.need(n.saturating_mul(32), "depositories")?;
                let mut flux = Vec::with_capacity(n);
                for _ in 0..n {
                    let k = r.u64("texel key")?;
                    let v = [r.u64("flux")?, r.u64("flux")?, r.u64("flux")?].map(f64::from_bits);
                    flux.push((k, v));
                }
                Some(SavedDepositories { paths, flux })
            }
            f => return Err(format!("unknown depository flag {f}").into()),
        };
        let guide = match r.u8("guide flag")? {
            0 => None,
            1 => {
                let (guide, rest) =
                    Guide::decode(&r.data[r.pos..]).map_err(|e| Corruption(format!("guide: {e}")))?;
                r.pos = r.data.len() - rest.len();
                Some(guide)
            }
            f => return Err(format!("unknown guide flag {f}").into()),
        };
        if r.pos != r.data.len() {
            return Err(format!("{} bytes left over after the data", r.data.len() - r.pos).into());
        }
        Ok(Saved { kind, fingerprint, subset, passes_done, seconds, acc, light, deps, guide })
    };
    parse(&mut r).map_err(Corrupt)
}

/// Reads the checkpoint at `path` to resume a render with this fingerprint and part:
/// None when there is no such file (the render starts afresh), an error naming what
/// differs when it was saved for another render, or when it is damaged.
pub fn resume(
    path: &Path,
    fingerprint: &Fingerprint,
    subset: Subset,
    schedule: &crate::passes::Schedule,
) -> Result<Option<Saved>, StateError> {
    match std::fs::metadata(path) {
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(FileError::new("read checkpoint", path, e).into()),
    }
    let path_buf = path.to_path_buf();
    let saved = match load(path) {
        Ok(saved) => saved,
        Err(StateError::Invalid { path, problem }) => return Err(StateError::Unresumable { path, problem }),
        Err(e) => return Err(e),
    };
    if saved.kind != Kind::Checkpoint {
        return Err(StateError::NotACheckpoint { path: path_buf, kind: saved.kind });
    }
    let shown = format!("`{}`", path.display());
    let differences = fingerprint.differences("this render", &saved.fingerprint, &shown);
    if !differences.is_empty() {
        return Err(StateError::OtherRender { path: path_buf, differences });
    }
    if saved.subset != subset {
        return Err(StateError::OtherPart { path: path_buf, saved: saved.subset, wanted: subset });
    }
    // The state must be one that this schedule produces: the samples of the passes
    // done, and the light of those passes (or of one more, whose camera pass was cut).
    let done = saved.passes_done as usize;
    let expect = schedule.samples_before(done, subset);
    if saved.acc.samples != expect {
        let problem = format!("{} samples per pixel after {done} passes, not {expect}", saved.acc.samples);
        return Err(StateError::Inconsistent { path: path_buf, problem });
    }
    if let Some(n) = saved.acc.pixel_samples.as_ref().and_then(|n| n.iter().max())
        && *n > expect
    {
        let problem = format!("a pixel holds {n} samples after {done} passes of {expect}");
        return Err(StateError::Inconsistent { path: path_buf, problem });
    }
    let light_ends = |k: usize| if k == 0 { 0 } else { schedule.passes[k - 1].light.end };
    let uses_light = fingerprint.depositories.2 > 0;
    let light_ok = match &saved.deps {
        None => !uses_light,
        Some(d) => {
            uses_light
                && (d.paths == light_ends(done) || (done < schedule.len() && d.paths == light_ends(done + 1)))
        }
    };
    if !light_ok {
        let problem = format!("its depositories do not match {done} passes");
        return Err(StateError::Inconsistent { path: path_buf, problem });
    }
    if saved.guide.is_some() != (fingerprint.guiding == "on") {
        let problem = "its guide does not match its guiding".to_string();
        return Err(StateError::Inconsistent { path: path_buf, problem });
    }
    Ok(Some(saved))
}

fn put_u32(w: &mut Vec<u8>, v: u32) {
    w.extend_from_slice(&v.to_le_bytes());
}

fn put_u64(w: &mut Vec<u8>, v: u64) {
    w.extend_from_slice(&v.to_le_bytes());
}

fn put_str(w: &mut Vec<u8>, s: &str) {
    put_u32(w, s.len() as u32);
    w.extend_from_slice(s.as_bytes());
}

/// Zigzag LEB128: small magnitudes of either sign take few bytes.
fn put_i128(w: &mut Vec<u8>, v: i128) {
    let mut z = ((v << 1) ^ (v >> 127)) as u128;
    loop {
        let b = (z & 0x7f) as u8;
        z >>= 7;
        if z == 0 {
            w.push(b);
            return;
        }
        w.push(b | 0x80);
    }
}

fn put_film(w: &mut Vec<u8>, f: &Film) {
    put_u32(w, f.width);
    put_u32(w, f.height);
    for px in &f.sum {
        px.iter().for_each(|&c| put_i128(w, c));
    }
}

/// What an accumulator of a render with this fingerprint keeps besides the image.
pub fn keep_of(fingerprint: &Fingerprint) -> Keep {
    Keep {
        aovs: fingerprint.aovs,
        halves: fingerprint.sampling.keeps_halves(),
        pixel_samples: fingerprint.sampling.is_adaptive(),
    }
}

/// The sums besides the image's: the AOV films (a flag byte, then the films in
/// [`crate::aov::Aov::ALL`]'s order), the odd samples' film and splats (a flag, then the
/// two), and the samples per pixel (a flag, then one LEB128 count per pixel).
fn put_outputs(w: &mut Vec<u8>, acc: &Accumulator) {
    w.push(acc.aovs.set.bits());
    for (_, film) in acc.aovs.films() {
        put_film(w, film);
    }
    w.push(u8::from(acc.odd.is_some()));
    if let Some(odd) = &acc.odd {
        put_film(w, &odd.film);
        put_film(w, &odd.splats);
    }
    w.push(u8::from(acc.pixel_samples.is_some()));
    for &n in acc.pixel_samples.iter().flatten() {
        put_i128(w, n as i128);
    }
}

/// Reads fields in order, checking every length against the data.
struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn need(&self, n: usize, what: &str) -> Result<(), Corruption> {
        if self.data.len() - self.pos < n {
            Err(format!("it ends at byte {} while reading the {what}", self.data.len()).into())
        } else {
            Ok(())
        }
    }

    fn bytes(&mut self, n: usize, what: &str) -> Result<&[u8], Corruption> {
        self.need(n, what)?;
        let b = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(b)
    }

    fn u8(&mut self, what: &str) -> Result<u8, Corruption> {
        Ok(self.bytes(1, what)?[0])
    }

    fn u32(&mut self, what: &str) -> Result<u32, Corruption> {
        let b = self.bytes(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self, what: &str) -> Result<u64, Corruption> {
        let mut a = [0u8; 8];
        a.copy_from_slice(self.bytes(8, what)?);
        Ok(u64::from_le_bytes(a))
    }

    fn string(&mut self, what: &str) -> Result<String, Corruption> {
        let n = self.u32(what)? as usize;
        let b = self.bytes(n, what)?;
        String::from_utf8(b.to_vec()).map_err(|_| format!("the {what} is not UTF-8").into())
    }

    fn i128(&mut self, what: &str) -> Result<i128, Corruption> {
        let mut z: u128 = 0;
        // 19 groups of 7 bits hold 128 bits; a longer run is corruption.
        for i in 0..19 {
            let b = self.u8(what)?;
            z |= ((b & 0x7f) as u128) << (7 * i);
            if b & 0x80 == 0 {
                return Ok(((z >> 1) as i128) ^ -((z & 1) as i128));
            }
        }
        Err(format!("a {what} value is too long").into())
    }

    /// What [`put_outputs`] wrote, into `acc`.
    fn outputs(&mut self, acc: &mut Accumulator, size: (u32, u32)) -> Result<(), Corruption> {
        let bits = self.u8("AOV flags")?;
        let set =
            AovSet::from_bits(bits).ok_or_else(|| Corruption(format!("unknown AOV flags {bits:#x}")))?;
        acc.aovs = AovFilms::new(set, 0, 0);
        for (aov, film) in acc.aovs.films_mut() {
            *film = self.film(&format!("{} film", aov.name()), size)?;
        }
        acc.odd = match self.u8("halves flag")? {
            0 => None,
            1 => Some(OddSums { film: self.film("odd film", size)?, splats: self.film("odd splats", size)? }),
            f => return Err(format!("unknown halves flag {f}").into()),
        };
        acc.pixel_samples = match self.u8("sample count flag")? {
            0 => None,
            1 => {
                let n = size.0 as usize * size.1 as usize;
                self.need(n, "sample counts")?;
                let counts = (0..n).map(|_| self.i128("sample count")).collect::<Result<Vec<_>, _>>()?;
                let counts = counts.into_iter().map(u64::try_from).collect::<Result<Vec<_>, _>>();
                Some(counts.map_err(|_| Corruption("a sample count is out of range".into()))?)
            }
            f => return Err(format!("unknown sample count flag {f}").into()),
        };
        Ok(())
    }

    fn film(&mut self, what: &str, size: (u32, u32)) -> Result<Film, Corruption> {
        let (w, h) = (self.u32(what)?, self.u32(what)?);
        if (w, h) != size {
            return Err(
                format!("the {what} is {w} x {h}, but the resolution is {} x {}", size.0, size.1).into()
            );
        }
        let n = (w as usize).checked_mul(h as usize).ok_or_else(|| format!("the {what} size overflows"))?;
        // Every sum takes at least one byte: refuse a size the file cannot hold before
        // allocating for it.
        self.need(n.saturating_mul(3), what)?;
        let mut sum = Vec::with_capacity(n);
        for _ in 0..n {
            sum.push([self.i128(what)?, self.i128(what)?, self.i128(what)?]);
        }
        Ok(Film { width: w, height: h, sum })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fingerprint() -> Fingerprint {
        Fingerprint {
            renderer: "0.1.0".into(),
            scene_hash: 42,
            files: vec![("texture grid.png".into(), 7)],
            width: 3,
            height: 2,
            samples_per_cell: 4,
            strata: (2, 2),
            spp: 16,
            seed: 5,
            max_depth: 16,
            russian_roulette: 0.1,
            integrator: "backward".into(),
            depositories: (8, 8, 1000),
            passes: 5,
            aovs: "albedo,depth,spp".parse().expect("AOVs"),
            sampling: Sampling::Adaptive { target_error: 0.005 },
            light_sampler: "tree".into(),
            guiding: "off".into(),
        }
    }

    fn state() -> (Fingerprint, Accumulator, FluxMap) {
        let fp = fingerprint();
        let mut acc = Accumulator::keeping(3, 2, keep_of(&fp));
        for (i, px) in acc.film.sum.iter_mut().enumerate() {
            *px = [i as i128 * 1_000_000_007, -(i as i128), i128::MAX >> i];
        }
        acc.splats.sum[4] = [i128::MIN, 0, 1];
        for (k, (_, film)) in acc.aovs.films_mut().enumerate() {
            film.sum[1] = [k as i128 + 1, -7, 1 << 40];
        }
        let odd = acc.odd.as_mut().expect("halves");
        odd.film.sum[2] = [5, 6, -7];
        odd.splats.sum[5] = [i128::MAX, 0, 3];
        acc.pixel_samples = Some(vec![7, 3, 0, 7, 1, 6]);
        acc.samples = 7;
        acc.counters.rays = 99;
        let mut flux = FluxMap::default();
        flux.insert(3, [1.5, -0.0, f64::MAX]);
        flux.insert(1, [0.25, 2.0, 3.0]);
        (fp, acc, flux)
    }

    fn view<'a>(fp: &'a Fingerprint, acc: &'a Accumulator, flux: &'a FluxMap) -> View<'a> {
        View {
            kind: Kind::Checkpoint,
            fingerprint: fp,
            subset: Subset { index: 1, count: 3 },
            passes_done: 2,
            seconds: 1.25,
            acc,
            light: LightPassStats { paths: 1, deposits: 2, rays: 3 },
            deps: Some((321, flux)),
            guide: None,
        }
    }

    #[test]
    fn round_trip_keeps_every_bit() {
        let (fp, acc, deps) = state();
        let bytes = view(&fp, &acc, &deps).encode();
        let back = decode(&bytes).unwrap();
        assert_eq!(back.fingerprint, fp);
        assert_eq!(back.acc.film, acc.film);
        assert_eq!(back.acc.splats, acc.splats);
        assert_eq!(back.acc.aovs, acc.aovs);
        assert_eq!(back.acc.aovs.films().count(), 2);
        assert_eq!(back.acc.odd, acc.odd);
        assert_eq!(back.acc.pixel_samples, acc.pixel_samples);
        assert_eq!((back.acc.samples, back.acc.counters.rays), (7, 99));
        assert_eq!(back.subset, Subset { index: 1, count: 3 });
        assert_eq!(back.passes_done, 2);
        let d = back.deps.unwrap();
        assert_eq!(d.paths, 321);
        assert_eq!(d.flux, vec![(1, [0.25, 2.0, 3.0]), (3, [1.5, -0.0, f64::MAX])]);
    }

    #[test]
    fn every_truncation_and_corruption_is_an_error() {
        let (fp, acc, deps) = state();
        let bytes = view(&fp, &acc, &deps).encode();
        for n in 0..bytes.len() {
            assert!(decode(&bytes[..n]).is_err(), "a file cut at {n} bytes was accepted");
        }
        let cut = decode(&bytes[..bytes.len() - 1]).unwrap_err();
        assert!(matches!(cut, FormatProblem::Truncated { .. }), "{cut}");
        assert!(cut.to_string().contains("truncated"));
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            assert!(decode(&b).is_err(), "a flipped bit at byte {i} was accepted");
        }
        assert_eq!(decode(b"hello").unwrap_err(), FormatProblem::NotAStateFile);
        assert!(FormatProblem::NotAStateFile.to_string().contains("not a rayfile"));
    }

    /// A guided render's checkpoint keeps its guide, every bit of it, and a damaged
    /// guide is an error.
    #[test]
    fn guides_round_trip() {
        let (fp, acc, deps) = state();
        let bounds = crate::geometry::Aabb { min: glam::Vec3::ZERO, max: glam::Vec3::ONE };
        let mut guide = Guide::new(bounds, 2.0);
        for i in 0..5000 {
            let t = i as f32 / 5000.0;
            let p = glam::Vec3::new(t, (t * 7.0).fract(), (t * 13.0).fract());
            let w = glam::Vec3::new((t * 40.0).sin(), (t * 40.0).cos(), 0.3).normalize();
            guide.record(guide.spot(p, glam::Vec3::Z), w, 1.0 + t);
        }
        guide.refine(1);
        let view = View { guide: Some(&guide), ..view(&fp, &acc, &deps) };
        let bytes = view.encode();
        let back = decode(&bytes).expect("decodes").guide.expect("a guide");
        let (mut a, mut b) = (Vec::new(), Vec::new());
        guide.encode(&mut a);
        back.encode(&mut b);
        assert_eq!(a, b);
        for n in (0..bytes.len()).step_by(7) {
            assert!(decode(&bytes[..n]).is_err(), "a file cut at {n} bytes was accepted");
        }
    }

    /// A file of the first version of the layout (without AOVs, halves or counts) is
    /// refused by its version number, before anything else is read.
    #[test]
    fn older_versions_are_refused_by_number() {
        let (fp, acc, deps) = state();
        let mut bytes = view(&fp, &acc, &deps).encode();
        bytes[8..12].copy_from_slice(&1u32.to_le_bytes());
        let e = decode(&bytes).unwrap_err();
        assert_eq!(e, FormatProblem::Version(1));
        assert_eq!(e.to_string(), "has format version 1, but this rayfile reads version 4 only");
    }

    /// Sums that the fingerprint's AOVs and sampling do not call for are corruption.
    #[test]
    fn outputs_must_match_the_fingerprint() {
        let (mut fp, acc, deps) = state();
        fp.aovs = AovSet::NONE;
        let e = decode(&view(&fp, &acc, &deps).encode()).unwrap_err();
        assert!(e.to_string().contains("do not match its AOVs and sampling"), "{e}");
    }

    #[test]
    fn differences_name_aovs_and_sampling() {
        let a = fingerprint();
        let b =
            Fingerprint { aovs: "normal".parse().expect("AOVs"), sampling: Sampling::Estimated, ..a.clone() };
        let d = a.differences("this render", &b, "`ck`");
        assert_eq!(
            d,
            vec![
                "AOVs: normal in `ck`, albedo,depth,spp in this render".to_string(),
                "sampling: uniform with error estimates in `ck`, adaptive to relMSE 0.005 in this render"
                    .to_string()
            ]
        );
    }

    #[test]
    fn differences_name_the_fields() {
        let a = fingerprint();
        let mut b = a.clone();
        b.seed = 6;
        b.files[0].1 = 8;
        let d = a.differences("this render", &b, "`ck`");
        assert_eq!(d.len(), 2, "{d:?}");
        assert!(d[0].starts_with("file 0: texture grid.png with hash 0000000000000008 in `ck`"), "{d:?}");
        assert!(d[1].contains("seed: 6 in `ck`, 5 in this render"), "{d:?}");
        let mut c = a.clone();
        c.files.clear();
        c.scene_hash = 1;
        c.width = 4;
        let d = a.differences("this render", &c, "`ck`");
        assert!(d.iter().any(|l| l.contains("scene file")), "{d:?}");
        assert!(d.iter().any(|l| l.starts_with("number of files")), "{d:?}");
        assert!(d.iter().any(|l| l.starts_with("resolution: 4x2")), "{d:?}");
        assert!(a.differences("a", &a.clone(), "b").is_empty());
    }
}
