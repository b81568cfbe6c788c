//! Forward path tracing with next-event estimation and multiple importance sampling
//! (power heuristic) between light sampling and BSDF sampling, the latter guided
//! toward mirrors and glass ([`CameraScatter`]), one path at a time. Every step is one
//! of [`super::walk`]'s. The regular integrator ([`super::regular`]) runs these paths,
//! or the batch that computes the same ones side by side.

use super::depository::Depositories;
use super::guide::{CameraScatter, side_normal};
use super::walk::{self, Hit, PathState};
use super::{Counters, SampleContext};
use crate::base::Rgb;
use crate::geometry::Ray;
use crate::guiding::{Guide, Spot};
use crate::sampler::Random;
use crate::world::World;
use glam::Vec3;

/// Whether a camera path's last vertices are delta vertices after a non-delta one: the
/// light it finds then is a caustic (L S+ D), which depositories already hold.
#[derive(Clone, Copy, Debug, Default)]
pub struct CausticChain {
    /// A non-delta vertex has been seen.
    seen_non_delta: bool,
    /// Since the last non-delta vertex, only delta vertices (and at least one): the
    /// light found now is a caustic.
    pub active: bool,
}

impl CausticChain {
    /// After a scattering that was `delta`, following one that was `last_delta`.
    pub fn after(self, delta: bool, last_delta: bool) -> CausticChain {
        if delta {
            CausticChain { active: self.seen_non_delta && (self.active || !last_delta), ..self }
        } else {
            CausticChain { seen_non_delta: true, active: false }
        }
    }
}

/// What camera paths ask of path guiding ([`crate::guiding`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct Guiding<'g> {
    /// The distributions that bounces sample a share of their directions from (None:
    /// no path guiding).
    pub guide: Option<&'g Guide>,
    /// Whether paths record what their bounces find into it (a training pass).
    pub record: bool,
}

/// A non-delta bounce of a path that records into a guide, and what the path had
/// found when it left there: the light found after it is what came back along it.
#[derive(Clone, Copy, Debug)]
struct TrailVertex {
    /// Where the bounce left from, in the guide.
    spot: Spot,
    wi: Vec3,
    /// The cosine of `wi` to the shading normal.
    cos: f32,
    pdf: f32,
    /// The throughput after the bounce (and its roulette).
    beta: Rgb,
    /// The path's radiance when it left.
    l: Rgb,
    /// What the emission found by this bounce adds beyond its MIS weight: the record
    /// counts that light whole (next-event estimation found the rest from here, but
    /// the distribution should learn where it is).
    unweighted: Rgb,
}

/// The bounces a recording path has made.
#[derive(Debug, Default)]
pub struct Trail {
    vertices: Vec<TrailVertex>,
}

impl Trail {
    /// Notes a non-delta bounce from `spot`, where the shading normal is `n`, in
    /// direction `wi` of density `pdf`, after which the path's throughput is `beta` and
    /// its radiance so far `l`.
    #[inline]
    pub fn bounced(&mut self, spot: Spot, n: Vec3, wi: Vec3, pdf: f32, beta: Rgb, l: Rgb) {
        let cos = wi.dot(n).abs();
        self.vertices.push(TrailVertex { spot, wi, cos, pdf, beta, l, unweighted: Rgb::ZERO });
    }

    /// Notes that the path `path` found the emission `e` (MIS-weighted, times its
    /// throughput) at `hit`: the last bounce's record counts it whole.
    #[inline]
    pub fn found_emission(&mut self, world: &World, path: &PathState, hit: &Hit, e: Rgb) {
        if let Some(last) = self.vertices.last_mut()
            && e != Rgb::ZERO
            && !path.last.delta
        {
            last.unweighted = path.beta * world.emitted(&hit.sp, hit.wo) - e;
        }
    }

