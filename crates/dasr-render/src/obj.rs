//! Wavefront OBJ/MTL loading through tobj: meshes (triangulated, single
//! index, with normals and texture coordinates when present), MTL materials
//! mapped onto the renderer's BSDFs, and `map_Kd` image textures decoded
//! through `image` (sRGB to linear).
//!
//! # MTL to material
//! - `Ke` > 0: emission (an area light).
//! - `illum` 4, 6 or 7, or `d` < 1, or `Tr` > 0: **dielectric** with
//!   `ior = Ni` (1.5 when absent or < 1), roughness from `Ns`, tint `Tf`
//!   (white when absent). `Tf` and `Ni` alone do not make a glass: exporters
//!   write `Tf 1 1 1` and `Ni 1.45` for opaque materials.
//! - otherwise, when `Ks` is present and above 0.01 and `illum` is not 0 or
//!   1: **conductor** with F0 = `Ks` if `Kd` is black (< 0.01) or absent,
//!   else **glossy** (diffuse `Kd` base under a coating of `ior = Ni`, 1.5
//!   when absent or < 1).
//! - otherwise **diffuse** with albedo `Kd` (0.8 grey when absent).
//! - `map_Kd` replaces `Kd` by the image texture (diffuse and glossy albedo,
//!   conductor F0).
//! - Roughness (GGX alpha) from the Phong exponent: `alpha = sqrt(2 / (Ns + 2))`,
//!   so `Ns` 0 is fully rough and `Ns` 1000 is alpha 0.045; absent `Ns` is 0.3.
//!
//! # Documented behaviour on bad input (never a panic)
//! - Unreadable OBJ: [`RenderError::Io`] naming it.
//! - Malformed OBJ or MTL (bad numbers, bad faces, out-of-range indices,
//!   truncated lines): [`RenderError::Obj`] naming the file, the line number
//!   and tobj's reason.
//! - An `mtllib` that does not exist: an **error** ([`RenderError::Obj`]
//!   naming the MTL path and the OBJ that referenced it); a missing material
//!   is more likely a broken export than an intent. Faces with no `usemtl`,
//!   or a `usemtl` name that no MTL defines, get a default grey (0.8) diffuse
//!   material.
//! - A `map_Kd` file that is missing or undecodable: [`RenderError::Texture`]
//!   naming the texture path, the material and the MTL that referenced it.
//! - NaN/Inf positions, normals or texture coordinates: [`RenderError::Obj`]
//!   naming the file, the object and the vertex.
//! - Zero-area triangles: dropped and counted in [`ObjScene::dropped_triangles`]
//!   (and logged through `tracing`); they could never be hit anyway.
//! - An OBJ that yields no triangles at all (not an OBJ file, only points and
//!   lines, or only zero-area faces): [`RenderError::Obj`] naming the file;
//!   an object that contributes nothing is more likely a wrong file than an
//!   intent.
//! - An MTL that defines no material (no `newmtl`, e.g. not an MTL file):
//!   [`RenderError::Obj`] naming the MTL and the OBJ that referenced it.
//! - Zero-length normals are replaced by smooth vertex normals; normals or
//!   texture coordinates that do not cover every vertex are dropped.
//! - MTL values are checked by the rules TOML scene values are
//!   ([`crate::value_rules`]): `Kd -5 1e38 0.5`, `Ke nan 1 1`, `Ns -1`, `d 2` or
//!   `Tf 1 2` are a [`RenderError::Obj`] naming the MTL, the material and the value,
//!   never clamped or ignored.

use std::cell::RefCell;
use std::collections::HashMap;
use std::io::{BufReader, Cursor};
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use crate::error::{RenderError, Result};
use crate::materials::{Albedo, Bsdf, Material, MaterialId};
use crate::mesh::TriangleMesh;
use crate::scene::Scene;
use crate::textures::{ImageTexture, Texture, TextureId};
use crate::value_rules as rules;

