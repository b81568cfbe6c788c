//! The scene as the integrators query it: geometry with its hierarchy, materials,
//! textures, lights and camera, with the queries every integrator shares.

mod assets;

pub use assets::{Assets, LoadedScene, load};

use crate::base::Rgb;
use crate::camera::Camera;
use crate::geometry::small::SmallScene;
use crate::geometry::{Bvh, Geometry, Ray, SurfacePoint, offset_origin};
use crate::light::{LightSampler, Lights};
use crate::material::Bsdf;
use crate::material::texture::Texture;
use crate::sampler::Sampler;
use crate::scene::{Material, Settings};
use crate::targets::Targets;
use glam::{Vec2, Vec3};

/// How paths end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSettings {
    /// Largest number of scattering events in a path.
    pub max_depth: u32,
    /// Probability of ending a path after each scattering event.
    pub russian_roulette: f32,
}

/// Without `#russian`, paths stop after this many scattering events.
pub const DEFAULT_MAX_DEPTH: u32 = 16;
/// With `#russian`, roulette ends paths; this cap only bounds the work per path.
pub const ROULETTE_MAX_DEPTH: u32 = 1024;

impl PathSettings {
    /// Russian roulette after a scattering event: whether the path goes on. A survivor's
    /// throughput is divided by 1 - p; a path whose throughput is zero or not finite ends.
    /// `u` is drawn only when the scene uses roulette.
    #[inline]
    pub fn survives(&self, beta: &mut Rgb, u: impl FnOnce() -> f32) -> bool {
        let p = self.russian_roulette;
        if p > 0.0 {
            if u() < p {
                return false;
            }
            *beta /= 1.0 - p;
        }
        beta.max_element() > 0.0 && beta.is_finite()
    }

    /// The scene's roulette, and the depth limit given on the command line (if any).
    pub fn new(settings: &Settings, max_depth: Option<u32>) -> PathSettings {
        let rr = settings.russian_roulette.unwrap_or(0.0);
        let default = if rr > 0.0 { ROULETTE_MAX_DEPTH } else { DEFAULT_MAX_DEPTH };
        PathSettings { max_depth: max_depth.unwrap_or(default), russian_roulette: rr }
    }
}

/// Everything an integrator needs to trace paths.
pub struct World {
    /// Shapes in world space.
    pub geometry: Geometry,
    /// Acceleration structure over them.
    pub bvh: Bvh,
    /// The same shapes for batches of rays, when there are few enough to test them all.
    pub small: Option<SmallScene>,
    /// Materials, by index.
    pub materials: Vec<Material>,
    /// Decoded textures, by index.
    pub textures: std::sync::Arc<[Texture]>,
    /// Emitters.
    pub lights: Lights,
    /// The shapes with a mirror or refraction, which light paths and camera bounces
    /// are sent toward.
    pub targets: Targets,
    /// The camera at the output resolution.
    pub camera: Camera,
    /// Scene settings (sampling, integrator).
    pub settings: Settings,
    /// Depth and roulette.
    pub path: PathSettings,
    /// Each untextured material's BSDF on its normal and its inner side, made once.
    unplaced: Vec<Option<[Bsdf; 2]>>,
}

/// Where `sampler` weighs the light samplers (`Lights::new`): for `auto`, the points
/// and normals that the camera sees first through a grid of 16 x 12 points of its
/// image; none for the others, which do not weigh.
fn receivers_for(sampler: LightSampler, bvh: &Bvh, geo: &Geometry, camera: &Camera) -> Vec<(Vec3, Vec3)> {
    if sampler != LightSampler::Auto {
        return Vec::new();
    }
    let (w, h) = (camera.width as f32, camera.height as f32);
    let mut seen = Vec::new();
    for j in 0..12 {
        for i in 0..16 {
            let film = Vec2::new((i as f32 + 0.5) / 16.0 * w, (j as f32 + 0.5) / 12.0 * h);
            let ray = camera.generate_ray(film, Vec2::splat(0.5));
            if let Some(hit) = bvh.intersect(&ray).as_ref() {
                let sp = geo.surface_point(&ray, hit);
                seen.push((sp.p, sp.ng));
            }
        }
    }
    seen
}

impl World {
    /// Builds the world of a loaded scene at `width x height`, lights chosen by `auto`.
    pub fn new(loaded: &LoadedScene, width: u32, height: u32, path: PathSettings) -> World {
        World::with_light_sampler(loaded, width, height, path, LightSampler::Auto)
    }

    /// [`World::new`] with next-event estimation choosing lights as `sampler` says.
    pub fn with_light_sampler(
        loaded: &LoadedScene,
        width: u32,
        height: u32,
        path: PathSettings,
        sampler: LightSampler,
    ) -> World {
        let scene = &loaded.file.scene;
        let geometry = Geometry::new(scene, &loaded.assets.meshes);
        let bvh = Bvh::build(&geometry);
        let small = SmallScene::new(&geometry);
        let camera = Camera::new(&scene.camera, scene.settings.depth_of_field, width, height);
        let receivers = receivers_for(sampler, &bvh, &geometry, &camera);
        let lights = Lights::new(&geometry, &scene.materials, sampler, &receivers);
        let targets = Targets::new(&geometry, &scene.materials);
        let unplaced = scene
            .materials
            .iter()
            .map(|m| {
                m.texture.is_none().then(|| [true, false].map(|outside| Bsdf::unplaced(m, outside, None)))
            })
            .collect();
        World {
            unplaced,
            geometry,
            bvh,
            small,
            materials: scene.materials.clone(),
            textures: loaded.assets.textures.clone(),
            lights,
            targets,
            camera,
            settings: scene.settings.clone(),
            path,
        }
    }

