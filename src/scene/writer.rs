//! Writes a mesh as plain Rayfile commands (`#vertex` and `#shape_triangle` lines), for
//! tools that know only the format's 19 commands.

use crate::mesh::MeshData;
use std::fmt::Write;

/// The `#vertex` and `#shape_triangle` commands of `mesh`, its triangles of material
/// `material`, its vertices numbered from `first_vertex` (the vertices a scene already
/// declares before them). Triangles interpolate the file's normals when it has them.
///
/// Numbers are written as the decimal of their exact value, so that reading them back
/// gives the very same f32: a scene of these commands renders the bits of the same
/// mesh given by `#mesh`.
pub fn mesh_commands(mesh: &MeshData, material: u32, first_vertex: u64) -> String {
    let mut out = String::with_capacity(mesh.positions.len() * 80 + mesh.triangles.len() * 40);
    let exact = |x: f32| x as f64;
    for (v, p) in mesh.positions.iter().enumerate() {
        let n = mesh.normals.get(v).copied().unwrap_or_default();
        let uv = mesh.uvs.get(v).copied().unwrap_or_default();
        // Writing to a String cannot fail.
        let _ = writeln!(
            out,
            "#vertex {} {} {}  {} {} {}  {} {}",
            exact(p.x),
            exact(p.y),
            exact(p.z),
            exact(n.x),
            exact(n.y),
            exact(n.z),
            exact(uv.x),
            exact(uv.y)
        );
    }
    let interpolate = u8::from(!mesh.normals.is_empty());
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|v| first_vertex + v as u64);
        let _ = writeln!(out, "#shape_triangle {material} {a} {b} {c} {interpolate}");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Vec2, Vec3};

    #[test]
    fn numbers_read_back_exactly() {
        let mesh = MeshData {
            positions: vec![
                Vec3::new(0.1, -1e-7, 3.4e38),
                Vec3::new(1.0, 2.0, 3.0),
                Vec3::new(-0.3, 0.7, 1e-30),
            ],
            normals: vec![Vec3::new(0.1, 0.2, 0.3); 3],
            uvs: vec![Vec2::new(0.25, 1.0 / 3.0); 3],
            triangles: vec![[0, 1, 2]],
            notes: Vec::new(),
        };
        let text = mesh_commands(&mesh, 2, 5);
        let scene = format!(
            "#camera 0 0 5  0 0 -1  0 1 0  0.5\n#material 0.5 0.5 0.5 0 0 0 0 0 0 0 0.5 0.5 0.5 0 0 0 0 0 0 0 0 0 0 0 0 1 -1\n#material 0.5 0.5 0.5 0 0 0 0 0 0 0 0.5 0.5 0.5 0 0 0 0 0 0 0 0 0 0 0 0 1 -1\n#material 0.5 0.5 0.5 0 0 0 0 0 0 0 0.5 0.5 0.5 0 0 0 0 0 0 0 0 0 0 0 0 1 -1\n{}{text}",
            "#vertex 0 0 0 0 0 0 0 0\n".repeat(5)
        );
        let parsed = crate::scene::parse(&scene, std::path::Path::new(".")).expect("valid");
        for (v, p) in mesh.positions.iter().enumerate() {
            let read = parsed.vertices[5 + v];
            assert_eq!(read.position, *p);
            assert_eq!(read.normal, mesh.normals[v]);
            assert_eq!(Vec2::from(read.uv), mesh.uvs[v]);
        }
        assert!(text.ends_with("#shape_triangle 2 5 6 7 1\n"), "{text}");
    }
}
