//! Progressive rendering that knows its own error: the samples of every pixel are split
//! between two films of equal counts, whose mean is the image and whose difference estimates
//! its variance (no reference needed), and a render can continue step by step until that
//! estimate falls below a target (`tandem render --target-error`) or be measured against a
//! reference at every step (`tandem converge`).
//!
//! The halves take disjoint ranges of sample indices (`first_sample` of the driver), so the
//! merged film holds exactly the samples `0 .. N` of every pixel: the image of a progressive
//! render is bit for bit that of one render of `N` samples per pixel, whatever the steps were
//! (the film's sums are exact and independent of order).

use std::time::Instant;

use glam::Vec3;

use super::driver::{render, RenderControl, RenderOptions, RenderStats};
use crate::film::Film;
use crate::interaction::ShadingScene;
use crate::metric::{self, ErrorSplit};
use crate::scene::RenderSettings;
use crate::tracer::Tracer;

/// Two films that each hold half of a render's samples.
pub struct SplitFilm {
    halves: [Film; 2],
}

impl SplitFilm {
    /// Two empty films of the given size, with the range of [`Film::with_peak`].
    pub fn new(width: u32, height: u32, peak_radiance: f32) -> SplitFilm {
        SplitFilm {
            halves: [
                Film::with_peak(width, height, peak_radiance),
                Film::with_peak(width, height, peak_radiance),
            ],
        }
    }

    /// The two halves.
    pub fn halves(&self) -> &[Film; 2] {
        &self.halves
    }

    /// One film holding the samples of both halves, exactly.
    pub fn merged(&self) -> Film {
        let film = Film::from_sums(&self.halves[0].sums())
            .expect("a half's exponent is one Film::with_peak chose");
        film.add_sums(&self.halves[1].sums())
            .expect("the halves share size and exponent");
        film
    }

    /// The halves' images and, per pixel, the [`metric::half_weight`] of their difference and
    /// the first half's share of the samples (a pixel's samples, or the light paths where a
    /// pixel has only splats).
    pub fn half_images(&self) -> (Vec<Vec3>, Vec<Vec3>, Vec<(f64, f64)>) {
        let [a, b] = &self.halves;
        let count = |f: &Film, i: u32| match f.sample_count(i) {
            0 => f.light_paths(),
            n => n,
        };
        let weights = (0..a.width() * a.height())
            .map(|i| {
                let (na, nb) = (count(a, i), count(b, i));
                let share = na as f64 / (na + nb).max(1) as f64;
                (metric::half_weight(na, nb), share)
            })
            .collect();
        (a.image(), b.image(), weights)
    }

    /// The image's relative MSE estimated from the halves alone
    /// ([`metric::estimated_relative_mse`]); `None` while a half is empty.
    pub fn estimated_relative_mse(&self) -> Option<f64> {
        if self
            .halves
            .iter()
            .any(|f| f.total_samples() + f.light_paths() == 0)
        {
            return None;
        }
        let (a, b, w) = self.half_images();
        metric::estimated_relative_mse(&a, &b, &w, self.halves[0].width() as usize)
    }

    /// The image's error against `reference` (pixels row-major, the film's size), split into
    /// variance and bias ([`ErrorSplit`]); `None` when the sizes differ.
    pub fn error_against(&self, reference: &[Vec3]) -> Option<ErrorSplit> {
        let (a, b, w) = self.half_images();
        metric::error_split(&self.merged().image(), &a, &b, &w, reference)
    }
}

/// A render that continues in steps into a [`SplitFilm`].
pub struct Progressive<'a> {
    scene: &'a ShadingScene<'a>,
    settings: RenderSettings,
    tracer: &'a dyn Tracer,
    options: RenderOptions,
    film: SplitFilm,
    next_sample: u32,
    stats: Option<RenderStats>,
}