/// The contents of one OBJ file and its MTL libraries, with material and
/// texture indices local to this struct; [`ObjScene::append_to`] moves them
/// into a [`Scene`].
#[derive(Clone, Debug, Default)]
pub struct ObjScene {
    /// One mesh per OBJ object/group; material ids index [`ObjScene::materials`].
    pub meshes: Vec<TriangleMesh>,
    /// Materials from the MTL files, plus a default grey one if any face needed it.
    pub materials: Vec<Material>,
    /// Decoded `map_Kd` textures; [`Albedo::Texture`] ids index this.
    pub textures: Vec<Texture>,
    /// Zero-area triangles that were dropped.
    pub dropped_triangles: usize,
}

impl ObjScene {
    /// Moves the meshes, materials and textures into `scene`, renumbering
    /// material and texture ids, and returns the new meshes' indices in
    /// [`Scene::meshes`] (not yet instanced).
    pub fn append_to(self, scene: &mut Scene) -> Vec<usize> {
        let tex_offset = scene.textures.len();
        let mat_offset = scene.materials.len() as MaterialId;
        scene.textures.extend(self.textures);
        for mut m in self.materials {
            let shift = |a: &mut Albedo| {
                if let Albedo::Texture(t) = a {
                    *t += tex_offset;
                }
            };
            match &mut m.bsdf {
                Bsdf::Diffuse { albedo } | Bsdf::Conductor { albedo, .. } | Bsdf::Glossy { albedo, .. } => {
                    shift(albedo)
                }
                Bsdf::Dielectric { .. } => {}
            }
            scene.materials.push(m);
        }
        self.meshes
            .into_iter()
            .map(|mut mesh| {
                mesh.material_ids.iter_mut().for_each(|id| *id += mat_offset);
                scene.add_mesh(mesh)
            })
            .collect()
    }

    /// Total triangle count.
    pub fn triangle_count(&self) -> usize {
        self.meshes.iter().map(|m| m.indices.len()).sum()
    }
}

/// Options tobj parses with: triangulated, one index per vertex.
fn tobj_options() -> tobj::LoadOptions {
    tobj::LoadOptions { triangulate: true, single_index: true, ignore_points: true, ignore_lines: true }
}

/// Runs a tobj parse, turning a panic inside the parser (which no input
/// should cause, but a third-party parser is not ours to prove) into an error.
fn guarded<T>(f: impl FnOnce() -> T) -> std::result::Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|p| {
        let what = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned());
        format!("the OBJ parser failed: {}", what.unwrap_or_else(|| "panic".into()))
    })
}

/// The 1-based line at which a parse first fails, found by bisecting over
/// prefixes of the text (parsing is sequential, so failure is monotone in
/// the prefix length). `fails(prefix)` parses a prefix.
fn first_bad_line(text: &str, fails: impl Fn(&str) -> bool) -> Option<(usize, String)> {
    if text.len() > 16 << 20 {
        return None;
    }
    let ends: Vec<usize> = text.match_indices('\n').map(|(i, _)| i + 1).chain(std::iter::once(text.len())).collect();
    let (mut lo, mut hi) = (0usize, ends.len() - 1);
    if !fails(&text[..ends[hi]]) {
        return None;
    }
    while lo < hi {
        let mid = (lo + hi) / 2;
        if fails(&text[..ends[mid]]) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    let line = text.lines().nth(lo).unwrap_or("").trim();
    let shown: String = line.chars().take(80).collect();
    Some((lo + 1, shown))
}

fn obj_error(path: &Path, message: String) -> RenderError {
    RenderError::Obj { path: path.to_path_buf(), message }
}

/// Reads a file as UTF-8 text, naming the file on failure.
fn read_text(path: &Path, what: &str) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| RenderError::io(path, e))?;
    String::from_utf8(bytes)
        .map_err(|e| obj_error(path, format!("{what} is not UTF-8 text (byte {})", e.utf8_error().valid_up_to())))
}