    /// Records every bounce of the path into `guide`, now that its radiance `l` is
    /// known, and empties the trail. A bounce records the light that came back times
    /// its cosine to the surface: the guide learns the integrand of a diffuse
    /// reflection (the product of the light and the cosine), not the light alone, and
    /// so sends fewer bounces off at grazing angles, where light counts for little.
    pub fn record(&mut self, guide: &Guide, l: Rgb) {
        for v in self.vertices.drain(..) {
            let came_back = l - v.l + v.unweighted;
            let (mut sum, mut n) = (0.0, 0);
            for c in 0..3 {
                if v.beta[c] > 0.0 {
                    sum += came_back[c] / v.beta[c];
                    n += 1;
                }
            }
            let radiance = if n > 0 { (sum / n as f32).max(0.0) } else { 0.0 };
            if radiance.is_finite() && v.pdf > 0.0 {
                guide.record(v.spot, v.wi, radiance * v.cos / v.pdf);
            }
        }
    }
}

/// A camera path of the regular tracer in progress: what it carries between bounces.
#[derive(Clone, Copy, Debug)]
pub struct CameraPath<'g> {
    /// The ray, throughput, depth and last scattering.
    pub path: PathState,
    /// The radiance gathered so far.
    pub l: Rgb,
    chain: CausticChain,
    /// Whether bounces are guided toward the targets.
    guided: bool,
    /// The learned distributions bounces sample from, if any.
    guide: Option<&'g Guide>,
}

impl<'g> CameraPath<'g> {
    /// A path starting along the primary ray `ray`, its bounces guided by `guide` (if
    /// any) where it has learned.
    pub fn new(world: &World, ray: Ray, caustics: Option<&Depositories>, guide: Option<&'g Guide>) -> Self {
        // Depositories hold the caustics that guided bounces would find.
        let guided = caustics.is_none() && !world.targets.is_empty();
        CameraPath {
            path: PathState::camera(ray),
            l: Rgb::ZERO,
            chain: CausticChain::default(),
            guided,
            guide,
        }
    }

    /// What the path does at the surface it reached: gathers the emission and the
    /// light there and scatters on, its bounce noted in `trail` if it has one. False
    /// when it ends here.
    #[inline(always)]
    pub fn bounce(
        &mut self,
        world: &World,
        hit: &Hit,
        caustics: Option<&Depositories>,
        rng: &mut impl Random,
        counters: &mut Counters,
        mut trail: Option<&mut Trail>,
    ) -> bool {
        let path = &mut self.path;
        if !(caustics.is_some() && self.chain.active) {
            let e = walk::emitted(world, path, hit);
            if let Some(t) = trail.as_mut() {
                t.found_emission(world, path, hit, e);
            }
            self.l += e;
        }
        if path.depth >= world.path.max_depth {
            return false;
        }
        let bsdf = walk::bsdf_at(world, hit);
        if bsdf.is_black() {
            return false;
        }
        let scatter = CameraScatter::new(&world.targets, &hit.sp, &bsdf, hit.wo, self.guided)
            .learned(self.guide, &hit.sp, &bsdf, hit.wo);
        if !bsdf.is_delta_only() {
            if let Some(deps) = caustics {
                self.l += deps.reflected(&world.geometry, path.beta, &hit.sp, &bsdf, hit.wo);
            }
            self.l += walk::direct_light(world, path, hit, &bsdf, &scatter, rng, counters);
        }
        let Some(s) = walk::sample_direction(path, hit, &bsdf, &scatter, rng) else { return false };
        self.chain = self.chain.after(s.delta, path.last.delta);
        let on = walk::scatter_onward(world, path, hit, &s, rng);
        if let (Some(t), Some(g)) = (trail, self.guide)
            && !s.delta
        {
            t.bounced(
                g.spot(hit.sp.p, side_normal(hit.sp.ng, hit.wo)),
                hit.sp.ns,
                s.wi,
                s.pdf,
                path.beta,
                self.l,
            );
        }
        on
    }

