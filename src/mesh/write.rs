//! Mesh files: binary STL (facet normals), OBJ and binary PLY (vertex
//! normals). Coordinates are written as 32-bit floats, as the formats'
//! readers expect.

use super::Mesh;
use std::io::{self, Write};
use std::path::Path;

/// A mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Binary STL.
    Stl,
    /// Wavefront OBJ, with vertex normals.
    Obj,
    /// Binary little-endian PLY, with vertex normals.
    Ply,
}

impl Format {
    /// The format a file name's extension names (any case), if any.
    pub fn of_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "stl" => Some(Format::Stl),
            "obj" => Some(Format::Obj),
            "ply" => Some(Format::Ply),
            _ => None,
        }
    }
}

/// Writes `mesh` to `out` in `format`.
pub fn write_mesh(mesh: &Mesh, format: Format, out: &mut dyn Write) -> io::Result<()> {
    match format {
        Format::Stl => write_stl(mesh, out),
        Format::Obj => write_obj(mesh, out),
        Format::Ply => write_ply(mesh, out),
    }
}

fn f32s(out: &mut dyn Write, v: [f64; 3]) -> io::Result<()> {
    for x in v {
        out.write_all(&(x as f32).to_le_bytes())?;
    }
    Ok(())
}

/// The unit normal of a triangle by its winding (zero if degenerate).
fn facet_normal(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let (u, v) = ([0, 1, 2].map(|k| b[k] - a[k]), [0, 1, 2].map(|k| c[k] - a[k]));
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 {
        n.map(|x| x / len)
    } else {
        [0.0; 3]
    }
}

fn write_stl(mesh: &Mesh, out: &mut dyn Write) -> io::Result<()> {
    let mut header = [b' '; 80];
    let title = b"binary STL written by imp mesh";
    header[..title.len()].copy_from_slice(title);
    out.write_all(&header)?;
    let count = u32::try_from(mesh.triangles.len())
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "too many triangles for STL"))?;
    out.write_all(&count.to_le_bytes())?;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
        f32s(out, facet_normal(a, b, c))?;
        for p in [a, b, c] {
            f32s(out, p)?;
        }
        out.write_all(&[0, 0])?;
    }
    Ok(())
}

fn write_obj(mesh: &Mesh, out: &mut dyn Write) -> io::Result<()> {
    writeln!(out, "# written by imp mesh")?;
    for p in &mesh.positions {
        writeln!(out, "v {} {} {}", p[0] as f32, p[1] as f32, p[2] as f32)?;
    }
    for n in &mesh.normals {
        writeln!(out, "vn {} {} {}", n[0] as f32, n[1] as f32, n[2] as f32)?;
    }
    // OBJ numbers vertices from 1.
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|v| v + 1);
        writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}")?;
    }
    Ok(())
}

fn write_ply(mesh: &Mesh, out: &mut dyn Write) -> io::Result<()> {
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment written by imp mesh\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    )?;
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        f32s(out, *p)?;
        f32s(out, *n)?;
    }
    for t in &mesh.triangles {
        out.write_all(&[3])?;
        for v in t {
            out.write_all(&v.to_le_bytes())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn triangle() -> Mesh {
        Mesh {
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            normals: vec![[0.0, 0.0, 1.0]; 3],
            triangles: vec![[0, 1, 2]],
        }
    }

    #[test]
    fn formats_by_extension() {
        assert_eq!(Format::of_path(Path::new("a/b.STL")), Some(Format::Stl));
        assert_eq!(Format::of_path(Path::new("b.obj")), Some(Format::Obj));
        assert_eq!(Format::of_path(Path::new("b.ply")), Some(Format::Ply));
        assert_eq!(Format::of_path(Path::new("b.png")), None);
        assert_eq!(Format::of_path(Path::new("b")), None);
    }

    #[test]
    fn files_have_their_formats_layout() {
        let m = triangle();
        let mut stl = Vec::new();
        write_mesh(&m, Format::Stl, &mut stl).unwrap();
        assert_eq!(stl.len(), 84 + 50);
        assert_eq!(u32::from_le_bytes(stl[80..84].try_into().unwrap()), 1);
        // The facet normal is +z, from the winding.
        assert_eq!(f32::from_le_bytes(stl[92..96].try_into().unwrap()), 1.0);
        let mut obj = Vec::new();
        write_mesh(&m, Format::Obj, &mut obj).unwrap();
        let obj = String::from_utf8(obj).unwrap();
        assert!(obj.contains("v 1 0 0\n") && obj.contains("vn 0 0 1\n") && obj.ends_with("f 1//1 2//2 3//3\n"));
        let mut ply = Vec::new();
        write_mesh(&m, Format::Ply, &mut ply).unwrap();
        let end = ply.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        assert_eq!(ply.len() - end, 3 * 24 + 13);
    }
}