/// One MTL library that the OBJ referenced, and how it went.
struct MtlRecord {
    path: PathBuf,
    outcome: std::result::Result<usize, RenderError>,
}

/// Loads an OBJ file with its MTL libraries and `map_Kd` textures. See the
/// module documentation for the material mapping and the behaviour on bad
/// input.
pub fn load_obj(path: &Path) -> Result<ObjScene> {
    let text = read_text(path, "OBJ file")?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let records: RefCell<Vec<MtlRecord>> = RefCell::new(Vec::new());
    let loader = |mtl: &Path| -> tobj::MTLLoadResult {
        let mtl_path = resolve(&dir, &mtl.to_string_lossy());
        let (ret, outcome) = match load_mtl_text(&mtl_path, path) {
            Ok(Ok((mats, map))) => {
                let n = mats.len();
                (Ok((mats, map)), Ok(n))
            }
            Ok(Err(e)) => (Err(e), Ok(0)),
            Err(e) => (Err(tobj::LoadError::GenericFailure), Err(e)),
        };
        records.borrow_mut().push(MtlRecord { path: mtl_path, outcome });
        ret
    };
    let parsed =
        guarded(|| tobj::load_obj_buf(&mut BufReader::new(Cursor::new(text.as_bytes())), &tobj_options(), loader))
            .map_err(|m| obj_error(path, m))?;
    // A broken MTL is reported before the OBJ's own problems: it is named.
    let mut records = records.into_inner();
    if let Some(pos) = records.iter().position(|r| r.outcome.is_err()) {
        records.swap_remove(pos).outcome?;
    }
    let (models, materials) = match parsed {
        Ok(v) => v,
        Err(e) => {
            let quiet = |p: &str| {
                let r = guarded(|| {
                    tobj::load_obj_buf(&mut BufReader::new(Cursor::new(p.as_bytes())), &tobj_options(), |_| {
                        Ok((Vec::new(), Default::default()))
                    })
                });
                !matches!(r, Ok(Ok(_)))
            };
            let at = first_bad_line(&text, quiet).map(|(n, l)| format!("line {n} (`{l}`): ")).unwrap_or_default();
            return Err(obj_error(path, format!("{at}{e}")));
        }
    };
    let tobj_materials = materials.map_err(|e| obj_error(path, format!("material library: {e}")))?;

    // Which MTL each material came from, for texture error messages.
    let mut mtl_of = Vec::new();
    for r in &records {
        if let Ok(n) = r.outcome {
            mtl_of.extend(std::iter::repeat_n(r.path.clone(), n));
        }
    }
    // Textures are resolved relative to the MTL file that names them.
    let mut out = ObjScene::default();
    let mut texture_cache: HashMap<PathBuf, TextureId> = HashMap::new();
    for (i, m) in tobj_materials.iter().enumerate() {
        let mtl_path = mtl_of.get(i).cloned().unwrap_or_else(|| path.to_path_buf());
        let mtl_dir = mtl_path.parent().map(Path::to_path_buf).unwrap_or_default();
        let texture = match &m.diffuse_texture {
            Some(name) if !name.trim().is_empty() => {
                let tex_path = texture_path(&mtl_dir, name);
                let id = match texture_cache.get(&tex_path) {
                    Some(&id) => id,
                    None => {
                        let tex = load_texture(&tex_path).map_err(|message| RenderError::Texture {
                            path: tex_path.clone(),
                            message: format!("map_Kd of material '{}' in {}: {message}", m.name, mtl_path.display()),
                        })?;
                        out.textures.push(Texture::Image(tex));
                        let id = out.textures.len() - 1;
                        texture_cache.insert(tex_path, id);
                        id
                    }
                };
                Some(id)
            }
            _ => None,
        };
        let material = convert_material(m, texture).map_err(|message| {
            obj_error(path, format!("material '{}' in {}: {message}", m.name, mtl_path.display()))
        })?;
        out.materials.push(material);
    }

    let mut default_material = None;
    for (k, model) in models.iter().enumerate() {
        let name = if model.name.is_empty() { format!("object {k}") } else { model.name.clone() };
        let mid = match model.mesh.material_id {
            Some(id) if id < out.materials.len() => id as MaterialId,
            _ => *default_material.get_or_insert_with(|| {
                out.materials.push(Material {
                    name: "default".into(),
                    bsdf: Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::splat(0.8)) },
                    emission: Vec3::ZERO,
                });
                (out.materials.len() - 1) as MaterialId
            }),
        };
        let mut mesh =
            convert_mesh(&model.mesh, &name, mid).map_err(|m| obj_error(path, format!("object '{name}': {m}")))?;
        let dropped = mesh.remove_degenerate_triangles();
        if dropped > 0 {
            tracing::warn!("{}: object '{name}': dropped {dropped} zero-area triangles", path.display());
        }
        out.dropped_triangles += dropped;
        mesh.validate(out.materials.len()).map_err(|e| obj_error(path, e.to_string()))?;
        if !mesh.indices.is_empty() {
            out.meshes.push(mesh);
        }
    }
    if out.meshes.is_empty() {
        let why = if out.dropped_triangles > 0 {
            format!("all {} of its faces have zero area", out.dropped_triangles)
        } else {
            format!("{} objects and no faces (is it an OBJ file?)", models.len())
        };
        return Err(obj_error(path, format!("yields no triangles: {why}")));
    }
    Ok(out)
}

