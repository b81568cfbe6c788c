//! Denoised images, by Intel Open Image Denoise (OIDN 2), loaded at run time.
//!
//! rayfile carries no denoiser of its own and does not link one: [`Denoiser::find`]
//! loads OIDN's library from where [`find`] says, so that everything else builds and
//! runs without it. The library gets one `RT` filter with the image as HDR colour and
//! the render's first-hit albedo and normal as guides, at the library's default (high)
//! quality, with `cleanAux` off: the albedo seen through glass follows one sampled
//! lobe per sample and is not noise-free, and on the test scenes this setting gave
//! the lowest error of the ones tried (`docs/output.md`). It is what OIDN's own
//! `oidnDenoise` does with an image, an albedo and a normal file.
//!
//! The library's failures (no device, out of memory) become [`DenoiseError`]s, and so
//! do inputs it would silently turn into garbage (values that are not finite).

pub mod ffi;
pub mod find;

use crate::aov::Aov;
use crate::film::Image;
use crate::render::Accumulator;
use std::sync::Arc;
use std::time::Instant;

pub use find::Source;

/// A loaded OIDN library.
#[derive(Clone, Debug)]
pub struct Denoiser {
    api: Arc<ffi::Api>,
    source: Source,
}

/// The images a denoise takes, all of one size.
#[derive(Clone, Copy, Debug)]
pub struct Inputs<'a> {
    /// The noisy image (linear, HDR).
    pub color: &'a Image,
    /// Its albedo (colours in [0, 1]).
    pub albedo: &'a Image,
    /// Its normals (components in [-1, 1]).
    pub normal: &'a Image,
}

/// A denoised image, and what it took.
#[derive(Clone, Debug)]
pub struct Denoised {
    /// The image.
    pub image: Image,
    /// Seconds from creating the library's device to the image read back.
    pub seconds: f64,
    /// The library's version and device, e.g. "Open Image Denoise 2.5.1 on the CPU".
    pub denoiser: String,
    /// Where the library was found.
    pub library: Source,
}

/// Why an image could not be denoised.
#[derive(Debug, thiserror::Error)]
pub enum DenoiseError {
    /// No library could be loaded.
    #[error(transparent)]
    Find(#[from] find::FindError),
    /// The library loaded is not OIDN 2.
    #[error("{library} is not Open Image Denoise 2: {missing}")]
    NotOidn {
        /// The library.
        library: Source,
        /// What it lacks.
        missing: ffi::MissingFunction,
    },
    /// The library is older than OIDN 2.
    #[error("{library} is Open Image Denoise {version}, but rayfile needs version 2 or later")]
    TooOld {
        /// The library.
        library: Source,
        /// Its version, as `major.minor.patch`.
        version: String,
    },
    /// The library failed.
    #[error("Open Image Denoise: {0}")]
    Library(#[from] ffi::LibraryError),
    /// An input image of another size than the colour image.
    #[error("the {name} image is {} x {}, but the image to denoise is {} x {}", size.0, size.1, color.0, color.1)]
    Size {
        /// Which input.
        name: &'static str,
        /// Its size.
        size: (u32, u32),
        /// The colour image's.
        color: (u32, u32),
    },
    /// An input value that is NaN or infinite.
    #[error("the {name} image has the value {value} at pixel ({x}, {y}): the denoiser needs finite values")]
    NotFinite {
        /// Which input.
        name: &'static str,
        /// The value.
        value: f32,
        /// The pixel's column.
        x: u32,
        /// The pixel's row (0 at the top).
        y: u32,
    },
    /// The library returned values that are not finite.
    #[error("Open Image Denoise returned the value {value} at pixel ({x}, {y})")]
    BadOutput {
        /// The value.
        value: f32,
        /// The pixel's column.
        x: u32,
        /// The pixel's row.
        y: u32,
    },
    /// The render's sums hold no albedo or normal to guide the denoiser.
    #[error(
        "the render holds no {0} AOV for the denoiser: render it with --denoise, or with --aov albedo,normal"
    )]
    MissingAov(&'static str),
}

impl Denoiser {
    /// Loads the library from the first place of [`find`] that has one.
    pub fn find() -> Result<Denoiser, DenoiseError> {
        let (library, source) = find::find()?;
        Denoiser::of(library, source)
    }

    /// Loads the library `file` (or the one in the folder `file`), as `RAYFILE_OIDN`
    /// would.
    pub fn load(file: &std::path::Path) -> Result<Denoiser, DenoiseError> {
        let (library, source) = find::find_with(Some(file.to_path_buf()), "python3")?;
        Denoiser::of(library, source)
    }

    /// The denoiser of a loaded `library` found at `source`.
    fn of(library: libloading::Library, source: Source) -> Result<Denoiser, DenoiseError> {
        match ffi::Api::new(library) {
            Ok(api) => Ok(Denoiser { api: Arc::new(api), source }),
            Err(missing) => Err(DenoiseError::NotOidn { library: source, missing }),
        }
    }

