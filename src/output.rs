//! The files a render writes: its image, and its AOVs either as layers of the same
//! OpenEXR file or as PFM files beside a PNG or PFM image.
//!
//! An EXR output holds every channel in one part: `R`, `G`, `B`, then `albedo.R`,
//! `albedo.G`, `albedo.B`, `normal.X`, `normal.Y`, `normal.Z`, `depth.Z`, `spp.Y` for the
//! AOVs asked for (readers group them into layers by the prefix). Beside `out.png` or
//! `out.pfm` go `out.albedo.pfm` and `out.normal.pfm` (colour PFM, three channels, as
//! Open Image Denoise's example tool reads them) and `out.depth.pfm` and `out.spp.pfm`
//! (greyscale PFM). Every file is written atomically.
//!
//! A denoised render ([`write_denoised`]) writes the denoised image where the image goes
//! and keeps the noisy one beside it: as the layer `noisy.R`, `noisy.G`, `noisy.B` of an
//! EXR file, or as `out.noisy.png` or `out.noisy.pfm` beside the others. If denoising
//! failed, [`write_noisy`] writes the noisy image alone under that name, so that it is
//! not taken for a denoised one.

use crate::aov::Aov;
use crate::base::fs::write_atomically;
use crate::film::{Channel, Format, Image, ImageError, encode_exr_channels, encode_pfm_grey};
use crate::render::Accumulator;
use std::path::{Path, PathBuf};

/// The file beside an image `path` that holds `aov`: `out.png` gives `out.albedo.pfm`.
pub fn aov_path(path: &Path, aov: Aov) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!("{stem}.{}.pfm", aov.name()))
}

/// The files that [`write()`] makes for an image `path` (with `aovs` asked for): the
/// image itself, then the AOVs' files when they do not go into it.
pub fn files(path: &Path, aovs: crate::aov::AovSet) -> Result<Vec<PathBuf>, ImageError> {
    let mut out = vec![path.to_path_buf()];
    if Format::from_path(path)? != Format::Exr {
        out.extend(aovs.iter().map(|a| aov_path(path, a)));
    }
    Ok(out)
}

/// The file beside an image `path` that keeps the noisy image of a denoised render:
/// `out.png` gives `out.noisy.png`.
pub fn noisy_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    path.with_file_name(format!("{stem}.noisy{ext}"))
}

/// Writes the image of `acc` to `path` (its extension picks the format) with the AOVs it
/// keeps, as layers of an EXR file or as PFM files beside any other image.
pub fn write(acc: &Accumulator, path: &Path) -> Result<(), ImageError> {
    write_image(&acc.image(), &acc.aov_channels(), path)
}

/// Writes `image` to `path` (its extension picks the format) with the AOVs' channels
/// `aovs` (as [`Accumulator::aov_channels`] gives them), as [`write()`] does.
pub fn write_image(image: &Image, aovs: &[(Aov, Vec<Channel>)], path: &Path) -> Result<(), ImageError> {
    let format = Format::from_path(path)?;
    if aovs.is_empty() {
        return image.write(path);
    }
    let pixels = image.pixels.len();
    if let Some(c) = aovs.iter().flat_map(|(_, c)| c).find(|c| c.values.len() != pixels) {
        let message = format!("channel {} holds {} values, not {pixels}", c.name, c.values.len());
        return Err(ImageError::Encode { format: format.name(), message });
    }
    if format == Format::Exr {
        let mut channels = image.planes(["R", "G", "B"]);
        channels.extend(aovs.iter().flat_map(|(_, c)| c.iter().cloned()));
        let bytes = encode_exr_channels(image.width, image.height, &channels)?;
        return Ok(write_atomically(path, &bytes)?);
    }
    image.write(path)?;
    write_aov_files(image.width, image.height, aovs, path)
}

/// Writes a denoised render: `denoised` to `path`, and the noisy image of `acc` beside
/// it (an EXR file's `noisy` layer, or [`noisy_path`]), with the AOVs as [`write()`]
/// writes them. The noisy image is written first.
pub fn write_denoised(acc: &Accumulator, denoised: &Image, path: &Path) -> Result<(), ImageError> {
    if Format::from_path(path)? == Format::Exr {
        let bytes = encode_exr_channels(denoised.width, denoised.height, &denoised_channels(acc, denoised))?;
        return Ok(write_atomically(path, &bytes)?);
    }
    acc.image().write(&noisy_path(path))?;
    write_image(denoised, &acc.aov_channels(), path)
}