/// Loads and parses one MTL file, with errors naming it (and the OBJ that
/// referenced it) and the line at fault.
/// (The inner result is always `Ok`; it carries tobj's own map type.)
fn load_mtl_text(mtl_path: &Path, obj_path: &Path) -> std::result::Result<tobj::MTLLoadResult, RenderError> {
    let text = match std::fs::read(mtl_path) {
        Ok(b) => String::from_utf8(b).map_err(|_| {
            obj_error(mtl_path, format!("MTL file (referenced by {}) is not UTF-8 text", obj_path.display()))
        })?,
        Err(e) => {
            return Err(obj_error(
                mtl_path,
                format!("MTL file referenced by {} could not be read: {e}", obj_path.display()),
            ))
        }
    };
    let parse = |t: &str| guarded(|| tobj::load_mtl_buf(&mut BufReader::new(Cursor::new(t.as_bytes()))));
    match parse(&text) {
        Ok(Ok((materials, _))) if materials.is_empty() => Err(obj_error(
            mtl_path,
            format!("defines no material (no `newmtl`; is it an MTL file?) (MTL referenced by {})", obj_path.display()),
        )),
        Ok(Ok(r)) => Ok(Ok(r)),
        other => {
            let why = match other {
                Ok(Err(e)) => e.to_string(),
                Err(m) => m,
                Ok(Ok(_)) => unreachable!(),
            };
            let at = first_bad_line(&text, |p| !matches!(parse(p), Ok(Ok(_))))
                .map(|(n, l)| format!("line {n} (`{l}`): "))
                .unwrap_or_default();
            Err(obj_error(mtl_path, format!("{at}{why} (MTL referenced by {})", obj_path.display())))
        }
    }
}

/// Joins a relative path from an OBJ/MTL onto its directory (backslashes,
/// as Windows exporters write them, become separators).
fn resolve(dir: &Path, name: &str) -> PathBuf {
    let name = name.trim().replace('\\', "/");
    let p = Path::new(&name);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        dir.join(p)
    }
}

/// The file of a `map_Kd` statement: the whole argument if that file exists,
/// else its last word (skipping options such as `-s 1 1 1`).
fn texture_path(dir: &Path, arg: &str) -> PathBuf {
    let whole = resolve(dir, arg);
    if whole.is_file() {
        return whole;
    }
    resolve(dir, arg.split_whitespace().last().unwrap_or(arg))
}

