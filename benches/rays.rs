//! Traversal on the rays of real renders, beside Embree's (`bench/embree-rays.cpp`).
//!
//!     cargo bench --features record-rays --bench rays -- record SCENE.ray OUT [render options]
//!     cargo bench --bench rays -- time SCENE.ray OUT [rounds]
//!     cargo bench --bench rays -- split SCENE.ray OUT ROUNDS [render options]
//!
//! `record` renders the scene on one thread with the ray log on (`geometry::record`)
//! and writes `OUT.rays` (every ray in the order it was traced) and `OUT.tris` (the
//! scene's triangles as nine f32 corners each, boxes as twelve triangles) with
//! `OUT.spheres` (centre and radius, four f32 each), which the Embree benchmark reads.
//! Render options: `--samples N` (per cell), `--resolution WxH`, `--max-depth D`,
//! `--integrator NAME`, `--russian` (the scene's roulette; without it none).
//!
//! `time` traces the recorded rays of each kind again with the kernels, one thread, in
//! two orders: as the render traced them, and pixel-major (by depth, then pixel, then
//! sample: the order of a wavefront renderer whose lanes hold one pixel's samples).
//! Single rays, and groups of 8 and 16 consecutive rays of one kind through the packet
//! queries. It prints M rays/s of the thread's processor time (other load on the
//! machine does not count), the median of `rounds` (default 5).
//!
//! `split` renders the scene again with the recording's options (the same rays, on one
//! thread, without the ray log: build it without the feature) and times its processor
//! time, then the recorded rays one by one as traced: what the render spends outside
//! traversal is the difference. Medians of `ROUNDS`; also per 16 samples per pixel.

use rayfile::geometry::record::{self, RayKind, Recorded};
use rayfile::geometry::{Aabb, Bvh, PACKET_RAYS, Prim, Ray};
use rayfile::session::RenderOptions;
use rayfile::world::{self, PathSettings, World};
use std::path::{Path, PathBuf};

fn fail(msg: impl std::fmt::Display) -> ! {
    eprintln!("rays: {msg}");
    std::process::exit(2)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    match args.first().map(String::as_str) {
        Some("record") if args.len() >= 3 => {
            record_rays(Path::new(&args[1]), Path::new(&args[2]), &args[3..])
        }
        Some("time") if args.len() >= 3 => {
            let rounds = args.get(3).map_or(5, |r| r.parse().unwrap_or_else(|_| fail("rounds: a number")));
            time_rays(Path::new(&args[1]), Path::new(&args[2]), rounds, &args[4..])
        }
        Some("split") if args.len() >= 4 => {
            let rounds = args[3].parse().unwrap_or_else(|_| fail("rounds: a number"));
            split(Path::new(&args[1]), Path::new(&args[2]), rounds, &args[4..])
        }
        // `cargo bench` without arguments runs every bench: this one needs them.
        _ => eprintln!(
            "rays: usage: record SCENE.ray OUT [options] | time SCENE.ray OUT [rounds [KIND...]] | split SCENE.ray OUT ROUNDS [options]"
        ),
    }
}

/// The render's time outside traversal: its processor time less that of its rays at
/// the kernels' rate.
fn split(scene: &Path, out: &Path, rounds: usize, opts: &[String]) {
    if cfg!(feature = "record-rays") {
        fail(
            "split times the render itself: build it without the ray log (cargo bench --bench rays -- split ...)",
        );
    }
    let o = render_options(opts);
    let loaded = world::load(scene).unwrap_or_else(|e| fail(e));
    let mut renders = Vec::new();
    let mut spp = 0;
    for _ in 0..rounds.max(1) {
        let t = process_seconds();
        let (_, stats) = rayfile::session::render(&loaded, &o).unwrap_or_else(|e| fail(e));
        // The hierarchy's build is not the render's work between rays.
        renders.push(process_seconds() - t - stats.bvh_seconds);
        spp = stats.samples_per_pixel;
    }
    let render = median(renders);
    let w = World::new(&loaded, 1, 1, PathSettings { max_depth: 1, russian_roulette: 0.0 });
    let path = with_ext(out, ".rays");
    let all = record::read(&path).unwrap_or_else(|e| fail(format!("{}: {e}", path.display())));
    let mut traversal = 0.0;
    let mut parts = Vec::new();
    for kind in RayKind::ALL {
        let rays: Vec<Ray> = all.iter().filter(|r| r.kind == kind).map(|r| r.ray).collect();
        if rays.is_empty() {
            continue;
        }
        let (rate, _) = rate(rounds.max(1), rays.len(), || singles(&w.bvh, &rays, kind.is_shadow()));
        let seconds = rays.len() as f64 / (rate * 1e6);
        traversal += seconds;
        parts.push(format!("{} {seconds:.3} s", kind.name()));
    }
    let per16 = 16.0 / spp.max(1) as f64;
    println!(
        "{}: {} spp, one thread, processor seconds (median of {}; kernels {})",
        scene.display(),
        spp,
        rounds.max(1),
        w.bvh.isa().name()
    );
    println!("  render (without the build)  {render:>7.3} s   per 16 spp {:>7.3} s", render * per16);
    println!(
        "  its {} rays, one by one    {traversal:>7.3} s   per 16 spp {:>7.3} s   ({})",
        all.len(),
        traversal * per16,
        parts.join(", ")
    );
    println!(
        "  outside traversal           {:>7.3} s   per 16 spp {:>7.3} s",
        render - traversal,
        (render - traversal) * per16
    );
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn with_ext(out: &Path, ext: &str) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(ext);
    PathBuf::from(s)
}