    /// The rest of the path from its current ray: the radiance it brings in all. With
    /// a guide and a `trail` (a training pass), its bounces are recorded into the guide.
    pub fn finish(
        mut self,
        world: &World,
        caustics: Option<&Depositories>,
        rng: &mut impl Random,
        counters: &mut Counters,
        mut trail: Option<&mut Trail>,
    ) -> Rgb {
        while let Some(hit) = walk::find_surface(world, &self.path, counters) {
            if !self.bounce(world, &hit, caustics, rng, counters, trail.as_deref_mut()) {
                break;
            }
        }
        if let (Some(t), Some(g)) = (trail, self.guide) {
            t.record(g, self.l);
        }
        self.l
    }
}

/// One path from the camera, its bounces guided (and, in a training pass, recorded into
/// the guide's sums) as `guiding` says.
pub fn trace(
    world: &World,
    ray: Ray,
    ctx: &mut SampleContext,
    caustics: Option<&Depositories>,
    guiding: Guiding,
) -> Rgb {
    let path = CameraPath::new(world, ray, caustics, guiding.guide);
    if guiding.record && guiding.guide.is_some() {
        let mut trail = Trail::default();
        path.finish(world, caustics, ctx.rng, ctx.counters, Some(&mut trail))
    } else {
        path.finish(world, caustics, ctx.rng, ctx.counters, None)
    }
}

/// The first surfaces without only delta lobes that the camera sees through a 16 x 12
/// grid of its image: each point, the direction back to the camera, and its BSDF.
fn first_surfaces(
    world: &World,
) -> impl Iterator<Item = (crate::geometry::SurfacePoint, Vec3, crate::material::Bsdf)> + '_ {
    let cam = &world.camera;
    let (w, h) = (cam.width as f32, cam.height as f32);
    (0..12 * 16).filter_map(move |k| {
        let (i, j) = (k % 16, k / 16);
        let film = glam::Vec2::new((i as f32 + 0.5) / 16.0 * w, (j as f32 + 0.5) / 12.0 * h);
        let ray = cam.generate_ray(film, glam::Vec2::splat(0.5));
        let sp = world.intersect(&ray)?;
        let bsdf = world.bsdf(&sp, -ray.d);
        (!bsdf.is_delta_only()).then_some((sp, -ray.d, bsdf))
    })
}

/// The share of the light that next-event estimation would bring to the surfaces the
/// camera sees, but that something blocks: over the first non-delta surfaces through
/// a 16 x 12 grid of the image, 16 light points each (stratified), the blocked
/// points' unoccluded contributions over all points' (through the BSDF, toward the
/// camera). Near 0 in a room that its lights see, near 1 in one lit from elsewhere.
pub fn blocked_light_share(world: &World) -> f64 {
    let (mut blocked, mut all) = (0.0f64, 0.0f64);
    for (sp, wo, bsdf) in first_surfaces(world) {
        for k in 0..16 {
            let u = glam::Vec2::new(((k % 4) as f32 + 0.5) / 4.0, ((k / 4) as f32 + 0.5) / 4.0);
            let u_light = (k as f32 + 0.5) / 16.0;
            let Some(ls) = world.lights.sample(&world.geometry, sp.p, sp.ng, u_light, u) else {
                continue;
            };
            let f = bsdf.eval(wo, ls.wi, crate::material::TransportMode::Radiance);
            let c = f64::from(crate::base::color::average(f * ls.radiance) * ls.wi.dot(sp.ns).abs() / ls.pdf);
            if !(c > 0.0 && c.is_finite()) {
                continue;
            }
            all += c;
            if world.shadow_ray(&sp, &ls.point).is_some_and(|r| world.blocked(&r)) {
                blocked += c;
            }
        }
    }
    if all > 0.0 { blocked / all } else { 1.0 }
}

/// `auto`'s rule for path guiding: on where most of the direct light that the camera's
/// surfaces would receive is blocked ([`blocked_light_share`] above
/// [`crate::guiding::AUTO_BLOCKED_SHARE`]), so that their light comes by other surfaces,
/// and that light comes unevenly from their directions ([`bounce_light_spread`] above
/// [`crate::guiding::AUTO_SPREAD`]).
pub fn guiding_pays(world: &World) -> bool {
    blocked_light_share(world) > crate::guiding::AUTO_BLOCKED_SHARE
        && bounce_light_spread(world) > crate::guiding::AUTO_SPREAD
}