    /// Where the library was found.
    pub fn source(&self) -> &Source {
        &self.source
    }

    /// Denoises `input` on the library's preferred device, with `threads` threads if
    /// that is the CPU (None: all cores).
    pub fn denoise(&self, input: &Inputs, threads: Option<usize>) -> Result<Denoised, DenoiseError> {
        check(input)?;
        let start = Instant::now();
        let (w, h) = (input.color.width as usize, input.color.height as usize);
        let device = ffi::Device::new(&self.api, threads)?;
        let version = device.int("version");
        let version_text = format!("{}.{}.{}", version / 10000, version / 100 % 100, version % 100);
        if version < ffi::OLDEST_VERSION {
            return Err(DenoiseError::TooOld { library: self.source.clone(), version: version_text });
        }
        let bytes = w * h * std::mem::size_of::<[f32; 3]>();
        let color = device.buffer(bytes, Some(input.color.pixels.as_flattened()))?;
        let albedo = device.buffer(bytes, Some(input.albedo.pixels.as_flattened()))?;
        let normal = device.buffer(bytes, Some(input.normal.pixels.as_flattened()))?;
        let output = device.buffer(bytes, None)?;
        let filter = device.filter("RT")?;
        for (name, buffer) in
            [("color", &color), ("albedo", &albedo), ("normal", &normal), ("output", &output)]
        {
            filter.image(name, buffer, w, h);
        }
        filter.flag("hdr", true);
        filter.run(&device)?;
        let mut pixels = vec![[0.0f32; 3]; w * h];
        output.read(&device, pixels.as_flattened_mut())?;
        let image = Image { width: input.color.width, height: input.color.height, pixels };
        if let Some((value, x, y)) = first_not_finite(&image) {
            return Err(DenoiseError::BadOutput { value, x, y });
        }
        let place = match device.int("type") {
            ffi::DEVICE_TYPE_CPU => "the CPU".to_string(),
            2 => "a SYCL device".to_string(),
            3 => "a CUDA device".to_string(),
            4 => "a HIP device".to_string(),
            5 => "a Metal device".to_string(),
            t => format!("a device of type {t}"),
        };
        let seconds = start.elapsed().as_secs_f64();
        let denoiser = format!("Open Image Denoise {version_text} on {place}");
        Ok(Denoised { image, seconds, denoiser, library: self.source.clone() })
    }

    /// Denoises the image of a render's sums, guided by their albedo and normal.
    pub fn denoise_sums(&self, acc: &Accumulator, threads: Option<usize>) -> Result<Denoised, DenoiseError> {
        let aov = |a: Aov| crate::output::aov_image(acc, a).ok_or(DenoiseError::MissingAov(a.name()));
        let (albedo, normal) = (aov(Aov::Albedo)?, aov(Aov::Normal)?);
        let color = acc.image();
        self.denoise(&Inputs { color: &color, albedo: &albedo, normal: &normal }, threads)
    }
}

/// Refuses inputs of other sizes than the colour image, and values that are not finite.
fn check(input: &Inputs) -> Result<(), DenoiseError> {
    let size = |i: &Image| (i.width, i.height);
    let color = size(input.color);
    for (name, image) in [("colour", input.color), ("albedo", input.albedo), ("normal", input.normal)] {
        if size(image) != color {
            return Err(DenoiseError::Size { name, size: size(image), color });
        }
        if let Some((value, x, y)) = first_not_finite(image) {
            return Err(DenoiseError::NotFinite { name, value, x, y });
        }
    }
    Ok(())
}

/// The first value of `image` that is NaN or infinite, and its pixel.
fn first_not_finite(image: &Image) -> Option<(f32, u32, u32)> {
    let w = image.width.max(1) as usize;
    image
        .pixels
        .iter()
        .enumerate()
        .find_map(|(i, p)| p.iter().find(|v| !v.is_finite()).map(|&v| (v, (i % w) as u32, (i / w) as u32)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, v: f32) -> Image {
        Image { width: w, height: h, pixels: vec![[v; 3]; (w * h) as usize] }
    }

    #[test]
    fn inputs_of_other_sizes_or_with_nan_are_refused() {
        let (c, a, n) = (image(4, 3, 0.5), image(4, 3, 0.5), image(3, 4, 0.0));
        let e = check(&Inputs { color: &c, albedo: &a, normal: &n }).expect_err("sizes differ");
        assert_eq!(e.to_string(), "the normal image is 3 x 4, but the image to denoise is 4 x 3");
        let mut bad = image(4, 3, 0.5);
        bad.pixels[6][1] = f32::NAN;
        let n = image(4, 3, 0.0);
        let e = check(&Inputs { color: &bad, albedo: &a, normal: &n }).expect_err("a NaN");
        assert_eq!(
            e.to_string(),
            "the colour image has the value NaN at pixel (2, 1): the denoiser needs finite values"
        );
        assert!(check(&Inputs { color: &c, albedo: &a, normal: &n }).is_ok());
    }
}