    /// Next-event estimation chooses its lights as `sampler` says from now on.
    pub fn set_light_sampler(&mut self, sampler: LightSampler) {
        let receivers = receivers_for(sampler, &self.bvh, &self.geometry, &self.camera);
        self.lights = Lights::new(&self.geometry, &self.materials, sampler, &receivers);
    }

    /// The nearest surface along the ray.
    // The traversal and the surface point are inlined here: returned through memory,
    // the hit was read back in wider loads than its stores, which cannot forward and
    // stall. (Inlining this function into the integrators in turn was slower.) The hit
    // is read where the traversal wrote it, field by field: moved out of the `Option`,
    // it was copied in one 16-byte load across three of the traversal's stores, which
    // stalled as well.
    pub fn intersect(&self, ray: &Ray) -> Option<SurfacePoint> {
        let found = self.bvh.intersect(ray);
        let hit = found.as_ref()?;
        Some(self.geometry.surface_point(ray, hit))
    }

    /// Whether the segment between two surface points is blocked. Both ends are moved
    /// off their surfaces toward each other.
    pub fn occluded(&self, a: &SurfacePoint, b: &SurfacePoint) -> bool {
        self.shadow_ray(a, b).is_some_and(|ray| self.blocked(&ray))
    }

    /// The ray that [`World::occluded`] traces between two surface points; None when
    /// they coincide (nothing can block them).
    pub fn shadow_ray(&self, a: &SurfacePoint, b: &SurfacePoint) -> Option<Ray> {
        let d = b.p - a.p;
        let o = offset_origin(a.p, a.ng, d);
        let t = offset_origin(b.p, b.ng, -d);
        let w = t - o;
        let len = w.length();
        (len > 0.0).then(|| Ray { o, d: w / len, t_max: len * (1.0 - 1e-5) })
    }

    /// Whether anything lies along a shadow ray.
    pub fn blocked(&self, ray: &Ray) -> bool {
        self.bvh.occluded(ray)
    }

    /// A ray leaving surface point `sp` in direction `d`.
    pub fn spawn(&self, sp: &SurfacePoint, d: Vec3) -> Ray {
        Ray::new(offset_origin(sp.p, sp.ng, d), d)
    }

    /// The material of the shape at `sp`.
    pub fn material(&self, sp: &SurfacePoint) -> &Material {
        &self.materials[self.material_index(sp)]
    }

    fn material_index(&self, sp: &SurfacePoint) -> usize {
        self.geometry.material[sp.prim as usize] as usize
    }

    /// The BSDF of untextured material `m` on its outside (normal) side or not, before
    /// it is placed at a point (None for a textured material).
    #[inline(always)]
    pub fn unplaced_bsdf(&self, m: usize, outside: bool) -> Option<&Bsdf> {
        self.unplaced.get(m)?.as_ref().map(|sides| &sides[usize::from(!outside)])
    }

    /// The material index of the shape at `sp`.
    #[inline(always)]
    pub fn material_of(&self, prim: u32) -> usize {
        self.geometry.material[prim as usize] as usize
    }

    /// The BSDF at `sp` for a path arriving from `wo` (pointing away from the surface).
    pub fn bsdf(&self, sp: &SurfacePoint, wo: Vec3) -> Bsdf {
        let m = self.material_index(sp);
        match self.unplaced.get(m) {
            Some(Some(sides)) => {
                let outside = wo.dot(sp.ng) >= 0.0;
                sides[usize::from(!outside)].placed(sp, outside)
            }
            _ => Bsdf::new(&self.materials[m], &self.textures, sp, wo),
        }
    }

    /// The world of `tests/data/<file>` at `width x height`, with at most `max_depth`
    /// scattering events and no roulette (for the library's tests).
    #[cfg(test)]
    pub(crate) fn of_test_scene(file: &str, width: u32, height: u32, max_depth: u32) -> World {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(file);
        let loaded = load(&path).unwrap_or_else(|e| panic!("{e}"));
        World::new(&loaded, width, height, PathSettings { max_depth, russian_roulette: 0.0 })
    }

    /// Image position of a sample of pixel (x, y) in stratification cell `cell` (SW x
    /// SH cells, in row order), jittered by two random numbers.
    #[inline]
    pub fn film_position(&self, x: u32, y: u32, cell: u64, rng: &mut Sampler) -> Vec2 {
        let st = &self.settings;
        let (cx, cy) = ((cell % st.strata_x as u64) as f32, (cell / st.strata_x as u64) as f32);
        let j = rng.uniform2();
        Vec2::new(x as f32 + (cx + j.x) / st.strata_x as f32, y as f32 + (cy + j.y) / st.strata_y as f32)
    }

    /// The camera ray of a sample of pixel (x, y) in cell `cell`, drawn from the
    /// sample's numbers: its film position, then its lens point.
    #[inline]
    pub fn primary_ray(&self, x: u32, y: u32, cell: u64, rng: &mut Sampler) -> Ray {
        let film = self.film_position(x, y, cell, rng);
        // A pinhole needs no lens point: skipping its dimension keeps the later ones
        // where they were.
        let u_lens = if self.camera.lens_radius > 0.0 {
            rng.uniform2()
        } else {
            rng.skip(1);
            Vec2::ZERO
        };
        self.camera.generate_ray(film, u_lens)
    }

    /// Radiance emitted at `sp` toward `w`.
    pub fn emitted(&self, sp: &SurfacePoint, w: Vec3) -> Rgb {
        self.lights.emitted(sp, w)
    }
}
