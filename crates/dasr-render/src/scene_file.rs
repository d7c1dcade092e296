//! The TOML scene file: a human-written description of a scene that
//! references OBJ/MTL files and built-in shapes and sets the camera,
//! environment, materials, lights (emissive materials), motion, depth of
//! field and render defaults. `scenes/README.md` documents the same format
//! with examples; `scenes/*.toml` are working examples.
//!
//! Every table rejects unknown keys. A scene without any light (no emissive
//! material on an object and no `[environment]` of non-zero radiance) is an
//! error: it could only render black. Errors are [`RenderError::SceneFile`]
//! naming the file, the line and column, and what was wrong; a referenced
//! OBJ or texture that fails to load gives that loader's error (naming that
//! file). Relative paths are resolved against the scene file's directory.
//! Vectors are arrays of three numbers; colours are linear RGB.
//!
//! ```
//! use std::path::Path;
//! use dasr_render::scene_file::parse_scene_str;
//!
//! let text = r#"
//! [camera]
//! position = [0, 1, 4]
//! target = [0, 1, 0]
//!
//! [materials.lamp]
//! type = "diffuse"
//! albedo = [0, 0, 0]
//! emission = [4, 4, 4]
//!
//! [[objects]]
//! shape = { type = "sphere", radius = 0.5 }
//! material = "lamp"
//! translate = [0, 1, 0]
//! "#;
//! let loaded = parse_scene_str(text, Path::new("."), Path::new("inline.toml"))?;
//! assert_eq!(loaded.scene.instances.len(), 1);
//! assert_eq!(loaded.render.spp, 64); // the [render] defaults
//! # Ok::<(), dasr_render::RenderError>(())
//! ```
//!
//! # Keys
//! ```toml
//! [render]                    # optional; defaults for the render command
//! width = 256                 # image width in pixels (default 256)
//! height = 256                # image height in pixels (default 256)
//! spp = 64                    # samples per pixel (default 64)
//! max_depth = 5               # maximum path length in bounces (default 5)
//!
//! [camera]                    # required
//! position = [0, 1, 4]        # eye (lens centre)
//! target = [0, 1, 0]          # point looked at
//! up = [0, 1, 0]              # up direction (default +Y)
//! fov = 40                    # vertical field of view in degrees (default 40)
//! aperture = 0.0              # thin-lens aperture radius (default 0 = pinhole)
//! focus_distance = 4.0        # distance of the plane in focus (default |target - position|)
//! shutter = [0.0, 1.0]        # shutter interval in motion time (default [0, 0] = instant)
//!
//! [environment]               # optional; rays that escape see black without it (then an emitter is required)
//! type = "constant"           # "constant" with `radiance = [r, g, b]`, or
//! radiance = [0.1, 0.1, 0.1]  # "sky" with `zenith`, `horizon`, `ground` colours
//!
//! [materials.NAME]            # any number; NAME is referenced by objects
//! type = "diffuse"            # "diffuse" | "conductor" | "dielectric" | "glossy"
//! albedo = [0.8, 0.8, 0.8]    # diffuse/conductor/glossy: constant albedo (conductor: F0), or one of
//! # albedo_texture = "wood.png"                              # image, relative to this file, sRGB
//! # albedo_checker = { a = [..], b = [..], scale = 8 }       # checkerboard, `scale` squares per uv unit
//! # albedo_noise = { a = [..], b = [..], scale = 4, octaves = 4, seed = 0 }    # fBm value noise
//! # albedo_marble = { a = [..], b = [..], scale = 4, turbulence = 2, seed = 0 } # marble veins
//! roughness = 0.1             # conductor/dielectric/glossy: GGX alpha in [0, 1] (default 0 conductor/dielectric, 0.1 glossy)
//! ior = 1.5                   # dielectric/glossy: index of refraction (default 1.5)
//! tint = [1, 1, 1]            # dielectric: transmission tint (default white)
//! emission = [0, 0, 0]        # any type: emitted radiance, front side only (makes an area light)
//!
//! [[objects]]                 # any number
//! obj = "room.obj"            # either an OBJ file (with its MTL materials) ...
//! shape = { type = "sphere", radius = 0.5 }   # ... or a built-in shape (below)
//! material = "NAME"           # required for shapes; for OBJ files it overrides every MTL material
//! translate = [0, 0, 0]       # transform: scale, then rotate, then translate
//! rotate = [0, 45, 0]         # degrees about X, then Y, then Z
//! scale = 1.0                 # a number or [x, y, z]
//! motion = [0.2, 0, 0]        # world-space displacement over motion time 0..1 (motion blur)
//! ```
//!
//! # Shapes (`shape = { type = ..., ... }`), all centred on the object origin
//! - `quad`: `size = [w, h]` (default [1, 1]) in the XY plane, facing +Z.
//! - `box`: `size = [x, y, z]` (default [1, 1, 1]).
//! - `sphere`: `radius` (0.5), `segments` (48), `rings` (24).
//! - `cylinder`: `radius` (0.5), `height` (1), `segments` (48), `capped` (true); base at the origin, along +Y.
//! - `cone`: `radius` (0.5), `height` (1), `segments` (48); base at the origin, apex on +Y.
//! - `torus`: `major_radius` (0.5), `minor_radius` (0.15), `segments` (48), `tube_segments` (24); around +Y.
//! - `rod`: `from`, `to` (points), `radius` (0.01), `segments` (8): a thin wire.
//! - `stairs`: `steps` (8), `width` (1), `step_depth` (0.3), `step_height` (0.2); rising along +Y, running along +Z from the origin.
//! - `plant`: `height` (1), `leaves` (8), `seed` (0), `leaf_material` (default: `material`); stem base at the origin.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use glam::{Affine3A, EulerRot, Quat, Vec3};
use serde::Deserialize;
use toml::Spanned;

