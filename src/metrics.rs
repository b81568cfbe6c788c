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

/// A one-line summary of how `img` differs from `reference`.
pub fn summary(img: &Image, reference: &Image) -> String {
    format!(
        "mean {:.5} vs {:.5} ({:+.2}%), relMSE {:.3e}, 8x8 block error {:.2}%",
        mean(img),
        mean(reference),
        (mean(img) / mean(reference) - 1.0) * 100.0,
        rel_mse(img, reference),
        block_rel_error(img, reference, 8, 1e-3) * 100.0
    )
}