/// The channels of a denoised render, as its EXR file holds them: the denoised `R`, `G`,
/// `B`, the noisy `noisy.R`, `noisy.G`, `noisy.B`, then the AOVs'.
pub fn denoised_channels(acc: &Accumulator, denoised: &Image) -> Vec<Channel> {
    let mut channels = denoised.planes(["R", "G", "B"]);
    channels.extend(acc.image().planes(["noisy.R", "noisy.G", "noisy.B"]));
    channels.extend(acc.aov_channels().into_iter().flat_map(|(_, c)| c));
    channels
}

/// Writes the render of `acc`, whose denoising failed, without passing it off as
/// denoised: the noisy image to [`noisy_path`] (with an EXR file's AOV layers), the AOVs'
/// PFM files where [`write_denoised`] puts them. Returns the noisy image's file.
pub fn write_noisy(acc: &Accumulator, path: &Path) -> Result<PathBuf, ImageError> {
    let noisy = noisy_path(path);
    if Format::from_path(path)? == Format::Exr {
        write(acc, &noisy)?;
    } else {
        acc.image().write(&noisy)?;
        write_aov_files(acc.film.width, acc.film.height, &acc.aov_channels(), path)?;
    }
    Ok(noisy)
}

/// An AOV of three channels (albedo, normal) as an image; None if `acc` does not keep it.
pub fn aov_image(acc: &Accumulator, aov: Aov) -> Option<Image> {
    let (_, channels) = acc.aov_channels().into_iter().find(|(a, _)| *a == aov)?;
    Some(three_channels(acc.film.width, acc.film.height, &channels))
}

/// Up to three channels as the colour channels of an image (missing ones are zero).
fn three_channels(width: u32, height: u32, channels: &[Channel]) -> Image {
    let pixels = (0..width as usize * height as usize)
        .map(|i| std::array::from_fn(|c| channels.get(c).map_or(0.0, |ch| ch.values[i])))
        .collect();
    Image { width, height, pixels }
}

/// Writes the AOVs' channels `aovs` of a `width x height` image as PFM files beside the
/// image `path`.
fn write_aov_files(
    width: u32,
    height: u32,
    aovs: &[(Aov, Vec<Channel>)],
    path: &Path,
) -> Result<(), ImageError> {
    for (aov, channels) in aovs {
        let bytes = match channels.as_slice() {
            [one] => encode_pfm_grey(width, height, &one.values),
            three => three_channels(width, height, three).encode(Format::Pfm)?,
        };
        write_atomically(&aov_path(path, *aov), &bytes)?;
    }
    Ok(())
}

/// A render's image with the albedo and normal that guide a denoiser, as read back.
#[derive(Clone, Debug)]
pub struct GuidedImage {
    /// The (noisy) image.
    pub color: Image,
    /// Its albedo.
    pub albedo: Image,
    /// Its normals.
    pub normal: Image,
}

/// Why a render's files could not be read back for the denoiser.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// A file could not be read or decoded.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// A PNG file: 8-bit sRGB, not the linear image a denoiser needs.
    #[error("`{}` is an 8-bit PNG image; the denoiser reads the linear EXR or PFM image of a render", .0.display())]
    Png(PathBuf),
    /// An EXR file without an AOV's channels.
    #[error("`{}` has no {aov} channels ({channels}): render with --aov albedo,normal (or --denoise)", path.display())]
    MissingChannels {
        /// The file.
        path: PathBuf,
        /// The AOV.
        aov: &'static str,
        /// The channels looked for.
        channels: String,
    },
    /// A PFM image without an AOV's file beside it.
    #[error("`{}` has no {aov} beside it: `{}` does not exist; render with --aov albedo,normal (or --denoise)", image.display(), file.display())]
    MissingFile {
        /// The image.
        image: PathBuf,
        /// The AOV.
        aov: &'static str,
        /// The file looked for.
        file: PathBuf,
    },
}