/// Decodes an image file as sRGB and converts it to linear RGB.
pub fn load_texture(path: &Path) -> std::result::Result<ImageTexture, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let img = guarded(|| image::load_from_memory(&bytes))?.map_err(|e| e.to_string())?;
    let rgb = img.to_rgb8();
    ImageTexture::from_srgb8(rgb.width(), rgb.height(), rgb.as_raw()).map_err(|e| e.to_string())
}

/// GGX alpha from a Phong exponent (validated by [`rules::exponent`]); 0.3 when absent.
fn alpha_from_ns(ns: Option<f32>) -> f32 {
    match ns {
        Some(n) => (2.0 / (n + 2.0)).sqrt().clamp(0.0, 1.0),
        None => 0.3,
    }
}

/// A colour statement's value, checked by `rule`.
fn colour(
    c: Option<[f32; 3]>,
    key: &str,
    rule: fn(&str, Vec3) -> rules::Rule,
) -> std::result::Result<Option<Vec3>, String> {
    match c.map(Vec3::from) {
        Some(v) => rule(key, v).map(|()| Some(v)),
        None => Ok(None),
    }
}

/// An extra statement (`Tf`) as a colour: one value (grey) or three.
fn param3(m: &tobj::Material, key: &str) -> std::result::Result<Option<Vec3>, String> {
    let Some(text) = m.unknown_param.get(key) else { return Ok(None) };
    let v: Vec<f32> = text
        .split_whitespace()
        .map(|w| w.parse::<f32>().map_err(|_| format!("{key} `{text}` is not one or three numbers")))
        .collect::<std::result::Result<_, _>>()?;
    match v.as_slice() {
        [x] => Ok(Some(Vec3::splat(*x))),
        [x, y, z] => Ok(Some(Vec3::new(*x, *y, *z))),
        _ => Err(format!("{key} `{text}` is not one or three numbers")),
    }
}

/// Maps one MTL material onto a [`Material`] (see the module docs). Every value is checked
/// by the rules a TOML scene's are ([`crate::value_rules`]): `Kd`, `Ks` and `Tf` are
/// reflectances, `Ke` a radiance, `Ns` a non-negative exponent, `d` and `Tr` fractions,
/// `Ni` an index of refraction (from 0 to below 1, which exporters write for "unspecified",
/// it means the default 1.5). The error names the statement and the value.
fn convert_material(m: &tobj::Material, texture: Option<TextureId>) -> std::result::Result<Material, String> {
    let kd = colour(m.diffuse, "Kd", rules::reflectance)?;
    let ks = colour(m.specular, "Ks", rules::reflectance)?.unwrap_or(Vec3::ZERO);
    let emission = colour(m.emissive, "Ke", rules::radiance)?.unwrap_or(Vec3::ZERO);
    if let Some(n) = m.shininess {
        rules::exponent("Ns", n)?;
    }
    let alpha = alpha_from_ns(m.shininess);
    let ior = match m.optical_density {
        Some(n) if (0.0..1.0).contains(&n) => 1.5,
        Some(n) => {
            rules::ior("Ni", n)?;
            n
        }
        None => 1.5,
    };
    if let Some(d) = m.dissolve {
        rules::fraction("d", d)?;
    }
    let tr = match m.unknown_param.get("Tr") {
        Some(t) => {
            let v = t.trim().parse::<f32>().map_err(|_| format!("Tr `{t}` is not a number"))?;
            rules::fraction("Tr", v)?;
            Some(v)
        }
        None => None,
    };
    let tf = param3(m, "Tf")?;
    if let Some(t) = tf {
        rules::reflectance("Tf", t)?;
    }
    let illum = m.illumination_model;
    let transparent =
        matches!(illum, Some(4 | 6 | 7)) || m.dissolve.is_some_and(|d| d < 1.0) || tr.is_some_and(|t| t > 0.0);
    let albedo_of = |c: Vec3| match texture {
        Some(t) => Albedo::Texture(t),
        None => Albedo::Constant(c),
    };
    let bsdf = if transparent {
        let roughness = if m.shininess.is_some() { alpha } else { 0.0 };
        Bsdf::Dielectric { ior, roughness, tint: tf.unwrap_or(Vec3::ONE) }
    } else if ks.max_element() > 0.01 && !matches!(illum, Some(0 | 1)) {
        if texture.is_none() && kd.is_none_or(|d| d.max_element() < 0.01) {
            Bsdf::Conductor { albedo: albedo_of(ks), roughness: alpha }
        } else {
            Bsdf::Glossy { albedo: albedo_of(kd.unwrap_or(Vec3::splat(0.8))), roughness: alpha, ior }
        }
    } else {
        Bsdf::Diffuse { albedo: albedo_of(kd.unwrap_or(Vec3::splat(0.8))) }
    };
    Ok(Material { name: m.name.clone(), bsdf, emission })
}

