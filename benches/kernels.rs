//! Kernel and scaling benchmarks: BVH build, ray traversal (coherent camera rays and
//! incoherent diffuse bounces), BSDF sampling, and render time against triangle count,
//! resolution and threads. Run with `cargo bench --bench kernels`.

use glam::{Vec2, Vec3};
use rayfile::base::Rgb;
use rayfile::geometry::{Bvh, Geometry, MeshShape, Prim, Ray, SurfacePoint};
use rayfile::material::{Bsdf, TransportMode};
use rayfile::mesh::MeshData;
use rayfile::sampler::Rng;
use rayfile::scene::{Material, SideCoefficients};
use std::sync::Arc;
use std::time::Instant;

/// A sphere tessellated into about `n` triangles (a latitude-longitude grid).
fn sphere_mesh(n: usize) -> Vec<Prim> {
    let rings = ((n as f64 / 2.0).sqrt() as usize).max(2);
    let segs = n / (2 * rings).max(1);
    let point = |i: usize, j: usize| {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        let ph = 2.0 * std::f32::consts::PI * j as f32 / segs as f32;
        Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin())
    };
    let mut prims = Vec::with_capacity(2 * rings * segs);
    for i in 0..rings {
        for j in 0..segs {
            let (a, b, c, d) = (point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1));
            prims.push(Prim::Triangle([a, b, c]));
            prims.push(Prim::Triangle([a, c, d]));
        }
    }
    prims
}

fn best_of<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..runs {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (best, out.expect("at least one run"))
}

/// The triangles of `sphere_mesh(n)` as one mesh: shared vertices, an index per corner.
fn sphere_mesh_data(n: usize) -> MeshData {
    let mut data = MeshData::default();
    for p in sphere_mesh(n) {
        if let Prim::Triangle(c) = p {
            let first = data.positions.len() as u32;
            data.positions.extend(c);
            data.triangles.push([first, first + 1, first + 2]);
        }
    }
    data
}

fn bvh_build() {
    println!("BVH build (binned SAH, all threads; best of 3)");
    let sizes = std::env::var("BUILD_SIZES").map_or_else(
        |_| vec![1_000, 10_000, 100_000, 1_000_000, 4_000_000],
        |v| v.split(',').filter_map(|s| s.trim().parse().ok()).collect(),
    );
    for &n in &sizes {
        let geo = Geometry::from_prims(sphere_mesh(n));
        let (t, bvh) = best_of(3, || Bvh::build(&geo));
        println!("  {:>9} triangles: {:>8.3} s  ({} wide nodes)", geo.prims.len(), t, bvh.node_count());
    }
    // The same triangles as one mesh, as `#mesh` files give them.
    for &n in sizes.iter().filter(|&&n| n >= 1_000_000) {
        let data = sphere_mesh_data(n);
        let count = data.triangles.len();
        let mut geo = Geometry::from_prims(vec![Prim::Mesh(0)]);
        geo.meshes = vec![MeshShape::new(Arc::new(data), Vec3::ZERO, false)];
        let (t, bvh) = best_of(3, || Bvh::build(&geo));
        println!(
            "  {count:>9} triangles, one mesh: {t:>8.3} s  ({:.1} bytes per triangle)",
            bvh.memory_bytes() as f64 / count as f64
        );
    }
}

/// About `n` triangles as 1000 small tessellated spheres scattered in [-1, 1]^3.
fn sphere_field(n: usize) -> Vec<Prim> {
    let mut rng = Rng::new(5, 6, 7);
    let unit = sphere_mesh(n / 1000);
    let mut prims = Vec::with_capacity(n);
    for _ in 0..1000 {
        let c = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 2.0 - 1.0;
        prims.extend(unit.iter().map(|p| match p {
            Prim::Triangle(t) => Prim::Triangle(t.map(|v| c + v * 0.06)),
            other => *other,
        }));
    }
    prims
}