impl<'a> Progressive<'a> {
    /// A render of `scene` with `settings` (whose `spp` is ignored: each step says how many)
    /// through `tracer`, run as `options` say (their `first_sample`, `sample_stride` and
    /// `time_limit` are the steps' own), into an empty split film of the settings' size.
    pub fn new(
        scene: &'a ShadingScene<'a>,
        settings: &RenderSettings,
        tracer: &'a dyn Tracer,
        options: &RenderOptions,
    ) -> Progressive<'a> {
        let peak = crate::film::peak_radiance(scene.scene);
        Progressive {
            scene,
            settings: settings.clone(),
            tracer,
            options: options.clone(),
            film: SplitFilm::new(settings.width, settings.height, peak),
            next_sample: 0,
            stats: None,
        }
    }

    /// The film so far.
    pub fn film(&self) -> &SplitFilm {
        &self.film
    }

    /// Samples per pixel started so far (both halves; fewer are in the film where a step
    /// stopped early).
    pub fn samples_per_pixel(&self) -> u32 {
        self.next_sample
    }

    /// The statistics of all steps together (wall time summed over the steps), `None` before
    /// the first.
    pub fn stats(&self) -> Option<&RenderStats> {
        self.stats.as_ref()
    }

    /// Renders `spp[h]` more samples per pixel into half `h` (at most up to
    /// [`RenderSettings::MAX_SPP`] in all), stopping early at `deadline` or when `control` is
    /// cancelled. Whether every sample of the step finished.
    pub fn step(
        &mut self,
        spp: [u32; 2],
        control: &RenderControl,
        deadline: Option<Instant>,
    ) -> bool {
        let mut complete = true;
        for (half, &n) in spp.iter().enumerate() {
            let n = n.min(RenderSettings::MAX_SPP - self.next_sample);
            if n == 0 {
                continue;
            }
            let time_limit = match deadline {
                Some(d) => match d.checked_duration_since(Instant::now()) {
                    Some(left) if !left.is_zero() => Some(left),
                    _ => return false,
                },
                None => None,
            };
            if control.cancel.load(std::sync::atomic::Ordering::Relaxed) {
                return false;
            }
            let settings = RenderSettings {
                spp: n,
                ..self.settings.clone()
            };
            let options = RenderOptions {
                first_sample: self.next_sample,
                sample_stride: 1,
                time_limit,
                ..self.options.clone()
            };
            let stats = render(
                self.scene,
                &settings,
                self.tracer,
                &self.film.halves[half],
                &options,
                control,
            );
            // Samples that a stop left unfinished are skipped, never rendered twice.
            self.next_sample += n;
            complete &= !stats.stopped_early;
            match &mut self.stats {
                None => self.stats = Some(stats),
                Some(all) => {
                    all.wall += stats.wall;
                    all.totals.merge(&stats.totals);
                    all.stopped_early |= stats.stopped_early;
                }
            }
        }
        complete
    }
}

/// What stopped a render run to a target error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TargetStop {
    /// The estimated relative MSE fell to the target.
    Reached,
    /// The largest sample count allowed came first.
    Samples,
    /// The time limit came first.
    Time,
    /// The render was cancelled.
    Cancelled,
}

/// A render to a target error: the target and the limits that may come first.
#[derive(Clone, Copy, Debug)]
pub struct ErrorTarget {
    /// The relative MSE to reach (the measure of [`crate::metric`] and `tandem compare`),
    /// estimated from the halves.
    pub relative_mse: f64,
    /// At least this many samples per pixel before the estimate may stop the render (an
    /// estimate from very few samples misses what they have not yet found).
    pub min_spp: u32,
    /// At most this many samples per pixel.
    pub max_spp: u32,
    /// Stop at this time.
    pub deadline: Option<Instant>,
}

/// The end of a render to a target error.
#[derive(Clone, Copy, Debug)]
pub struct TargetOutcome {
    /// What stopped it.
    pub stop: TargetStop,
    /// The last estimate of the relative MSE (`None` if no step finished a sample in each half).
    pub estimate: Option<f64>,
    /// Steps taken.
    pub steps: u32,
}

/// Renders in steps until the estimated relative MSE is at most `target.relative_mse` or a
/// limit comes first. Each step aims at the sample count the last estimate predicts (error
/// falls as 1/N), at most doubling the samples, and `on_step` sees the estimate after each.
pub fn render_to_error(
    progressive: &mut Progressive,
    target: &ErrorTarget,
    control: &RenderControl,
    mut on_step: impl FnMut(u32, Option<f64>),
) -> TargetOutcome {
    let max = target.max_spp.clamp(1, RenderSettings::MAX_SPP);
    let min = target.min_spp.clamp(2, max.max(2));
    let mut next_total = min.min(max);
    let mut estimate = None;
    let mut steps = 0;
    loop {
        let done = progressive.samples_per_pixel();
        let add = next_total.saturating_sub(done).min(max - done);
        if add == 0 {
            return TargetOutcome {
                stop: TargetStop::Samples,
                estimate,
                steps,
            };
        }
        let complete = progressive.step([add.div_ceil(2), add / 2], control, target.deadline);
        steps += 1;
        estimate = progressive.film().estimated_relative_mse();
        on_step(progressive.samples_per_pixel(), estimate);
        if !complete {
            let stop = if control.cancel.load(std::sync::atomic::Ordering::Relaxed) {
                TargetStop::Cancelled
            } else {
                TargetStop::Time
            };
            return TargetOutcome {
                stop,
                estimate,
                steps,
            };
        }
        let total = progressive.samples_per_pixel();
        match estimate {
            Some(e) if total >= min && e <= target.relative_mse => {
                return TargetOutcome {
                    stop: TargetStop::Reached,
                    estimate,
                    steps,
                };
            }
            // Aim 10 % past the predicted count, at most doubling.
            Some(e) if e.is_finite() => {
                let predicted = total as f64 * e / target.relative_mse * 1.1;
                next_total = (predicted.ceil().min(2.0 * total as f64) as u32)
                    .max(total + 1)
                    .max(min);
            }
            _ => next_total = total.saturating_mul(2).max(min),
        }
        if next_total > max {
            next_total = max;
        }
    }
}