fn convert_mesh(m: &tobj::Mesh, name: &str, material: MaterialId) -> std::result::Result<TriangleMesh, String> {
    if m.positions.len() % 3 != 0 || m.indices.len() % 3 != 0 {
        return Err("positions or indices are not a multiple of three".into());
    }
    let positions: Vec<Vec3> = m.positions.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
    let n = positions.len();
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(format!("vertex {} has a non-finite position {}", i + 1, positions[i]));
    }
    let mut normals: Vec<Vec3> = m.normals.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
    if let Some(i) = normals.iter().position(|p| !p.is_finite()) {
        return Err(format!("vertex {} has a non-finite normal {}", i + 1, normals[i]));
    }
    if normals.len() != n {
        normals.clear();
    }
    let mut uvs: Vec<Vec2> = m.texcoords.chunks_exact(2).map(|c| Vec2::new(c[0], c[1])).collect();
    if let Some(i) = uvs.iter().position(|p| !p.is_finite()) {
        return Err(format!("vertex {} has non-finite texture coordinates {}", i + 1, uvs[i]));
    }
    if uvs.len() != n {
        uvs.clear();
    }
    let indices: Vec<[u32; 3]> = m.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    if let Some(&bad) = m.indices.iter().find(|&&i| i as usize >= n) {
        return Err(format!("a face refers to vertex {} but there are only {n}", bad as u64 + 1));
    }
    let mut mesh = TriangleMesh {
        name: name.to_string(),
        positions,
        normals,
        uvs,
        material_ids: vec![material; indices.len()],
        indices,
    };
    if mesh.normals.iter().any(|v| v.length_squared() <= 1e-20) {
        let smooth = mesh.vertex_normals();
        for (v, s) in mesh.normals.iter_mut().zip(smooth) {
            if v.length_squared() <= 1e-20 {
                *v = s;
            }
        }
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bisection_finds_the_first_bad_line() {
        let text = "ok\nok\nbad\nok\n";
        let r = first_bad_line(text, |p| p.contains("bad"));
        assert_eq!(r, Some((3, "bad".to_string())));
        assert_eq!(first_bad_line("ok\n", |p| p.contains("bad")), None);
    }

    #[test]
    fn phong_exponent_maps_to_alpha() {
        assert!((alpha_from_ns(Some(0.0)) - 1.0).abs() < 1e-6);
        assert!((alpha_from_ns(Some(1000.0)) - 0.0447).abs() < 1e-3);
        assert_eq!(alpha_from_ns(None), 0.3);
        // a NaN or negative `Ns` never reaches it: the material is refused
        let m = tobj::Material { name: "m".into(), shininess: Some(f32::NAN), ..Default::default() };
        assert!(convert_material(&m, None).unwrap_err().contains("Ns"));
    }
}
