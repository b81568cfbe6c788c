//! The film: per-pixel sums of samples, and the image files it is written to.

use crate::base::Rgb;
use crate::base::color::linear_to_srgb;
use crate::base::fs::{FileError, write_atomically};
use std::path::{Path, PathBuf};

/// Fixed-point scale of film sums: values are stored as integers times 2^-32.
pub const FIXED_SCALE: f64 = 4_294_967_296.0;
/// Sample values are clamped to this magnitude before conversion (far beyond any
/// radiance a scene produces; it keeps the integers from overflowing).
const FIXED_LIMIT: f64 = 1e20;

/// Sums of samples per pixel, in 128-bit fixed point.
///
/// Integer addition is associative, so the sums do not depend on the order samples
/// arrive in: any number of threads, any split into passes, parts rendered on several
/// machines and splats merged in any order all give the same bits.
#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major sums, top row first, in units of 2^-32.
    pub sum: Vec<[i128; 3]>,
}

/// Bytes of one pixel's sums in a [`Film`].
pub const FILM_BYTES_PER_PIXEL: u128 = std::mem::size_of::<[i128; 3]>() as u128;

/// A sample value in the film's fixed point; None for NaN or infinite values.
#[inline]
pub fn to_fixed(v: Rgb) -> Option<[i128; 3]> {
    if !v.is_finite() {
        return None;
    }
    Some(v.to_array().map(|c| {
        let x = ((c as f64).clamp(-FIXED_LIMIT, FIXED_LIMIT) * FIXED_SCALE).round();
        // The same integer either way; the 64-bit conversion is one instruction.
        if x.abs() < 9.0e18 { x as i64 as i128 } else { x as i128 }
    }))
}

/// Adds a sample value to one pixel's fixed-point sum; returns false (and adds nothing)
/// for a value that is not finite.
#[inline]
pub fn add_fixed(sum: &mut [i128; 3], v: Rgb) -> bool {
    match to_fixed(v) {
        Some(f) => {
            for c in 0..3 {
                sum[c] += f[c];
            }
            true
        }
        None => false,
    }
}

impl Film {
    /// A black film.
    pub fn new(width: u32, height: u32) -> Film {
        Film { width, height, sum: vec![[0; 3]; width as usize * height as usize] }
    }

    /// Adds a sample value to a pixel; returns false (and adds nothing) for a value
    /// that is not finite.
    #[inline]
    pub fn add(&mut self, index: usize, v: Rgb) -> bool {
        add_fixed(&mut self.sum[index], v)
    }

    /// Adds another film of the same size.
    pub fn merge(&mut self, other: &Film) {
        for (a, b) in self.sum.iter_mut().zip(&other.sum) {
            for c in 0..3 {
                a[c] += b[c];
            }
        }
    }

    /// The image: every sum divided by `samples` (samples per pixel).
    pub fn image(&self, samples: f64) -> Image {
        let inv = if samples > 0.0 { 1.0 / (samples * FIXED_SCALE) } else { 0.0 };
        Image {
            width: self.width,
            height: self.height,
            pixels: self.sum.iter().map(|s| s.map(|c| (c as f64 * inv) as f32)).collect(),
        }
    }
}

/// A linear RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major pixels.
    pub pixels: Vec<[f32; 3]>,
}

/// Why an image could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The file name's extension names no format this program writes.
    #[error("cannot write `{}`: unknown image format {extension}; use .png, .exr or .pfm", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// Its extension as shown, e.g. "`.jpg`" or "(no extension)".
        extension: String,
    },
    /// The encoder refused the image.
    #[error("cannot encode the image as {format}: {message}")]
    Encode {
        /// The format's name.
        format: &'static str,
        /// What the encoder said.
        message: String,
    },
    /// Reading or writing the file failed.
    #[error(transparent)]
    File(#[from] FileError),
    /// A file that is not a PFM image.
    #[error("`{}` is not a valid PFM file: {reason}", path.display())]
    NotPfm {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A file the decoder of its format refused.
    #[error("`{}` is not a valid {format} file: {message}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The format's name.
        format: &'static str,
        /// What the decoder said.
        message: String,
    },
    /// An EXR file without the R, G and B channels of an image.
    #[error("`{}` is not an EXR image with R, G and B channels: {reason}", path.display())]
    NotExr {
        /// The file.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// A file to be read as linear colour whose extension names no such format.
    #[error("cannot read `{}` as a linear image: use a .exr or .pfm file", path.display())]
    NotLinear {
        /// The file.
        path: PathBuf,
    },
}

/// Image file formats, chosen by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// 8-bit sRGB, clamped.
    Png,
    /// 32-bit float linear RGB.
    Exr,
    /// Portable float map, linear RGB.
    Pfm,
}