/// Reads a render's image with its albedo and normal, as [`write()`] writes them: the
/// channels `R`, `G`, `B` (or `noisy.R`, ... where a denoised render kept its noisy
/// image), `albedo.*` and `normal.*` of an EXR file, or a PFM image and its
/// `.albedo.pfm` and `.normal.pfm` files (for `out.noisy.pfm`, those of `out.pfm`).
pub fn read_guided(path: &Path) -> Result<GuidedImage, ReadError> {
    match Format::from_path(path)? {
        Format::Png => Err(ReadError::Png(path.to_path_buf())),
        Format::Exr => read_guided_exr(path),
        Format::Pfm => {
            let aux = |aov: Aov| {
                let file = aov_path(path, aov);
                let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                let file = match stem.strip_suffix(".noisy") {
                    Some(base) if !file.exists() => {
                        aov_path(&path.with_file_name(format!("{base}.pfm")), aov)
                    }
                    _ => file,
                };
                if !file.exists() {
                    return Err(ReadError::MissingFile { image: path.to_path_buf(), aov: aov.name(), file });
                }
                Ok(Image::read_pfm(&file)?)
            };
            Ok(GuidedImage {
                color: Image::read_pfm(path)?,
                albedo: aux(Aov::Albedo)?,
                normal: aux(Aov::Normal)?,
            })
        }
    }
}

fn read_guided_exr(path: &Path) -> Result<GuidedImage, ReadError> {
    let (width, height, channels) = crate::film::read_exr_channels(path)?;
    let find = |prefix: &str, aov: &'static str, names: [&str; 3]| {
        let full: Vec<String> = names.iter().map(|n| format!("{prefix}{n}")).collect();
        let found: Option<Vec<Channel>> =
            full.iter().map(|n| channels.iter().find(|c| &c.name == n).cloned()).collect();
        found.map(|f| three_channels(width, height, &f)).ok_or_else(|| ReadError::MissingChannels {
            path: path.to_path_buf(),
            aov,
            channels: full.join(", "),
        })
    };
    let color = find("noisy.", "noisy", ["R", "G", "B"]).or_else(|_| find("", "colour", ["R", "G", "B"]))?;
    Ok(GuidedImage {
        color,
        albedo: find("albedo.", "albedo", ["R", "G", "B"])?,
        normal: find("normal.", "normal", ["X", "Y", "Z"])?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aov_files_go_beside_the_image() {
        assert_eq!(aov_path(Path::new("dir/out.png"), Aov::Albedo), Path::new("dir/out.albedo.pfm"));
        assert_eq!(aov_path(Path::new("out.pfm"), Aov::Spp), Path::new("out.spp.pfm"));
        let set = "depth,normal".parse().expect("AOVs");
        let f = files(Path::new("a.png"), set).expect("a format");
        assert_eq!(f, vec![PathBuf::from("a.png"), "a.normal.pfm".into(), "a.depth.pfm".into()]);
        assert_eq!(files(Path::new("a.exr"), set).expect("a format"), vec![PathBuf::from("a.exr")]);
        assert_eq!(noisy_path(Path::new("dir/out.png")), Path::new("dir/out.noisy.png"));
        assert_eq!(noisy_path(Path::new("out.v2.exr")), Path::new("out.v2.noisy.exr"));
    }

    #[test]
    fn channels_of_another_size_are_refused_before_any_file_is_written() {
        let dir = std::env::temp_dir().join(format!("rayfile-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a folder");
        let image = Image { width: 2, height: 1, pixels: vec![[0.5; 3]; 2] };
        let depth = vec![Channel { name: "depth.Z".into(), values: vec![1.0; 3] }];
        for name in ["out.pfm", "out.exr"] {
            let e =
                write_image(&image, &[(Aov::Depth, depth.clone())], &dir.join(name)).expect_err("refused");
            assert!(e.to_string().contains("channel depth.Z holds 3 values, not 2"), "{e}");
        }
        let left: Vec<_> = std::fs::read_dir(&dir).expect("a listing").collect();
        let _ = std::fs::remove_dir_all(&dir);
        assert!(left.is_empty(), "{left:?}");
    }
}
