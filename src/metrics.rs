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

/// The relative MSE of either of two independent renders of the same image, estimated
/// from their difference alone (no reference): for unbiased renders with per-pixel
/// variance s^2, E[(a - b)^2] = 2 s^2, and their product stands for the reference's
/// square (E[a b] = ref^2), so this is the mean over pixels and channels of
/// (a - b)^2 / 2 / (max(a b, 0) + 0.01). The product, not the mean's square: where one
/// render holds a rare bright sample, the mean's square grows with it and would hide
/// most of the error it makes (the estimates of `--target-error` choose the same). Noise
/// that both share (a bias) is not in it.
pub fn pair_rel_mse(a: &Image, b: &Image) -> f64 {
    let mut sum = 0.0;
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..3 {
            let (x, y) = (p[c] as f64, q[c] as f64);
            sum += 0.5 * (x - y) * (x - y) / ((x * y).max(0.0) + 0.01);
        }
    }
    sum / (3.0 * a.pixels.len().max(1) as f64)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Two noisy copies of one image: the estimate from their difference matches the
    /// error each has against the image itself.
    #[test]
    fn pair_error_matches_the_error_against_the_truth() {
        let truth: Vec<[f32; 3]> = (0..4096).map(|i| [0.1 + (i % 7) as f32 * 0.2, 0.5, 2.0]).collect();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut noise = || {
            // xorshift, uniform in [-0.5, 0.5)
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        let mut noisy = || Image {
            width: 64,
            height: 64,
            pixels: truth.iter().map(|p| p.map(|c| c + 0.2 * c * noise())).collect(),
        };
        let (a, b) = (noisy(), noisy());
        let r = Image { width: 64, height: 64, pixels: truth.clone() };
        let truth_error = 0.5 * (rel_mse(&a, &r) + rel_mse(&b, &r));
        let estimate = pair_rel_mse(&a, &b);
        assert!((estimate / truth_error - 1.0).abs() < 0.1, "{estimate} vs {truth_error}");
        let one = |v: f32| Image { width: 1, height: 1, pixels: vec![[v; 3]] };
        assert!((pair_rel_mse(&one(1.0), &one(3.0)) - 2.0 / 3.01).abs() < 1e-12);
        // Renders whose pixels are 0 but now and then 20 times their value (unbiased,
        // with rare bright samples): their error is not hidden, as it would be with the
        // mean's square for the reference's (which gives about 1% of the truth here).
        let mut sparse = || Image {
            width: 64,
            height: 64,
            pixels: truth.iter().map(|p| p.map(|c| if noise() < -0.45 { 20.0 * c } else { 0.0 })).collect(),
        };
        let (a, b) = (sparse(), sparse());
        let truth_error = 0.5 * (rel_mse(&a, &r) + rel_mse(&b, &r));
        assert!(pair_rel_mse(&a, &b) > truth_error, "{} vs {truth_error}", pair_rel_mse(&a, &b));
        assert_eq!(pair_rel_mse(&a, &a), 0.0);
    }
}
