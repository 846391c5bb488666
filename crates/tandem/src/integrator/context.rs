//! The render context: what every technique reads while it shades.

use crate::film::Film;
use crate::interaction::ShadingScene;
use crate::scene::{FilmRays, RenderSettings};

/// Everything a wave needs to shade, shared by a worker's waves: the scene prepared for
/// shading, the settings, the film and the camera prepared for the image size.
pub struct RenderContext<'a> {
    /// Scene, lights, plan.
    pub scene: &'a ShadingScene<'a>,
    /// Settings (image size, depth, roulette, seed).
    pub settings: &'a RenderSettings,
    /// Where finished samples go.
    pub film: &'a Film,
    /// The camera prepared for the image size.
    pub camera: FilmRays,
    /// Where the bidirectional techniques record each strategy's contributions, if anywhere.
    pub strategies: Option<&'a super::strategies::StrategyImages>,
}

impl<'a> RenderContext<'a> {
    /// The context of a render of `scene` with `settings` into `film`.
    pub fn new(scene: &'a ShadingScene<'a>, settings: &'a RenderSettings, film: &'a Film) -> Self {
        RenderContext {
            scene,
            settings,
            film,
            camera: scene
                .scene
                .camera
                .film_rays(settings.width, settings.height),
            strategies: None,
        }
    }
}
