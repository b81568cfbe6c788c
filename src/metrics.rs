//! Image comparison: the error measures used to test against reference images and to
//! benchmark efficiency.

use crate::film::Image;

/// Mean of all channels of all pixels.
pub fn mean(img: &Image) -> f64 {
    img.mean()
}

/// Relative mean squared error: mean over pixels and channels of
/// (x - ref)^2 / (ref^2 + 0.01).
pub fn rel_mse(img: &Image, reference: &Image) -> f64 {
    let mut sum = 0.0;
    for (a, b) in img.pixels.iter().zip(&reference.pixels) {
        for c in 0..3 {
            let (x, r) = (a[c] as f64, b[c] as f64);
            sum += (x - r) * (x - r) / (r * r + 0.01);
        }
    }
    sum / (3.0 * img.pixels.len().max(1) as f64)
}

/// Mean relative error of `block x block` pixel block means (of the channel mean),
/// over blocks whose reference mean is above `floor`.
pub fn block_rel_error(img: &Image, reference: &Image, block: u32, floor: f64) -> f64 {
    let (w, h) = (img.width, img.height);
    let mut total = 0.0;
    let mut count = 0usize;
    for by in 0..h / block {
        for bx in 0..w / block {
            let (mut a, mut r) = (0.0, 0.0);
            for y in by * block..(by + 1) * block {
                for x in bx * block..(bx + 1) * block {
                    let i = (y * w + x) as usize;
                    a += img.pixels[i].iter().map(|&c| c as f64).sum::<f64>();
                    r += reference.pixels[i].iter().map(|&c| c as f64).sum::<f64>();
                }
            }
            let n = (3 * block * block) as f64;
            let (a, r) = (a / n, r / n);
            if r > floor {
                total += (a - r).abs() / r;
                count += 1;
            }
        }
    }
    if count == 0 { 0.0 } else { total / count as f64 }
}

/// The figures of `rayfile compare`: how an image differs from a reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Comparison {
    /// Mean of the image's channels.
    pub mean: f64,
    /// Mean of the reference's channels.
    pub reference_mean: f64,
    /// [`rel_mse`] of the image against the reference.
    pub rel_mse: f64,
    /// [`block_rel_error`] of 8 x 8 blocks whose reference mean is above 10^-3.
    pub block_error: f64,
}

impl Comparison {
    /// The image's mean relative to the reference's, minus 1 (0.01: 1% brighter).
    pub fn mean_difference(&self) -> f64 {
        self.mean / self.reference_mean - 1.0
    }
}

/// How `img` differs from `reference` (images of the same size).
pub fn compare(img: &Image, reference: &Image) -> Comparison {
    Comparison {
        mean: mean(img),
        reference_mean: mean(reference),
        rel_mse: rel_mse(img, reference),
        block_error: block_rel_error(img, reference, 8, 1e-3),
    }
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "mean {:.5} vs {:.5} ({:+.2}%), relMSE {:.3e}, 8x8 block error {:.2}%",
            self.mean,
            self.reference_mean,
            self.mean_difference() * 100.0,
            self.rel_mse,
            self.block_error * 100.0
        )
    }
}

/// A one-line summary of how `img` differs from `reference`.
pub fn summary(img: &Image, reference: &Image) -> String {
    compare(img, reference).to_string()
}
