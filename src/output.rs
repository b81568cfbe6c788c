//! The files a render writes: its image, and its AOVs either as layers of the same
//! OpenEXR file or as PFM files beside a PNG or PFM image.
//!
//! An EXR output holds every channel in one part: `R`, `G`, `B`, then `albedo.R`,
//! `albedo.G`, `albedo.B`, `normal.X`, `normal.Y`, `normal.Z`, `depth.Z`, `spp.Y` for the
//! AOVs asked for (readers group them into layers by the prefix). Beside `out.png` or
//! `out.pfm` go `out.albedo.pfm` and `out.normal.pfm` (colour PFM, three channels, as
//! Open Image Denoise's example tool reads them) and `out.depth.pfm` and `out.spp.pfm`
//! (greyscale PFM). Every file is written atomically.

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
    for (aov, channels) in aovs {
        let bytes = match channels.as_slice() {
            [one] => encode_pfm_grey(image.width, image.height, &one.values),
            three => {
                let pixels = (0..pixels)
                    .map(|i| std::array::from_fn(|c| three.get(c).map_or(0.0, |ch| ch.values[i])))
                    .collect();
                Image { width: image.width, height: image.height, pixels }.encode(Format::Pfm)?
            }
        };
        write_atomically(&aov_path(path, *aov), &bytes)?;
    }
    Ok(())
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
