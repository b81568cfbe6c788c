//! Knowing when a render is clean: the relative error of the image estimated from its
//! two halves, the odd- and the even-numbered samples of every pixel, and the pixels
//! that adaptive sampling gives more samples to.
//!
//! If A and B are the means of two independent halves of a pixel's n samples (n_e even
//! ones, n_o odd ones) and I is the mean of all, I = (n_e A + n_o B) / n, then
//! Var I = sigma^2 / n and E[(A - B)^2] = sigma^2 (1 / n_e + 1 / n_o), so
//!
//! ```text
//! Var I  ~  (A - B)^2 n_e n_o / n^2                    ((A - B)^2 / 4 for equal halves)
//! relMSE_p  =  1/3 sum_c (A_c - B_c)^2 n_e n_o / n^2 / (max(A_c B_c, 0) + 0.01)
//! relMSE    =  mean of relMSE_p over the pixels
//! ```
//!
//! which estimates what [`crate::metrics::rel_mse`] measures against the converged image,
//! (x - ref)^2 / (ref^2 + 0.01). The product of the halves stands for ref^2: for
//! independent halves E[A B] = ref^2, where E[I^2] = ref^2 + Var I, and I^2 is largest
//! exactly where one half holds a rare bright sample, so that it would hide most of the
//! error that sample makes. The halves are independent because they are drawn from two
//! independently scrambled sequences ([`crate::render::sample_place`]). Splats count in
//! the halves as in the image: each half's splats over that half's camera samples of the
//! whole image. The sums are exact, and the estimate is computed pixel after pixel in
//! one order, so every decision made from it is the same for any number of threads.
//!
//! What the halves do not see: noise that both share. The depositories of the backward
//! integrators are one estimate that every camera sample looks into, so their noise is
//! not in the estimate.
//!
//! Adaptive sampling spends the samples where they lower the image's mean error most.
//! With v_p = n_p relMSE_p the relative variance of one sample of pixel p, the image's
//! mean error for a number of samples in all is least when n_p is proportional to
//! sqrt(v_p) (Neyman's allocation); at the target error E that makes pixel p's own
//! share of the error E sqrt(v_p) / mean_q sqrt(v_q). A pixel gets the next pass's
//! samples while its estimate is above that share:
//!
//! ```text
//! active_p  <=>  relMSE_p > E sqrt(v_p) / mean_q sqrt(v_q)   <=>   sqrt(v_p) / n_p > E / mean_q sqrt(v_q)
//! ```
//!
//! where v_p is smoothed over the 5 x 5 pixels around p, so that a pixel whose few
//! samples missed a rare bright path, while its neighbours found one, still gets more.
//! Stopping the pixels whose own estimate is below E spends a little more (on
//! `cornell-spheres.ray` to 0.005, 151.9 samples per pixel on average against 143.5,
//! for the same true error): where it is left to run, it makes every pixel's error E,
//! the allocation n_p proportional to v_p, whose mean error is uniform sampling's for
//! the same number of samples; it gains where pixels are below E after the first
//! samples, which it stops and this rule stops too.

use crate::film::FIXED_SCALE;
use crate::render::Accumulator;

/// Estimates are made once every pixel holds this many samples (the first four passes):
/// fewer give halves too small to trust.
pub const MIN_ESTIMATE_SAMPLES: u64 = 15;
/// Adaptive sampling chooses pixels once every pixel holds this many samples (the first
/// six passes), so that each pixel's estimate rests on 31 samples per half.
pub const MIN_ADAPTIVE_SAMPLES: u64 = 63;
/// Radius of the window over which adaptive sampling smooths the pixels' variances.
pub const SMOOTHING_RADIUS: i64 = 2;
/// The offset of the relative error's denominator, as in [`crate::metrics::rel_mse`].
const DENOMINATOR_OFFSET: f64 = 0.01;