impl Format {
    /// The format of a path's extension.
    pub fn from_path(path: &Path) -> Result<Format, ImageError> {
        let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("png") => Ok(Format::Png),
            Some("exr") => Ok(Format::Exr),
            Some("pfm") => Ok(Format::Pfm),
            other => Err(ImageError::UnknownFormat {
                path: path.to_path_buf(),
                extension: other.map_or("(no extension)".to_string(), |e| format!("`.{e}`")),
            }),
        }
    }

    /// The format's name in messages.
    pub fn name(self) -> &'static str {
        match self {
            Format::Png => "PNG",
            Format::Exr => "EXR",
            Format::Pfm => "PFM",
        }
    }
}

impl Image {
    /// Mean of all channels of all pixels.
    pub fn mean(&self) -> f64 {
        let s: f64 = self.pixels.iter().map(|p| p[0] as f64 + p[1] as f64 + p[2] as f64).sum();
        s / (3.0 * self.pixels.len().max(1) as f64)
    }

    /// Encodes the image in `format`.
    pub fn encode(&self, format: Format) -> Result<Vec<u8>, ImageError> {
        let fail =
            |e: &dyn std::fmt::Display| ImageError::Encode { format: format.name(), message: e.to_string() };
        match format {
            Format::Png => {
                let mut bytes = Vec::new();
                let mut enc = png::Encoder::new(&mut bytes, self.width, self.height);
                enc.set_color(png::ColorType::Rgb);
                enc.set_depth(png::BitDepth::Eight);
                enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
                let data: Vec<u8> = self
                    .pixels
                    .iter()
                    .flat_map(|p| p.map(|c| (linear_to_srgb(c) * 255.0 + 0.5) as u8))
                    .collect();
                let mut w = enc.write_header().map_err(|e| fail(&e))?;
                w.write_image_data(&data).map_err(|e| fail(&e))?;
                w.finish().map_err(|e| fail(&e))?;
                Ok(bytes)
            }
            Format::Pfm => {
                let mut bytes = format!("PF\n{} {}\n-1.0\n", self.width, self.height).into_bytes();
                // PFM rows run bottom to top.
                for row in self.pixels.chunks(self.width as usize).rev() {
                    for p in row {
                        for c in p {
                            bytes.extend_from_slice(&c.to_le_bytes());
                        }
                    }
                }
                Ok(bytes)
            }
            Format::Exr => {
                use exr::prelude::*;
                let (w, h) = (self.width as usize, self.height as usize);
                let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
                    let px = self.pixels[p.y() * w + p.x()];
                    (px[0], px[1], px[2])
                });
                let image = exr::prelude::Image::from_channels((w, h), channels);
                let mut cursor = std::io::Cursor::new(Vec::new());
                image.write().to_buffered(&mut cursor).map_err(|e| fail(&e))?;
                Ok(cursor.into_inner())
            }
        }
    }

    /// Writes the image atomically: to a temporary file beside `path`, then renamed.
    pub fn write(&self, path: &Path) -> Result<(), ImageError> {
        let format = Format::from_path(path)?;
        let bytes = self.encode(format)?;
        Ok(write_atomically(path, &bytes)?)
    }

    /// The three channels as planes (rows top to bottom), named `names`: the colour
    /// layer of a file or a viewer that holds more channels than these.
    pub fn planes(&self, names: [&str; 3]) -> Vec<Channel> {
        (0..3)
            .map(|c| Channel {
                name: names[c].to_string(),
                values: self.pixels.iter().map(|p| p[c]).collect(),
            })
            .collect()
    }

    /// Reads a PFM file (as written by [`Image::write`] or other renderers).
    pub fn read_pfm(path: &Path) -> Result<Image, ImageError> {
        let data = crate::base::fs::read(path)?;
        parse_pfm(&data).map_err(|reason| ImageError::NotPfm { path: path.to_path_buf(), reason })
    }

    /// Reads the R, G and B channels of an EXR file (of its layer without a name, at
    /// its largest resolution level), as [`read_exr_channels`] reads them.
    pub fn read_exr(path: &Path) -> Result<Image, ImageError> {
        let (width, height, channels) = read_exr_channels(path)?;
        let find = |name: &str| {
            channels.iter().find(|c| c.name == name).ok_or_else(|| ImageError::NotExr {
                path: path.to_path_buf(),
                reason: format!("it has no {name} channel"),
            })
        };
        let (r, g, b) = (find("R")?, find("G")?, find("B")?);
        let pixels = (0..r.values.len()).map(|i| [r.values[i], g.values[i], b.values[i]]).collect();
        Ok(Image { width, height, pixels })
    }

    /// Reads a linear image, EXR or PFM by the extension.
    pub fn read_linear(path: &Path) -> Result<Image, ImageError> {
        match Format::from_path(path) {
            Ok(Format::Pfm) => Image::read_pfm(path),
            Ok(Format::Exr) => Image::read_exr(path),
            _ => Err(ImageError::NotLinear { path: path.to_path_buf() }),
        }
    }
}

