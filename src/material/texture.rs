//! Image textures: decoded once to linear RGB, looked up bilinearly with wrap-around.

use crate::base::Rgb;
use crate::base::color::srgb_to_linear;
use crate::base::hash::fnv1a;
use std::path::Path;

/// Why a texture file could not be used (the caller names the file).
#[derive(Debug, thiserror::Error)]
pub enum TextureError {
    /// It could not be read.
    #[error("{0}")]
    Read(#[from] std::io::Error),
    /// It is not an image this program decodes.
    #[error("{0}")]
    Decode(#[from] image::ImageError),
}

/// A texture in linear RGB, rows stored top to bottom.
#[derive(Clone, Debug)]
pub struct Texture {
    width: usize,
    height: usize,
    texels: Vec<Rgb>,
    /// FNV-1a hash of the file's bytes, so checkpoints can tell an edited texture.
    pub file_hash: u64,
}

impl Texture {
    /// Decodes an image file (PNG, JPEG, BMP, TGA, PPM) and converts sRGB to linear.
    pub fn load(path: &Path) -> Result<Texture, TextureError> {
        // Read once: the bytes are both decoded and hashed.
        let bytes = std::fs::read(path)?;
        let file_hash = fnv1a(&bytes);
        let mut decoder = image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format()?;
        // A hostile header must not make us allocate gigabytes.
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(1 << 30);
        decoder.limits(limits);
        let img = decoder.decode()?.to_rgb8();
        let lut: Vec<f32> = (0..256).map(|i| srgb_to_linear(i as f32 / 255.0)).collect();
        let texels = img
            .pixels()
            .map(|p| Rgb::new(lut[p[0] as usize], lut[p[1] as usize], lut[p[2] as usize]))
            .collect();
        Ok(Texture { width: img.width() as usize, height: img.height() as usize, texels, file_hash })
    }

    /// A texture from linear texels, rows top to bottom (for tests and generated maps).
    pub fn from_texels(width: usize, height: usize, texels: Vec<Rgb>) -> Texture {
        assert_eq!(texels.len(), width * height, "texel count must match the size");
        Texture { width, height, texels, file_hash: 0 }
    }

    /// Bilinear lookup with wrap-around; (0, 0) is the image's bottom-left corner.
    pub fn lookup(&self, u: f32, v: f32) -> Rgb {
        let (w, h) = (self.width as f32, self.height as f32);
        let x = u * w - 0.5;
        let y = (1.0 - v) * h - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let wrap = |i: f32, n: usize| -> usize {
            let n = n as i64;
            let i = if i.is_finite() { i as i64 } else { 0 };
            i.rem_euclid(n) as usize
        };
        let (xa, xb) = (wrap(x0, self.width), wrap(x0 + 1.0, self.width));
        let (ya, yb) = (wrap(y0, self.height), wrap(y0 + 1.0, self.height));
        let t = |x: usize, y: usize| self.texels[y * self.width + x];
        (t(xa, ya) * (1.0 - fx) + t(xb, ya) * fx) * (1.0 - fy)
            + (t(xa, yb) * (1.0 - fx) + t(xb, yb) * fx) * fy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bottom_left_is_uv_origin() {
        // 2x2: top row red, green; bottom row blue, white.
        let t = Texture::from_texels(2, 2, vec![Rgb::X, Rgb::Y, Rgb::Z, Rgb::ONE]);
        assert!((t.lookup(0.25, 0.25) - Rgb::Z).length() < 1e-6);
        assert!((t.lookup(0.75, 0.25) - Rgb::ONE).length() < 1e-6);
        assert!((t.lookup(0.25, 0.75) - Rgb::X).length() < 1e-6);
        assert!((t.lookup(0.75, 0.75) - Rgb::Y).length() < 1e-6);
        // Wrap-around: u = 1.25 is u = 0.25.
        assert!((t.lookup(1.25, -0.75) - Rgb::Z).length() < 1e-6);
        // Halfway between two texels is their mean.
        assert!((t.lookup(0.5, 0.25) - (Rgb::Z + Rgb::ONE) * 0.5).length() < 1e-6);
    }
}