/// How a render spends its samples, as far as its sums depend on it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Sampling {
    /// Every pass gives every pixel its samples; no estimate is kept.
    #[default]
    Uniform,
    /// As `Uniform`, with the odd samples' sums kept, to estimate the error
    /// (`--target-error`).
    Estimated,
    /// Passes give samples only to the pixels whose estimate is above their share of
    /// the target error (`--adaptive`).
    Adaptive {
        /// The relative MSE the render stops at.
        target_error: f64,
    },
}

impl Sampling {
    /// Whether the odd samples' sums are kept.
    pub fn keeps_halves(self) -> bool {
        self != Sampling::Uniform
    }

    /// Whether pixels count their own samples.
    pub fn is_adaptive(self) -> bool {
        matches!(self, Sampling::Adaptive { .. })
    }

    /// The sampling for messages: "uniform", "uniform with error estimates",
    /// "adaptive to relMSE 0.005".
    pub fn describe(self) -> String {
        match self {
            Sampling::Uniform => "uniform".to_string(),
            Sampling::Estimated => "uniform with error estimates".to_string(),
            Sampling::Adaptive { target_error } => format!("adaptive to relMSE {target_error}"),
        }
    }
}

/// The estimated relative MSE of an image and of each of its pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorEstimate {
    /// The image's: the mean of the pixels'.
    pub image: f64,
    /// Each pixel's, rows top to bottom.
    pub pixels: Vec<f64>,
}

/// The error estimate of `acc`'s image; None when it keeps no halves, or while a pixel
/// holds fewer than [`MIN_ESTIMATE_SAMPLES`] samples.
pub fn estimate(acc: &Accumulator) -> Option<ErrorEstimate> {
    let odd = acc.odd.as_ref()?;
    let pixels = acc.film.sum.len();
    if pixels == 0 || (0..pixels).any(|p| acc.samples_of(p) < MIN_ESTIMATE_SAMPLES) {
        return None;
    }
    // The camera samples of the whole image, of each half: the splats' normalisation.
    let all = acc.total_samples() as f64;
    let odd_all: f64 = (0..pixels).map(|p| (acc.samples_of(p) / 2) as f64).sum();
    let even_all = all - odd_all;
    let p_count = pixels as f64;
    let mut errors = Vec::with_capacity(pixels);
    for p in 0..pixels {
        let n = acc.samples_of(p);
        let (n_o, n_e) = ((n / 2) as f64, (n - n / 2) as f64);
        let n = n as f64;
        let (film, splats) = (&acc.film.sum[p], &acc.splats.sum[p]);
        let (film_o, splats_o) = (&odd.film.sum[p], &odd.splats.sum[p]);
        let mut e = 0.0;
        for c in 0..3 {
            let fixed = |v: i128| v as f64 / FIXED_SCALE;
            let a = fixed(film[c] - film_o[c]) / n_e + fixed(splats[c] - splats_o[c]) * p_count / even_all;
            let b = fixed(film_o[c]) / n_o + fixed(splats_o[c]) * p_count / odd_all;
            let variance = (a - b) * (a - b) * n_e * n_o / (n * n);
            e += variance / ((a * b).max(0.0) + DENOMINATOR_OFFSET);
        }
        errors.push(e / 3.0);
    }
    let image = errors.iter().sum::<f64>() / p_count;
    Some(ErrorEstimate { image, pixels: errors })
}

/// The mean of `v` over the window of [`SMOOTHING_RADIUS`] about every pixel of a
/// `w x h` image (clipped to the image).
fn smoothed(v: &[f64], w: i64, h: i64) -> Vec<f64> {
    (0..w * h)
        .map(|p| {
            let (x, y) = (p % w, p / w);
            let (mut sum, mut count) = (0.0, 0.0);
            for qy in (y - SMOOTHING_RADIUS).max(0)..=(y + SMOOTHING_RADIUS).min(h - 1) {
                for qx in (x - SMOOTHING_RADIUS).max(0)..=(x + SMOOTHING_RADIUS).min(w - 1) {
                    sum += v[(qy * w + qx) as usize];
                    count += 1.0;
                }
            }
            sum / count
        })
        .collect()
}