/// One named channel of an image: `width * height` values, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    /// The name, e.g. `R`, `albedo.G`, `depth.Z`: viewers and compositors group channels
    /// into layers by the part before the last dot.
    pub name: String,
    /// The values.
    pub values: Vec<f32>,
}

/// Encodes `channels` of a `width x height` image as one OpenEXR file (32-bit float,
/// one part, the channels sorted by name as the format requires).
pub fn encode_exr_channels(width: u32, height: u32, channels: &[Channel]) -> Result<Vec<u8>, ImageError> {
    use exr::prelude::*;
    let fail = |e: &dyn std::fmt::Display| ImageError::Encode { format: "EXR", message: e.to_string() };
    let pixels = width as usize * height as usize;
    if let Some(c) = channels.iter().find(|c| c.values.len() != pixels) {
        return Err(fail(&format!("channel {} holds {} values, not {pixels}", c.name, c.values.len())));
    }
    let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = channels
        .iter()
        .map(|c| AnyChannel::new(c.name.as_str(), FlatSamples::F32(c.values.clone())))
        .collect();
    let size = (width as usize, height as usize);
    // Tiles compressed in parallel are written as they finish unless the order is set:
    // in increasing order, equal images are equal files whatever the threads did.
    let encoding = Encoding { line_order: LineOrder::Increasing, ..Encoding::FAST_LOSSLESS };
    let layer = Layer::new(size, LayerAttributes::default(), encoding, AnyChannels::sort(list));
    let mut cursor = std::io::Cursor::new(Vec::new());
    exr::prelude::Image::from_layer(layer).write().to_buffered(&mut cursor).map_err(|e| fail(&e))?;
    Ok(cursor.into_inner())
}

/// Reads the channels of an OpenEXR file (every layer, the largest resolution level),
/// each named as [`encode_exr_channels`] names them: a layer's name, a dot, then the
/// channel's (`albedo.R`), or the channel's alone in a layer without a name. Returns
/// the width, the height and the channels.
pub fn read_exr_channels(path: &Path) -> Result<(u32, u32, Vec<Channel>), ImageError> {
    use exr::prelude::*;
    let bytes = crate::base::fs::read(path)?;
    let fail = |message: String| ImageError::Decode { path: path.to_path_buf(), format: "EXR", message };
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| fail(e.to_string()))?;
    let size = image.layer_data.first().map(|l| l.size).ok_or_else(|| fail("it holds no layer".into()))?;
    let mut channels = Vec::new();
    for layer in &image.layer_data {
        if layer.size != size {
            return Err(fail("its layers differ in size".into()));
        }
        let prefix = layer.attributes.layer_name.as_ref().map(|n| format!("{n}.")).unwrap_or_default();
        for c in &layer.channel_data.list {
            let values: Vec<f32> = c.sample_data.values_as_f32().collect();
            if values.len() != size.area() {
                return Err(fail(format!("its channel {} is subsampled", c.name)));
            }
            channels.push(Channel { name: format!("{prefix}{}", c.name), values });
        }
    }
    let dim = |v: usize| u32::try_from(v).map_err(|_| fail(format!("a size of {v} pixels is too large")));
    Ok((dim(size.width())?, dim(size.height())?, channels))
}