/// How unevenly the light that reaches the camera's first surfaces after one bounce
/// comes from their directions: over a 16 x 12 grid of the image, 16 cosine-distributed
/// directions from each first non-delta surface, each carrying the direct light (one
/// light point, unoccluded only) that the surface it reaches reflects back; the mean
/// over the surfaces of the second moment of those estimates over their squared mean.
/// 1 when the light comes evenly from every direction; large when it comes through a
/// small opening.
pub fn bounce_light_spread(world: &World) -> f64 {
    use crate::material::TransportMode::Radiance;
    let (mut sum, mut count) = (0.0f64, 0usize);
    for (sp, wo, bsdf) in first_surfaces(world) {
        let (mut m1, mut m2) = (0.0f64, 0.0f64);
        for k in 0..16 {
            let u = glam::Vec2::new(((k % 4) as f32 + 0.5) / 4.0, ((k / 4) as f32 + 0.5) / 4.0);
            let Some(s) = bsdf.sample(wo, 0.5, u, Radiance) else { continue };
            let Some(q) = world.intersect(&world.spawn(&sp, s.wi)) else { continue };
            let back = -s.wi;
            let bq = world.bsdf(&q, back);
            if bq.is_delta_only() {
                continue;
            }
            let u2 = glam::Vec2::new(((k % 4) as f32 + 0.25) / 4.0, ((k / 4) as f32 + 0.75) / 4.0);
            let Some(ls) = world.lights.sample(&world.geometry, q.p, q.ng, (k as f32 + 0.5) / 16.0, u2)
            else {
                continue;
            };
            if world.shadow_ray(&q, &ls.point).is_some_and(|r| world.blocked(&r)) {
                continue;
            }
            let f = bq.eval(back, ls.wi, Radiance);
            let x = f64::from(crate::base::color::average(f * ls.radiance) * ls.wi.dot(q.ns).abs() / ls.pdf);
            if x.is_finite() && x > 0.0 {
                m1 += x / 16.0;
                m2 += x * x / 16.0;
            }
        }
        if m1 > 0.0 {
            sum += m2 / (m1 * m1);
            count += 1;
        }
    }
    if count > 0 { sum / count as f64 } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Aabb;
    use crate::sampler::Rng;
    use crate::sampling::uniform_sphere;
    use std::f32::consts::PI;

    /// Light of one radiance from every direction above a floor: a guide trained on the
    /// floor's bounces learns the light times its cosine (density cos / pi), the
    /// integrand of a diffuse reflection, and not the light alone (1 / 2 pi).
    #[test]
    fn records_teach_the_light_times_its_cosine() {
        let mut guide = Guide::new(Aabb { min: Vec3::ZERO, max: Vec3::ONE }, 1.0);
        let mut rng = Rng::new(5, 6, 7);
        let mut trail = Trail::default();
        // Passes that cut the quadtrees finer where the energy is.
        for pass in 0..6 {
            for _ in 0..100_000 {
                let p = Vec3::new(rng.uniform(), rng.uniform(), 0.5);
                let w = uniform_sphere(rng.uniform2());
                let w = if w.z < 0.0 { -w } else { w };
                trail.bounced(guide.spot(p, Vec3::Z), Vec3::Z, w, 0.5 / PI, Rgb::ONE, Rgb::ZERO);
                trail.record(&guide, Rgb::ONE);
            }
            guide.refine(1 << pass);
        }
        let learned = guide.at(guide.spot(Vec3::new(0.3, 0.6, 0.5), Vec3::Z)).expect("learned");
        for theta in [0.2f32, 0.6, 1.0] {
            let w = Vec3::new(theta.sin() * 0.6, theta.sin() * 0.8, theta.cos());
            let (pdf, want) = (learned.pdf(w), theta.cos() / PI);
            assert!((pdf / want - 1.0).abs() < 0.15, "at {theta}: {pdf} against {want}");
        }
    }
}