/// The pixels that adaptive sampling gives the next pass's samples to, for the target
/// relative MSE `target` (see the module's notes); every pixel while the estimate is
/// None or a pixel holds fewer than [`MIN_ADAPTIVE_SAMPLES`] samples, and every pixel
/// if the rule would leave none.
pub fn active_pixels(acc: &Accumulator, estimate: Option<&ErrorEstimate>, target: f64) -> Vec<bool> {
    let pixels = acc.film.sum.len();
    let all = vec![true; pixels];
    let Some(est) = estimate else { return all };
    if (0..pixels).any(|p| acc.samples_of(p) < MIN_ADAPTIVE_SAMPLES) {
        return all;
    }
    let (w, h) = (acc.film.width as i64, acc.film.height as i64);
    // The relative variance of one sample, then its mean over the window.
    let v: Vec<f64> = (0..pixels).map(|p| est.pixels[p] * acc.samples_of(p) as f64).collect();
    let smooth = smoothed(&v, w, h);
    let mean_sqrt = smooth.iter().map(|v| v.sqrt()).sum::<f64>() / pixels as f64;
    let active: Vec<bool> =
        (0..pixels).map(|p| smooth[p].sqrt() * mean_sqrt > target * acc.samples_of(p) as f64).collect();
    if active.iter().any(|&a| a) { active } else { all }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::Rgb;
    use crate::film::to_fixed;
    use crate::render::Keep;

    fn fixed(v: f32) -> [i128; 3] {
        to_fixed(Rgb::splat(v)).expect("finite")
    }

    /// One pixel of 16 samples, 8 odd ones of value `odd` and 8 even ones of `even`:
    /// the estimate is (even - odd)^2 / 4 / (even odd + 0.01).
    #[test]
    fn equal_halves_give_a_quarter_of_the_squared_difference() {
        let keep = Keep { halves: true, ..Keep::default() };
        let mut acc = Accumulator::keeping(1, 1, keep);
        let (even, odd) = (0.75f32, 0.25f32);
        acc.samples = 16;
        acc.film.sum[0] = fixed(8.0 * (even + odd));
        acc.odd.as_mut().expect("halves").film.sum[0] = fixed(8.0 * odd);
        let est = estimate(&acc).expect("an estimate");
        let expected = (0.5f64 * 0.5) / 4.0 / (0.75 * 0.25 + 0.01);
        assert!((est.image - expected).abs() < 1e-12, "{} vs {expected}", est.image);
        // Too few samples: no estimate.
        acc.samples = MIN_ESTIMATE_SAMPLES - 1;
        assert!(estimate(&acc).is_none());
    }

    /// A pixel whose halves agree gets no more samples; one whose halves differ does.
    #[test]
    fn noisy_pixels_stay_active() {
        let keep = Keep { halves: true, pixel_samples: true, ..Keep::default() };
        let mut acc = Accumulator::keeping(8, 1, keep);
        acc.samples = 64;
        acc.pixel_samples = Some(vec![64; 8]);
        for p in 0..8 {
            acc.film.sum[p] = fixed(32.0);
            // Pixel 7 has all its light in its odd samples.
            let odd = if p == 7 { 32.0 } else { 16.0 };
            acc.odd.as_mut().expect("halves").film.sum[p] = fixed(odd);
        }
        let est = estimate(&acc).expect("an estimate");
        assert_eq!(est.pixels[0], 0.0);
        assert!(est.pixels[7] > 0.1);
        let active = active_pixels(&acc, Some(&est), 0.001);
        // The window spreads pixel 7's variance to the two pixels beside it on the left.
        assert_eq!(active, [false, false, false, false, false, true, true, true]);
        // With no pixel above its share, every pixel goes on rather than none.
        let calm = ErrorEstimate { image: 0.0, pixels: vec![0.0; 8] };
        assert!(active_pixels(&acc, Some(&calm), 0.001).iter().all(|&a| a));
    }
}