/// Encodes one channel of a `width x height` image as a greyscale PFM file (`Pf`).
pub fn encode_pfm_grey(width: u32, height: u32, values: &[f32]) -> Vec<u8> {
    let mut bytes = format!("Pf\n{width} {height}\n-1.0\n").into_bytes();
    // PFM rows run bottom to top.
    for row in values.chunks(width.max(1) as usize).rev() {
        for v in row {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    bytes
}

fn parse_pfm(data: &[u8]) -> Result<Image, &'static str> {
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 {
        while pos < data.len() && data[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < data.len() && !data[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err("truncated header");
        }
        fields.push(std::str::from_utf8(&data[start..pos]).map_err(|_| "bad header")?.to_string());
    }
    pos += 1;
    let channels = match fields[0].as_str() {
        "PF" => 3,
        "Pf" => 1,
        _ => return Err("missing PF magic"),
    };
    let w: usize = fields[1].parse().map_err(|_| "bad width")?;
    let h: usize = fields[2].parse().map_err(|_| "bad height")?;
    let scale: f32 = fields[3].parse().map_err(|_| "bad scale")?;
    let little = scale < 0.0;
    let need = w.checked_mul(h).and_then(|n| n.checked_mul(channels * 4)).ok_or("size overflows")?;
    let body = data.get(pos..pos + need).ok_or("truncated pixel data")?;
    let mut pixels = vec![[0.0f32; 3]; w * h];
    for (k, c) in body.chunks_exact(4).enumerate() {
        let b = [c[0], c[1], c[2], c[3]];
        let v = if little { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) };
        let (i, ch) = (k / channels, k % channels);
        let (x, y_up) = (i % w, i / w);
        let idx = (h - 1 - y_up) * w + x;
        if channels == 1 {
            pixels[idx] = [v; 3];
        } else {
            pixels[idx][ch] = v;
        }
    }
    Ok(Image { width: w as u32, height: h as u32, pixels })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pfm_round_trip_keeps_rows_in_order() {
        let img = Image {
            width: 2,
            height: 2,
            pixels: vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.5, 0.5, 0.5]],
        };
        let bytes = img.encode(Format::Pfm).unwrap();
        assert_eq!(parse_pfm(&bytes).unwrap(), img);
    }

    /// Small and huge values, on both sides of the 64-bit shortcut, convert exactly.
    #[test]
    fn fixed_point_is_exact_across_magnitudes() {
        for c in [0.0f32, 1.0, -0.5, 1e-9, 3.0e8, 2.1e9, 2.2e9, -5.0e12, 1e19, 1e25, f32::MAX] {
            let exact = ((c as f64).clamp(-FIXED_LIMIT, FIXED_LIMIT) * FIXED_SCALE).round() as i128;
            assert_eq!(to_fixed(Rgb::splat(c)), Some([exact; 3]), "{c}");
        }
        assert_eq!(to_fixed(Rgb::new(f32::NAN, 0.0, 0.0)), None);
    }

    #[test]
    fn exr_round_trip_keeps_every_bit() {
        let dir = std::env::temp_dir().join(format!("rayfile-film-exr-{}", std::process::id()));
        crate::base::fs::create_dir_all(&dir).unwrap();
        let img = Image {
            width: 3,
            height: 2,
            pixels: (0..6).map(|i| [i as f32, 0.25, -1e-3 * i as f32]).collect(),
        };
        let path = dir.join("x.exr");
        img.write(&path).unwrap();
        assert_eq!(Image::read_linear(&path).unwrap(), img);
        let pfm = dir.join("x.pfm");
        img.write(&pfm).unwrap();
        assert_eq!(Image::read_linear(&pfm).unwrap(), img);
        assert!(matches!(Image::read_linear(&dir.join("x.png")), Err(ImageError::NotLinear { .. })));
        std::fs::write(dir.join("bad.exr"), b"not an exr").unwrap();
        let e = Image::read_linear(&dir.join("bad.exr")).unwrap_err().to_string();
        assert!(e.contains("bad.exr") && e.contains("not a valid EXR file"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Tiles are compressed in parallel; the file holds them in increasing order (and
    /// says so), so that the same image always gives the same bytes.
    #[test]
    fn exr_files_of_equal_images_are_equal() {
        use exr::prelude::*;
        let (w, h) = (300u32, 200u32);
        let channels: Vec<Channel> = ["A", "B", "G", "R", "albedo.R", "normal.X"]
            .iter()
            .enumerate()
            .map(|(c, name)| Channel {
                name: name.to_string(),
                values: (0..w * h).map(|i| ((i * 7 + c as u32 * 13) % 97) as f32 * 0.01).collect(),
            })
            .collect();
        let first = encode_exr_channels(w, h, &channels).unwrap();
        for _ in 0..8 {
            assert!(encode_exr_channels(w, h, &channels).unwrap() == first);
        }
        let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(&first), false).unwrap();
        assert!(meta.headers.iter().all(|h| h.line_order == LineOrder::Increasing));
    }

    #[test]
    fn unknown_extension_is_refused() {
        assert!(Format::from_path(Path::new("x.jpg")).is_err());
        assert!(Format::from_path(Path::new("x")).is_err());
        assert_eq!(Format::from_path(Path::new("x.EXR")).ok(), Some(Format::Exr));
    }
}