fn traversal() {
    println!("Ray traversal, one thread, 1M triangles (1000 tessellated spheres)");
    let geo = Geometry::from_prims(sphere_field(1_000_000));
    let bvh = Bvh::build(&geo);
    let (used, lanes) = bvh.triangle_lanes();
    println!(
        "  {} kernels; BVH {:.1} bytes per triangle, {} wide nodes, {:.2} of {} packet lanes used",
        bvh.isa().name(),
        bvh.memory_bytes() as f64 / geo.prims.len() as f64,
        bvh.node_count(),
        used as f64 / lanes as f64,
        lanes
    );
    let n = 1_000_000;
    // Coherent: camera rays from a pinhole through a grid covering the spheres, in
    // packets of 4 x 2 pixels (`Bvh::intersect8`), then one by one.
    let side = (n as f64).sqrt() as usize;
    let eye = Vec3::new(0.0, 0.0, 3.0);
    let camera = |x: usize, y: usize| {
        let p = Vec3::new(x as f32 / side as f32 * 2.4 - 1.2, y as f32 / side as f32 * 2.4 - 1.2, 0.0);
        Ray::new(eye, (p - eye).normalize())
    };
    let (t, hits) = best_of(3, || {
        let mut hits = 0usize;
        for y0 in (0..side).step_by(2) {
            for x0 in (0..side).step_by(4) {
                let rays: [Ray; 8] = std::array::from_fn(|l| camera(x0 + (l & 3), y0 + (l >> 2)));
                hits += bvh.intersect8(&rays).iter().filter(|h| h.is_some()).count();
            }
        }
        hits
    });
    println!(
        "  coherent (camera):   {:>6.2} M rays/s ({hits} hits; 4 x 2 packets)",
        (side * side) as f64 / t / 1e6
    );
    let (t, hits) = best_of(3, || {
        let mut hits = 0usize;
        for y in 0..side {
            for x in 0..side {
                hits += bvh.intersect(&camera(x, y)).is_some() as usize;
            }
        }
        hits
    });
    println!("  camera, ray by ray:  {:>6.2} M rays/s ({hits} hits)", (side * side) as f64 / t / 1e6);
    // Incoherent: from points on the surfaces, cosine-distributed about the outward normal.
    let mut rng = Rng::new(1, 2, 3);
    let rays: Vec<Ray> = (0..n)
        .map(|_| {
            let i = (rng.next_u32() as usize) % geo.prims.len();
            let sp = geo.sample_area(i, rng.uniform2());
            // `sphere_mesh` winds its triangles so that their normals point inward.
            let out = -sp.ng;
            let d = rayfile::sampling::Frame::new(out)
                .to_world(rayfile::sampling::cosine_hemisphere(rng.uniform2()));
            Ray::new(rayfile::geometry::offset_origin(sp.p, sp.ng, d), d)
        })
        .collect();
    let (t, hits) = best_of(3, || rays.iter().filter(|r| bvh.intersect(r).is_some()).count());
    println!("  incoherent (bounce): {:>6.2} M rays/s ({hits} hits)", n as f64 / t / 1e6);
    let (t, _) = best_of(3, || rays.iter().filter(|r| bvh.occluded(r)).count());
    println!("  incoherent shadow:   {:>6.2} M rays/s", n as f64 / t / 1e6);
}

fn bsdf_sampling() {
    println!("BSDF sampling, one thread");
    let side = |d: f32, s: f32, n: f32| SideCoefficients {
        diffuse: Rgb::splat(d),
        specular: Rgb::splat(s),
        exponent: n,
    };
    let mat = |d, s, n, kt, rs, rn| Material {
        surface: side(d, s, n),
        emission: Rgb::ZERO,
        internal: side(d, s, n),
        transmit_diffuse: Rgb::ZERO,
        transmit_specular: Rgb::splat(rs),
        transmit_exponent: rn,
        kt,
        ior: 1.5,
        texture: None,
    };
    let sp = SurfacePoint { p: Vec3::ZERO, ng: Vec3::Z, ns: Vec3::Z, uv: Vec2::ZERO, prim: 0, tri: 0 };
    let wo = Vec3::new(0.3, 0.2, 0.93).normalize();
    for (name, m) in [
        ("lambert", mat(0.8, 0.0, 0.0, 0.0, 0.0, 0.0)),
        ("phong n=50 + lambert", mat(0.4, 0.4, 50.0, 0.0, 0.0, 0.0)),
        ("smooth glass", mat(0.0, 0.0, 0.0, 1.0, 1.0, f32::INFINITY)),
    ] {
        let n = 2_000_000;
        let mut rng = Rng::new(9, 9, 9);
        let (t, sum) = best_of(3, || {
            let mut sum = 0.0f32;
            for _ in 0..n {
                let b = Bsdf::new(&m, &[], &sp, wo);
                if let Some(s) = b.sample(wo, rng.uniform(), rng.uniform2(), TransportMode::Radiance) {
                    sum += s.f.x * s.wi.z.abs() / s.pdf;
                }
            }
            sum
        });
        println!("  {name:<22} {:>6.1} M samples/s (mean weight {:.3})", n as f64 / t / 1e6, sum / n as f32);
    }
}

