//! Render-only level of detail, for measuring the speed–fidelity trade: LIBERO's visual meshes
//! carry far more triangles than a 256² camera resolves (a 7 cm soup can has 14 k), and on
//! Mesa's software rasterizer drawing them is nearly all of an image step. Each mesh is
//! simplified with meshoptimizer to a geometric error, and only the GPU upload of a new renderer
//! sees the simplified faces: they are swapped into the model while the GL context is made and
//! swapped back at once, so physics, inertia and ray casts keep LIBERO's meshes exactly.
//!
//! Off by default: LIBERO's scanned objects have a texture island every few faces, so a
//! simplification that keeps textures and shading intact removes almost nothing, and one that
//! does not (clustering by position) changes the images measurably (BENCHMARKS.md).

use mujoco_rs::mujoco_c::mjModel;

/// A mesh's faces after simplification, as indices into its own vertices, normals and texture
/// coordinates (MuJoCo's `mesh_face`, `mesh_facenormal`, `mesh_facetexcoord` layout).
struct Faces {
    vert: Vec<i32>,
    normal: Vec<i32>,
    texcoord: Vec<i32>,
}

pub struct RenderLod {
    /// Per mesh: the simplified faces, or `None` where simplifying saves too little.
    meshes: Vec<Option<Faces>>,
}

/// Reads `n` values of a MuJoCo array starting at `at`.
///
/// SAFETY: `p` is a model array with at least `at + n` elements.
unsafe fn read<T: Copy>(p: *const T, at: usize, n: usize) -> Vec<T> {
    unsafe { std::slice::from_raw_parts(p.add(at), n).to_vec() }
}

impl RenderLod {
    /// Simplifies every mesh of `model` to `error` metres (0 keeps them exact).
    pub fn build(model: &mjModel, error: f32) -> Self {
        let meshes =
            (0..model.nmesh as usize).map(|k| (error > 0.0).then(|| simplify(model, k, error)).flatten()).collect();
        RenderLod { meshes }
    }

    /// Faces drawn in total, and in LIBERO's meshes.
    pub fn face_counts(&self, model: &mjModel) -> (usize, usize) {
        let original: usize = (0..model.nmesh as usize).map(|k| unsafe { *model.mesh_facenum.add(k) } as usize).sum();
        let drawn = (0..model.nmesh as usize)
            .map(|k| {
                self.meshes[k].as_ref().map_or(unsafe { *model.mesh_facenum.add(k) } as usize, |f| f.vert.len() / 3)
            })
            .sum();
        (drawn, original)
    }

    /// Runs `upload` (making a renderer, which copies the meshes to the GL context) with the
    /// simplified faces in `model`, then restores LIBERO's faces.
    ///
    /// # Safety
    /// `model` is a model this `RenderLod` was built from (or a copy of it), not read or
    /// written by anything else meanwhile.
    pub unsafe fn with_simplified<R>(&self, model: *mut mjModel, upload: impl FnOnce() -> R) -> R {
        let m = unsafe { &mut *model };
        let mut saved = Vec::new();
        for (k, faces) in self.meshes.iter().enumerate() {
            let Some(f) = faces else { continue };
            unsafe {
                let (adr, num) = (3 * *m.mesh_faceadr.add(k) as usize, *m.mesh_facenum.add(k) as usize);
                let has_tex = *m.mesh_texcoordadr.add(k) >= 0;
                saved.push((
                    k,
                    num,
                    read(m.mesh_face, adr, 3 * num),
                    read(m.mesh_facenormal, adr, 3 * num),
                    has_tex.then(|| read(m.mesh_facetexcoord, adr, 3 * num)),
                ));
                std::ptr::copy_nonoverlapping(f.vert.as_ptr(), m.mesh_face.add(adr), f.vert.len());
                std::ptr::copy_nonoverlapping(f.normal.as_ptr(), m.mesh_facenormal.add(adr), f.normal.len());
                if has_tex {
                    std::ptr::copy_nonoverlapping(f.texcoord.as_ptr(), m.mesh_facetexcoord.add(adr), f.texcoord.len());
                }
                *m.mesh_facenum.add(k) = (f.vert.len() / 3) as i32;
            }
        }
        let out = upload();
        for (k, num, vert, normal, texcoord) in saved {
            unsafe {
                let adr = 3 * *m.mesh_faceadr.add(k) as usize;
                std::ptr::copy_nonoverlapping(vert.as_ptr(), m.mesh_face.add(adr), vert.len());
                std::ptr::copy_nonoverlapping(normal.as_ptr(), m.mesh_facenormal.add(adr), normal.len());
                if let Some(t) = texcoord {
                    std::ptr::copy_nonoverlapping(t.as_ptr(), m.mesh_facetexcoord.add(adr), t.len());
                }
                *m.mesh_facenum.add(k) = num as i32;
            }
        }
        out
    }
}

