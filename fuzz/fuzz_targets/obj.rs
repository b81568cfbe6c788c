//! Feeds arbitrary bytes to the OBJ reader: no input may make it panic, every mesh it
//! returns must be consistent (indices in range, attributes absent or one per vertex,
//! coordinates finite), and every error must say where it is.

#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match rayfile::mesh::read_obj(data) {
        Ok(mesh) => check(&mesh),
        Err(e) => {
            assert!(e.line >= 1 && e.column >= 1, "an error with no place: {e}");
            let lines = data.iter().filter(|&&b| b == b'\n').count() + 1;
            assert!(e.line <= lines, "line {} of {lines}: {e}", e.line);
            let _ = e.to_string();
        }
    }
});

fn check(m: &rayfile::mesh::MeshData) {
    let n = m.positions.len();
    assert!(m.normals.is_empty() || m.normals.len() == n);
    assert!(m.uvs.is_empty() || m.uvs.len() == n);
    assert!(m.triangles.iter().flatten().all(|&i| (i as usize) < n));
    assert!(m.positions.iter().all(|p| p.is_finite()));
    assert!(m.normals.iter().all(|p| p.is_finite()));
    assert!(m.uvs.iter().all(|p| p.is_finite()));
}
