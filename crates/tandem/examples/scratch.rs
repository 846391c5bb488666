use glam::{Vec2, Vec3};
use tandem::bsdf::{reflect_z, Bsdf, TransportMode};
use tandem::chi2::{chi2_test, Chart, Chi2Config, DirSample};
fn main() {
    let c = 1e-3f32;
    let s = (1.0 - c * c).sqrt();
    let wo = Vec3::new(s * 0.3f32.cos(), s * 0.3f32.sin(), c);
    let b = Bsdf::blinn_phong(Vec3::ZERO, Vec3::splat(0.9), 1e4);
    let m = TransportMode::Radiance;
    for (chart, nt, np) in [
        (
            Chart::Focused {
                axis: reflect_z(wo),
                theta0: 0.005,
            },
            31,
            61,
        ),
        (
            Chart::Focused {
                axis: reflect_z(wo),
                theta0: 0.001,
            },
            61,
            121,
        ),
        (
            Chart::Focused {
                axis: Vec3::Z,
                theta0: 0.001,
            },
            61,
            121,
        ),
        (Chart::Sphere, 301, 601),
    ] {
        let cfg = Chi2Config {
            samples: 200_000,
            n_theta: nt,
            n_phi: np,
            chart,
            ..Chi2Config::new("x")
        };
        let r = chi2_test(
            &cfg,
            |u| {
                Ok(b.sample(wo, u[2], Vec2::new(u[0], u[1]), m)
                    .map(|s| DirSample {
                        dir: s.wi,
                        pdf: s.pdf,
                        weight: s.weight(),
                    }))
            },
            |d| b.pdf(wo, d, m),
        );
        println!(
            "{:?}: integral {} returned {}",
            chart, r.integral, r.returned
        );
    }
}