/// Mesh `k` simplified, if that removes at least a tenth of its faces.
fn simplify(m: &mjModel, k: usize, error: f32) -> Option<Faces> {
    // SAFETY: the addresses and counts are the model's own for mesh k.
    let (vert, normal, texcoord, positions) = unsafe {
        let (adr, num) = (3 * *m.mesh_faceadr.add(k) as usize, *m.mesh_facenum.add(k) as usize);
        let has_tex = *m.mesh_texcoordadr.add(k) >= 0;
        let (vadr, vnum) = (*m.mesh_vertadr.add(k) as usize, *m.mesh_vertnum.add(k) as usize);
        (
            read(m.mesh_face, adr, 3 * num),
            read(m.mesh_facenormal, adr, 3 * num),
            if has_tex { read(m.mesh_facetexcoord, adr, 3 * num) } else { vec![0; 3 * num] },
            read(m.mesh_vert, 3 * vadr, 3 * vnum),
        )
    };
    // One vertex per distinct (position, normal, texcoord) corner, as the GPU sees them, so
    // meshoptimizer keeps the seams between them.
    let mut corners: std::collections::HashMap<(i32, i32, i32), u32> = std::collections::HashMap::new();
    let mut unique: Vec<(i32, i32, i32)> = Vec::new();
    let mut points: Vec<f32> = Vec::new();
    let indices: Vec<u32> = (0..vert.len())
        .map(|i| {
            let key = (vert[i], normal[i], texcoord[i]);
            *corners.entry(key).or_insert_with(|| {
                unique.push(key);
                let p = 3 * key.0 as usize;
                points.extend_from_slice(&positions[p..p + 3]);
                (unique.len() - 1) as u32
            })
        })
        .collect();
    let bytes: Vec<u8> = points.iter().flat_map(|v| v.to_ne_bytes()).collect();
    let adapter = meshopt::VertexDataAdapter::new(&bytes, 12, 0).ok()?;
    let mut kept = meshopt::simplify(&indices, &adapter, 0, error, meshopt::SimplifyOptions::ErrorAbsolute, None);
    if kept.len() * 10 > indices.len() * 9 {
        // Seams everywhere (LIBERO's scanned objects have a UV island per few faces), so
        // collapse by position clusters instead; the sloppy simplifier's error is relative to
        // the mesh's extent.
        let extent = (0..3)
            .map(|a| {
                let v = points.iter().skip(a).step_by(3);
                v.clone().fold(f32::MIN, |m, x| m.max(*x)) - v.fold(f32::MAX, |m, x| m.min(*x))
            })
            .fold(0.0, f32::max);
        kept = meshopt::simplify_sloppy(&indices, &adapter, 0, error / extent.max(1e-6), None);
    }
    if kept.len() * 10 > indices.len() * 9 {
        return None;
    }
    let pick = |f: fn(&(i32, i32, i32)) -> i32| kept.iter().map(|&i| f(&unique[i as usize])).collect();
    Some(Faces { vert: pick(|c| c.0), normal: pick(|c| c.1), texcoord: pick(|c| c.2) })
}