/// A scene: the cornell box walls and light of the shipped scene plus a tessellated
/// sphere of about `n` triangles.
fn cornell_with_mesh(n: usize, res: (u32, u32)) -> String {
    let base = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/cornell.ray"))
        .expect("scene");
    let base: String =
        base.lines().filter(|l| !l.starts_with("#shape_box")).map(|l| format!("{l}\n")).collect();
    let mut s = base + &format!("#resolution {} {}\n#N 1\n", res.0, res.1);
    let first = 24; // vertices the scene declares
    let mesh = sphere_mesh(n);
    for (k, p) in mesh.iter().enumerate() {
        if let Prim::Triangle(t) = p {
            for v in t {
                let v = *v * 0.5 + Vec3::new(0.0, -0.45, 0.0);
                s += &format!("#vertex {} {} {} 0 1 0 0 0\n", v.x, v.y, v.z);
            }
            let i = first + 3 * k;
            s += &format!("#shape_triangle 0 {} {} {} 0\n", i, i + 1, i + 2);
        }
    }
    s
}

fn render_time(text: &str, threads: usize) -> (f64, f64) {
    let dir = std::env::temp_dir().join(format!("rayfile-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("scene.ray");
    std::fs::write(&path, text).expect("write scene");
    let loaded = rayfile::world::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let opts = rayfile::session::RenderOptions {
        threads: Some(threads),
        max_depth: Some(8),
        no_russian: true,
        ..Default::default()
    };
    let (_, stats) = rayfile::session::render(&loaded, &opts).unwrap_or_else(|e| panic!("{e}"));
    (stats.render_seconds + stats.bvh_seconds, stats.rays as f64 / stats.render_seconds)
}

fn scaling() {
    println!("Render scaling (cornell box + tessellated sphere, 16 spp, depth 8, no roulette)");
    println!("  triangles (320x240, 2 threads):");
    for n in [1_000usize, 10_000, 100_000, 1_000_000] {
        let (t, rps) = render_time(&cornell_with_mesh(n, (320, 240)), 2);
        println!("    {n:>9}: {t:>7.2} s  {:>6.2} M rays/s", rps / 1e6);
    }
    println!("  resolution (10k triangles, 2 threads):");
    for res in [(160u32, 120u32), (320, 240), (640, 480)] {
        let (t, rps) = render_time(&cornell_with_mesh(10_000, res), 2);
        println!("    {:>4}x{:<4}: {t:>7.2} s  {:>6.2} M rays/s", res.0, res.1, rps / 1e6);
    }
    println!("  threads (10k triangles, 320x240):");
    let text = cornell_with_mesh(10_000, (320, 240));
    let (t1, _) = render_time(&text, 1);
    let (t2, _) = render_time(&text, 2);
    println!("    1 thread: {t1:.2} s, 2 threads: {t2:.2} s, speed-up {:.2}x", t1 / t2);
}

fn main() {
    let only: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let run = |name: &str| only.is_empty() || only.iter().any(|o| name.contains(o.as_str()));
    if run("build") {
        bvh_build();
    }
    if run("traversal") {
        traversal();
    }
    if run("bsdf") {
        bsdf_sampling();
    }
    if run("scaling") {
        scaling();
    }
}