/// The render options of `record` and `split`: one thread, no roulette unless asked.
fn render_options(opts: &[String]) -> RenderOptions {
    let mut o = RenderOptions { threads: Some(1), no_russian: true, ..Default::default() };
    let mut it = opts.iter();
    while let Some(a) = it.next() {
        let mut value = || it.next().unwrap_or_else(|| fail(format!("{a} needs a value")));
        match a.as_str() {
            "--samples" => o.samples_per_cell = Some(value().parse().unwrap_or_else(|_| fail("--samples N"))),
            "--max-depth" => o.max_depth = Some(value().parse().unwrap_or_else(|_| fail("--max-depth D"))),
            "--russian" => o.no_russian = false,
            "--resolution" => {
                let v = value();
                let (w, h) = v.split_once('x').unwrap_or_else(|| fail("--resolution WxH"));
                o.resolution = Some((
                    w.parse().unwrap_or_else(|_| fail("width")),
                    h.parse().unwrap_or_else(|_| fail("height")),
                ));
            }
            "--integrator" => {
                o.integrator = Some(value().parse().unwrap_or_else(|e| fail(format!("--integrator: {e}"))))
            }
            other => fail(format!("unknown option {other}")),
        }
    }
    o
}

fn record_rays(scene: &Path, out: &Path, opts: &[String]) {
    if !cfg!(feature = "record-rays") {
        fail("record needs the ray log: cargo bench --features record-rays --bench rays -- record ...");
    }
    let o = render_options(opts);
    // SAFETY: set before any thread of the render starts; nothing else reads it yet.
    unsafe { std::env::set_var("RAYFILE_RECORD_RAYS", with_ext(out, ".rays")) };
    let loaded = world::load(scene).unwrap_or_else(|e| fail(e));
    rayfile::session::render(&loaded, &o).unwrap_or_else(|e| fail(e));
    let n = record::finish().unwrap_or_else(|e| fail(format!("cannot write the rays: {e}")));
    let w = World::new(&loaded, 1, 1, PathSettings { max_depth: 1, russian_roulette: 0.0 });
    let (tris, spheres) = scene_shapes(&w);
    write_f32(&with_ext(out, ".tris"), &tris);
    write_f32(&with_ext(out, ".spheres"), &spheres);
    println!(
        "{n} rays, {} triangles, {} spheres: {}.rays / .tris / .spheres",
        tris.len() / 9,
        spheres.len() / 4,
        out.display()
    );
}

/// The scene's triangles (nine f32 each, boxes as twelve) and spheres (four f32 each).
fn scene_shapes(w: &World) -> (Vec<f32>, Vec<f32>) {
    let geo = &w.geometry;
    let (mut tris, mut spheres) = (Vec::new(), Vec::new());
    let mut push = |t: [glam::Vec3; 3]| tris.extend(t.iter().flat_map(|v| v.to_array()));
    for (i, p) in geo.prims.iter().enumerate() {
        match p {
            Prim::Sphere { center, radius } => spheres.extend([center.x, center.y, center.z, *radius]),
            Prim::Box(b) => box_triangles(b).into_iter().for_each(&mut push),
            Prim::Triangle(_) | Prim::Mesh(_) => {
                let n = match p {
                    Prim::Mesh(m) => geo.meshes[*m as usize].len() as u32,
                    _ => 1,
                };
                for t in 0..n {
                    if let Some(c) = geo.triangle_corners(i, t) {
                        push(c);
                    }
                }
            }
        }
    }
    (tris, spheres)
}

fn box_triangles(b: &Aabb) -> Vec<[glam::Vec3; 3]> {
    let c = |i: usize| {
        glam::Vec3::new(
            if i & 1 == 0 { b.min.x } else { b.max.x },
            if i & 2 == 0 { b.min.y } else { b.max.y },
            if i & 4 == 0 { b.min.z } else { b.max.z },
        )
    };
    let faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
    faces.iter().flat_map(|f| [[c(f[0]), c(f[1]), c(f[2])], [c(f[0]), c(f[2]), c(f[3])]]).collect()
}