use crate::camera::Camera;
use crate::environment::Environment;
use crate::error::{RenderError, Result};
use crate::materials::{Albedo, Bsdf, Material, MaterialId};
use crate::mesh::TriangleMesh;
use crate::obj::{load_obj, load_texture};
use crate::scene::{Instance, Motion, Scene};
use crate::shapes;
use crate::textures::Texture;

// ---------------------------------------------------------------------------
// Public API
// ---------------------------------------------------------------------------

/// The `[render]` table: defaults for rendering the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderDefaults {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Maximum path length in bounces.
    pub max_depth: u32,
}

impl Default for RenderDefaults {
    fn default() -> Self {
        RenderDefaults { width: 256, height: 256, spp: 64, max_depth: 5 }
    }
}

/// A loaded scene file: the scene and its render defaults.
#[derive(Clone, Debug)]
pub struct SceneDescription {
    /// The scene, validated.
    pub scene: Scene,
    /// The `[render]` table (or its defaults).
    pub render: RenderDefaults,
}

/// Loads a TOML scene file (see the module docs for the format).
pub fn load_scene_file(path: &Path) -> Result<Scene> {
    load_scene_description(path).map(|d| d.scene)
}

/// Loads a TOML scene file with its render defaults.
pub fn load_scene_description(path: &Path) -> Result<SceneDescription> {
    let bytes = std::fs::read(path).map_err(|e| RenderError::io(path, e))?;
    let text = String::from_utf8(bytes).map_err(|e| RenderError::SceneFile {
        path: path.to_path_buf(),
        message: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    parse_scene_str(&text, &dir, path)
}

/// Parses scene-file text; relative paths resolve against `base_dir` and
/// errors name `path`.
pub fn parse_scene_str(text: &str, base_dir: &Path, path: &Path) -> Result<SceneDescription> {
    let doc: Doc = toml::from_str(text).map_err(|e| RenderError::SceneFile {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })?;
    Builder { text, dir: base_dir, path, scene: Scene::default(), names: HashMap::new(), obj_cache: HashMap::new() }
        .build(doc)
}

// ---------------------------------------------------------------------------
// The document, as serde sees it
// ---------------------------------------------------------------------------

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Doc {
    render: Option<RenderTable>,
    camera: CameraTable,
    environment: Option<EnvTable>,
    #[serde(default)]
    materials: BTreeMap<String, Spanned<MaterialTable>>,
    #[serde(default)]
    objects: Vec<Spanned<ObjectTable>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RenderTable {
    width: Option<u32>,
    height: Option<u32>,
    spp: Option<u32>,
    max_depth: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraTable {
    position: [f32; 3],
    target: [f32; 3],
    up: Option<[f32; 3]>,
    fov: Option<f32>,
    aperture: Option<f32>,
    focus_distance: Option<f32>,
    shutter: Option<[f32; 2]>,
}

#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
enum EnvTable {
    Constant { radiance: [f32; 3] },
    Sky { zenith: [f32; 3], horizon: [f32; 3], ground: [f32; 3] },
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct Checker {
    a: [f32; 3],
    b: [f32; 3],
    scale: f32,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct Noise {
    a: [f32; 3],
    b: [f32; 3],
    scale: f32,
    #[serde(default = "default_octaves")]
    octaves: u32,
    #[serde(default)]
    seed: u32,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct Marble {
    a: [f32; 3],
    b: [f32; 3],
    scale: f32,
    #[serde(default = "default_turbulence")]
    turbulence: f32,
    #[serde(default)]
    seed: u32,
}

fn default_octaves() -> u32 {
    4
}
fn default_turbulence() -> f32 {
    2.0
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct MaterialTable {
    #[serde(rename = "type")]
    kind: MaterialKind,
    albedo: Option<[f32; 3]>,
    albedo_texture: Option<String>,
    albedo_checker: Option<Checker>,
    albedo_noise: Option<Noise>,
    albedo_marble: Option<Marble>,
    roughness: Option<f32>,
    ior: Option<f32>,
    tint: Option<[f32; 3]>,
    emission: Option<[f32; 3]>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Debug)]
#[serde(rename_all = "lowercase")]
enum MaterialKind {
    Diffuse,
    Conductor,
    Dielectric,
    Glossy,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum ScaleValue {
    Uniform(f32),
    PerAxis([f32; 3]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectTable {
    obj: Option<Spanned<String>>,
    shape: Option<ShapeTable>,
    material: Option<Spanned<String>>,
    translate: Option<[f32; 3]>,
    rotate: Option<[f32; 3]>,
    scale: Option<ScaleValue>,
    motion: Option<[f32; 3]>,
}

#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum ShapeTable {
    Quad { size: Option<[f32; 2]> },
    Box { size: Option<[f32; 3]> },
    Sphere { radius: Option<f32>, segments: Option<u32>, rings: Option<u32> },
    Cylinder { radius: Option<f32>, height: Option<f32>, segments: Option<u32>, capped: Option<bool> },
    Cone { radius: Option<f32>, height: Option<f32>, segments: Option<u32> },
    Torus { major_radius: Option<f32>, minor_radius: Option<f32>, segments: Option<u32>, tube_segments: Option<u32> },
    Rod { from: [f32; 3], to: [f32; 3], radius: Option<f32>, segments: Option<u32> },
    Stairs { steps: Option<u32>, width: Option<f32>, step_depth: Option<f32>, step_height: Option<f32> },
    Plant { height: Option<f32>, leaves: Option<u32>, seed: Option<u64>, leaf_material: Option<String> },
}

// ---------------------------------------------------------------------------
// Building the scene
// ---------------------------------------------------------------------------

/// Upper bound on tessellation parameters, so a typo cannot ask for a
/// billion triangles.
const MAX_SEGMENTS: u32 = 1024;
const MAX_STEPS: u32 = 1000;
const MAX_LEAVES: u32 = 1000;

struct Builder<'a> {
    text: &'a str,
    dir: &'a Path,
    path: &'a Path,
    scene: Scene,
    names: HashMap<String, MaterialId>,
    obj_cache: HashMap<PathBuf, Vec<usize>>,
}

impl Builder<'_> {
    /// An error at byte offset `at` of the file.
    fn err_at(&self, at: usize, message: impl std::fmt::Display) -> RenderError {
        let before = &self.text[..at.min(self.text.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        RenderError::SceneFile {
            path: self.path.to_path_buf(),
            message: format!("line {line}, column {column}: {message}"),
        }
    }

    fn err(&self, message: impl std::fmt::Display) -> RenderError {
        RenderError::SceneFile { path: self.path.to_path_buf(), message: message.to_string() }
    }

    fn build(mut self, doc: Doc) -> Result<SceneDescription> {
        let mut render = RenderDefaults::default();
        if let Some(r) = doc.render {
            render = RenderDefaults {
                width: r.width.unwrap_or(render.width),
                height: r.height.unwrap_or(render.height),
                spp: r.spp.unwrap_or(render.spp),
                max_depth: r.max_depth.unwrap_or(render.max_depth),
            };
            if render.width == 0 || render.height == 0 {
                return Err(self.err("[render] width and height must be at least 1"));
            }
        }
        self.scene.camera = self.camera(&doc.camera)?;
        self.scene.environment = doc.environment.map(|e| match e {
            EnvTable::Constant { radiance } => Environment::Constant(radiance.into()),
            EnvTable::Sky { zenith, horizon, ground } => {
                Environment::Sky { zenith: zenith.into(), horizon: horizon.into(), ground: ground.into() }
            }
        });
        for (name, table) in &doc.materials {
            let at = table.span().start;
            let m = self.material(name, table.get_ref()).map_err(|e| match e {
                RenderError::SceneFile { message, .. } => self.err_at(at, format!("material '{name}': {message}")),
                other => other,
            })?;
            let id = self.scene.add_material(m);
            self.names.insert(name.clone(), id);
        }
        for obj in &doc.objects {
            let at = obj.span().start;
            self.object(obj.get_ref()).map_err(|e| match e {
                RenderError::SceneFile { message, .. } if !message.starts_with("line ") => {
                    self.err_at(at, format!("object: {message}"))
                }
                other => other,
            })?;
        }
        let summary = self.scene.validate().map_err(|e| self.err(e))?;
        if !summary.has_light() {
            return Err(self.err(
                "no light: no object has an emissive material and there is no [environment] of non-zero radiance, \
                 so the scene would render black",
            ));
        }
        Ok(SceneDescription { scene: self.scene, render })
    }

    fn camera(&self, c: &CameraTable) -> Result<Camera> {
        let position = Vec3::from(c.position);
        let target = Vec3::from(c.target);
        let shutter = c.shutter.unwrap_or([0.0, 0.0]);
        let camera = Camera {
            position,
            target,
            up: c.up.map(Vec3::from).unwrap_or(Vec3::Y),
            vertical_fov_deg: c.fov.unwrap_or(40.0),
            aperture_radius: c.aperture.unwrap_or(0.0),
            focus_distance: c.focus_distance.unwrap_or_else(|| position.distance(target)),
            shutter_open: shutter[0],
            shutter_close: shutter[1],
        };
        let bad = |what: &str| Err(self.err(format!("[camera]: {what}")));
        let finite = [camera.position, camera.target, camera.up].iter().all(|v| v.is_finite())
            && [camera.vertical_fov_deg, camera.aperture_radius, camera.focus_distance, shutter[0], shutter[1]]
                .iter()
                .all(|v| v.is_finite());
        if !finite {
            return bad("every value must be finite");
        }
        if (target - position).length() == 0.0 {
            return bad("position and target coincide");
        }
        if (target - position).cross(camera.up).length() == 0.0 {
            return bad("up is parallel to the view direction");
        }
        if !(camera.vertical_fov_deg > 0.0 && camera.vertical_fov_deg < 180.0) {
            return bad("fov must be between 0 and 180 degrees");
        }
        if camera.aperture_radius < 0.0 {
            return bad("aperture must be >= 0");
        }
        if camera.aperture_radius > 0.0 && camera.focus_distance <= 0.0 {
            return bad("focus_distance must be > 0 with an aperture");
        }
        if shutter[0] > shutter[1] {
            return bad("shutter must be [open, close] with open <= close");
        }
        Ok(camera)
    }

    fn albedo(&mut self, name: &str, m: &MaterialTable) -> Result<Albedo> {
        let given = [
            m.albedo.is_some(),
            m.albedo_texture.is_some(),
            m.albedo_checker.is_some(),
            m.albedo_noise.is_some(),
            m.albedo_marble.is_some(),
        ];
        if given.iter().filter(|&&g| g).count() > 1 {
            return Err(
                self.err("give only one of albedo, albedo_texture, albedo_checker, albedo_noise, albedo_marble")
            );
        }
        let texture = if let Some(file) = &m.albedo_texture {
            let tex_path = self.dir.join(file);
            let img = load_texture(&tex_path).map_err(|message| RenderError::Texture {
                path: tex_path.clone(),
                message: format!("albedo_texture of material '{name}' in {}: {message}", self.path.display()),
            })?;
            Texture::Image(img)
        } else if let Some(c) = &m.albedo_checker {
            Texture::Checker { a: c.a.into(), b: c.b.into(), scale: c.scale }
        } else if let Some(n) = &m.albedo_noise {
            Texture::Noise { a: n.a.into(), b: n.b.into(), scale: n.scale, octaves: n.octaves, seed: n.seed }
        } else if let Some(n) = &m.albedo_marble {
            Texture::Marble { a: n.a.into(), b: n.b.into(), scale: n.scale, turbulence: n.turbulence, seed: n.seed }
        } else {
            return Ok(Albedo::Constant(m.albedo.map(Vec3::from).unwrap_or(Vec3::splat(0.8))));
        };
        Ok(Albedo::Texture(self.scene.add_texture(texture)))
    }

    fn material(&mut self, name: &str, m: &MaterialTable) -> Result<Material> {
        let kind = m.kind;
        let not_for = |key: &str, ok: bool| {
            if ok {
                Ok(())
            } else {
                Err(self.err(format!("`{key}` does not apply to a {kind:?} material")))
            }
        };
        let has_albedo = m.albedo.is_some()
            || m.albedo_texture.is_some()
            || m.albedo_checker.is_some()
            || m.albedo_noise.is_some()
            || m.albedo_marble.is_some();
        not_for("albedo", kind != MaterialKind::Dielectric || !has_albedo)?;
        not_for("roughness", kind != MaterialKind::Diffuse || m.roughness.is_none())?;
        not_for("ior", matches!(kind, MaterialKind::Dielectric | MaterialKind::Glossy) || m.ior.is_none())?;
        not_for("tint", kind == MaterialKind::Dielectric || m.tint.is_none())?;
        let bsdf = match kind {
            MaterialKind::Diffuse => Bsdf::Diffuse { albedo: self.albedo(name, m)? },
            MaterialKind::Conductor => {
                Bsdf::Conductor { albedo: self.albedo(name, m)?, roughness: m.roughness.unwrap_or(0.0) }
            }
            MaterialKind::Glossy => Bsdf::Glossy {
                albedo: self.albedo(name, m)?,
                roughness: m.roughness.unwrap_or(0.1),
                ior: m.ior.unwrap_or(1.5),
            },
            MaterialKind::Dielectric => Bsdf::Dielectric {
                ior: m.ior.unwrap_or(1.5),
                roughness: m.roughness.unwrap_or(0.0),
                tint: m.tint.map(Vec3::from).unwrap_or(Vec3::ONE),
            },
        };
        let material =
            Material { name: name.to_string(), bsdf, emission: m.emission.map(Vec3::from).unwrap_or(Vec3::ZERO) };
        // Parameter ranges, checked here so the error carries the line.
        crate::mesh_validation::check_material(&material, self.scene.materials.len(), self.scene.textures.len())
            .map_err(|e| self.err(e.to_string().trim_start_matches("invalid scene: ").to_string()))?;
        Ok(material)
    }

    fn material_id(&self, name: &Spanned<String>) -> Result<MaterialId> {
        self.names.get(name.get_ref()).copied().ok_or_else(|| {
            let known: Vec<&str> = self.names.keys().map(String::as_str).collect();
            let mut known = known;
            known.sort();
            self.err_at(
                name.span().start,
                format!("unknown material '{}' (defined: {})", name.get_ref(), known.join(", ")),
            )
        })
    }

    fn transform(&self, o: &ObjectTable) -> Result<Affine3A> {
        let t = Vec3::from(o.translate.unwrap_or([0.0; 3]));
        let r = Vec3::from(o.rotate.unwrap_or([0.0; 3]));
        let s = match o.scale {
            None => Vec3::ONE,
            Some(ScaleValue::Uniform(s)) => Vec3::splat(s),
            Some(ScaleValue::PerAxis(v)) => Vec3::from(v),
        };
        if !(t.is_finite() && r.is_finite() && s.is_finite()) {
            return Err(self.err("translate, rotate and scale must be finite"));
        }
        if s.x * s.y * s.z == 0.0 {
            return Err(self.err("scale must not be zero"));
        }
        // Rotate about X first, then Y, then Z: R = Rz * Ry * Rx.
        let q = Quat::from_euler(EulerRot::ZYX, r.z.to_radians(), r.y.to_radians(), r.x.to_radians());
        Ok(Affine3A::from_scale_rotation_translation(s, q, t))
    }

    fn object(&mut self, o: &ObjectTable) -> Result<()> {
        let transform = self.transform(o)?;
        let motion = match o.motion {
            Some(m) if !Vec3::from(m).is_finite() => return Err(self.err("motion must be finite")),
            Some(m) if Vec3::from(m) != Vec3::ZERO => Some(Motion { translation: m.into() }),
            _ => None,
        };
        let material = o.material.as_ref().map(|m| self.material_id(m)).transpose()?;
        let meshes: Vec<usize> = match (&o.obj, &o.shape) {
            (Some(_), Some(_)) => return Err(self.err("give either `obj` or `shape`, not both")),
            (None, None) => return Err(self.err("needs `obj = \"file.obj\"` or `shape = { type = ... }`")),
            (Some(file), None) => {
                let obj_path = self.dir.join(file.get_ref());
                if let Some(ids) = self.obj_cache.get(&obj_path) {
                    ids.clone()
                } else {
                    if !obj_path.is_file() {
                        return Err(
                            self.err_at(file.span().start, format!("OBJ file {} does not exist", obj_path.display()))
                        );
                    }
                    let ids = load_obj(&obj_path)?.append_to(&mut self.scene);
                    self.obj_cache.insert(obj_path, ids.clone());
                    ids
                }
            }
            (None, Some(shape)) => {
                let Some(mat) = material else {
                    return Err(self.err("a shape needs `material = \"NAME\"`"));
                };
                let mesh = self.shape(shape, mat)?;
                vec![self.scene.add_mesh(mesh)]
            }
        };
        for mesh in meshes {
            self.scene.add_instance(Instance {
                mesh,
                transform,
                motion,
                material_override: if o.obj.is_some() { material } else { None },
            });
        }
        Ok(())
    }

    fn shape(&self, s: &ShapeTable, mat: MaterialId) -> Result<TriangleMesh> {
        let pos = |v: f32, what: &str| {
            crate::value_rules::extent(&format!("shape {what}"), v).map(|()| v).map_err(|m| self.err(m))
        };
        let segs = |n: Option<u32>, d: u32| n.unwrap_or(d).clamp(3, MAX_SEGMENTS);
        let mesh = match s {
            ShapeTable::Quad { size } => {
                let [w, h] = size.unwrap_or([1.0, 1.0]);
                shapes::quad(Vec3::ZERO, Vec3::X * pos(w, "size")? * 0.5, Vec3::Y * pos(h, "size")? * 0.5, mat)
            }
            ShapeTable::Box { size } => {
                let h = Vec3::from(size.unwrap_or([1.0; 3])) * 0.5;
                for v in h.to_array() {
                    pos(v, "size")?;
                }
                shapes::cuboid(-h, h, mat)
            }
            ShapeTable::Sphere { radius, segments, rings } => shapes::uv_sphere(
                Vec3::ZERO,
                pos(radius.unwrap_or(0.5), "radius")?,
                segs(*segments, 48),
                segs(*rings, 24),
                mat,
            ),
            ShapeTable::Cylinder { radius, height, segments, capped } => shapes::cylinder(
                Vec3::ZERO,
                Vec3::Y * pos(height.unwrap_or(1.0), "height")?,
                pos(radius.unwrap_or(0.5), "radius")?,
                segs(*segments, 48),
                capped.unwrap_or(true),
                mat,
            ),
            ShapeTable::Cone { radius, height, segments } => shapes::cone(
                Vec3::ZERO,
                Vec3::Y * pos(height.unwrap_or(1.0), "height")?,
                pos(radius.unwrap_or(0.5), "radius")?,
                segs(*segments, 48),
                mat,
            ),
            ShapeTable::Torus { major_radius, minor_radius, segments, tube_segments } => shapes::torus(
                Vec3::ZERO,
                pos(major_radius.unwrap_or(0.5), "major_radius")?,
                pos(minor_radius.unwrap_or(0.15), "minor_radius")?,
                segs(*segments, 48),
                segs(*tube_segments, 24),
                mat,
            ),
            ShapeTable::Rod { from, to, radius, segments } => {
                let (a, b) = (Vec3::from(*from), Vec3::from(*to));
                if !(a.is_finite() && b.is_finite()) || a == b {
                    return Err(self.err("rod `from` and `to` must be finite and distinct"));
                }
                shapes::rod(a, b, pos(radius.unwrap_or(0.01), "radius")?, segs(*segments, 8), mat)
            }
            ShapeTable::Stairs { steps, width, step_depth, step_height } => shapes::stairs(
                Vec3::ZERO,
                steps.unwrap_or(8).clamp(1, MAX_STEPS),
                pos(width.unwrap_or(1.0), "width")?,
                pos(step_depth.unwrap_or(0.3), "step_depth")?,
                pos(step_height.unwrap_or(0.2), "step_height")?,
                mat,
            ),
            ShapeTable::Plant { height, leaves, seed, leaf_material } => {
                let leaf = match leaf_material {
                    Some(n) => *self.names.get(n).ok_or_else(|| self.err(format!("unknown leaf_material '{n}'")))?,
                    None => mat,
                };
                shapes::plant(
                    Vec3::ZERO,
                    pos(height.unwrap_or(1.0), "height")?,
                    leaves.unwrap_or(8).min(MAX_LEAVES),
                    seed.unwrap_or(0),
                    mat,
                    leaf,
                )
            }
        };
        Ok(mesh)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<SceneDescription> {
        parse_scene_str(text, Path::new("."), Path::new("test.toml"))
    }

    const MINIMAL: &str = r#"
[camera]
position = [0, 1, 4]
target = [0, 1, 0]

[materials.white]
type = "diffuse"
albedo = [0.8, 0.8, 0.8]

[materials.lamp]
type = "diffuse"
albedo = [0, 0, 0]
emission = [5, 5, 5]

[[objects]]
shape = { type = "sphere", radius = 0.5 }
material = "white"
translate = [0, 1, 0]
motion = [0.1, 0, 0]

[[objects]]
shape = { type = "quad", size = [1, 1] }
material = "lamp"
translate = [0, 3, 0]
rotate = [90, 0, 0]
"#;

    #[test]
    fn minimal_scene_loads() {
        let d = parse(MINIMAL).unwrap();
        assert_eq!(d.scene.instances.len(), 2);
        assert_eq!(d.render, RenderDefaults::default());
        assert!(d.scene.instances[0].motion.is_some());
        // rotate 90 about X turns the quad's +Z normal to -Y (facing down).
        let q = &d.scene.instances[1];
        let n = q.transform.transform_vector3(Vec3::Z);
        assert!((n - -Vec3::Y).length() < 1e-5, "{n}");
        let s = d.scene.validate().unwrap();
        assert!(s.emissive_triangles > 0);
    }

    #[test]
    fn errors_carry_line_and_column() {
        let e = parse(&MINIMAL.replace("radius = 0.5", "radius = 0.5, colour = 1")).unwrap_err().to_string();
        assert!(e.contains("test.toml") && e.contains("line") && e.contains("colour"), "{e}");
        let e = parse(&MINIMAL.replace("material = \"white\"", "material = \"whyte\"")).unwrap_err().to_string();
        assert!(e.contains("line 17, column 12") && e.contains("whyte"), "{e}");
        let e = parse(&MINIMAL.replace("albedo = [0.8, 0.8, 0.8]", "albedo = [0.8, 0.8, 0.8]\nroughness = 0.3"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("roughness") && e.contains("line 6"), "{e}");
        let e = parse(&MINIMAL.replace("[camera]", "[camera]\nzoom = 2")).unwrap_err().to_string();
        assert!(e.contains("zoom"), "{e}");
    }
}