fn write_f32(path: &Path, v: &[f32]) {
    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap_or_else(|e| fail(format!("cannot write {}: {e}", path.display())));
}

/// Processor time of the calling thread in seconds: what other work on the machine
/// takes from a run does not count.
fn thread_seconds() -> f64 {
    cpu_seconds(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// Processor time of the whole process (the render's pool threads included).
fn process_seconds() -> f64 {
    cpu_seconds(libc::CLOCK_PROCESS_CPUTIME_ID)
}

fn cpu_seconds(clock: libc::clockid_t) -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `t` is a valid timespec to write.
    unsafe { libc::clock_gettime(clock, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// The median of `rounds` timings of `f` over `n` rays, in M rays/s of the thread's
/// processor time, and what it found.
fn rate(rounds: usize, n: usize, mut f: impl FnMut() -> usize) -> (f64, usize) {
    let mut rates = Vec::new();
    let mut found = 0;
    for _ in 0..rounds {
        let t = thread_seconds();
        found = std::hint::black_box(f());
        rates.push(n as f64 / (thread_seconds() - t) / 1e6);
    }
    (median(rates), found)
}

/// Hits (or blocked rays) of `rays`, one at a time.
fn singles(bvh: &Bvh, rays: &[Ray], shadow: bool) -> usize {
    match shadow {
        true => rays.iter().filter(|r| bvh.occluded(r)).count(),
        false => rays.iter().filter(|r| bvh.intersect(r).is_some()).count(),
    }
}

/// Hits of `rays` in groups of eight (the rest one at a time): closest hits only.
fn eights(bvh: &Bvh, rays: &[Ray]) -> usize {
    let mut n = 0;
    let chunks = rays.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        let pk: [Ray; 8] = std::array::from_fn(|i| c[i]);
        n += bvh.intersect8(&pk).iter().filter(|h| h.is_some()).count();
    }
    n + singles(bvh, rest, false)
}

/// Hits (or blocked rays) of `rays` in groups of sixteen through the hybrid packets.
fn sixteens(bvh: &Bvh, rays: &[Ray], shadow: bool) -> usize {
    let mut n = 0;
    for c in rays.chunks(PACKET_RAYS) {
        let pk: [Ray; PACKET_RAYS] = std::array::from_fn(|i| c[i.min(c.len() - 1)]);
        let live = u32::MAX >> (32 - c.len());
        n += match shadow {
            true => bvh.occluded16(&pk, live).count_ones() as usize,
            false => bvh.intersect16(&pk, live).iter().filter(|h| h.is_some()).count(),
        };
    }
    n
}

/// Times the rays of the kinds named in `kinds` (every kind when it is empty).
fn time_rays(scene: &Path, out: &Path, rounds: usize, kinds: &[String]) {
    let loaded = world::load(scene).unwrap_or_else(|e| fail(e));
    let w = World::new(&loaded, 1, 1, PathSettings { max_depth: 1, russian_roulette: 0.0 });
    let path = with_ext(out, ".rays");
    let all = record::read(&path).unwrap_or_else(|e| fail(format!("{}: {e}", path.display())));
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| c.lines().find(|l| l.starts_with("model name")).map(|l| l.to_string()))
        .unwrap_or_default();
    println!(
        "{} rays of {} ({}; kernels {}; one thread)",
        all.len(),
        scene.display(),
        cpu.trim(),
        w.bvh.isa().name()
    );
    for kind in RayKind::ALL {
        if !kinds.is_empty() && !kinds.iter().any(|k| k == kind.name()) {
            continue;
        }
        let traced: Vec<&Recorded> = all.iter().filter(|r| r.kind == kind).collect();
        if traced.is_empty() {
            continue;
        }
        let mut sorted = traced.clone();
        sorted.sort_by_key(|r| (r.depth, r.pixel, r.sample));
        for (order, recs) in [("as traced", &traced), ("pixel-major", &sorted)] {
            let rays: Vec<Ray> = recs.iter().map(|r| r.ray).collect();
            let n = rays.len();
            let shadow = kind.is_shadow();
            let (single, hits) = rate(rounds, n, || singles(&w.bvh, &rays, shadow));
            let mut line = format!(
                "{:<10} {:<11} {:>9} rays, {:>5.1}% hit: 1 ray {:>6.2}",
                kind.name(),
                order,
                n,
                100.0 * hits as f64 / n as f64,
                single
            );
            if !shadow {
                let (eight, h8) = rate(rounds, n, || eights(&w.bvh, &rays));
                assert_eq!(h8, hits, "packets of 8 found other hits");
                line += &format!(", 8 rays {eight:>6.2}");
            }
            let (sixteen, h16) = rate(rounds, n, || sixteens(&w.bvh, &rays, shadow));
            assert_eq!(h16, hits, "packets of 16 found other hits");
            line += &format!(", 16 rays {sixteen:>6.2}");
            println!("{line} M rays/s");
        }
    }
}
