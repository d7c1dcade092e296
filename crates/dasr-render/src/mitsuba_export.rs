//! Export of a [`Scene`] to a Mitsuba 3 scene (XML, one OBJ per instance and
//! material, EXR textures), so any scene can be rendered by an independent
//! renderer and compared. Geometry, cameras, diffuse materials, smooth and
//! GGX-rough dielectrics, mirrors and GGX conductors with F0 = 1, area
//! lights and constant environments map exactly (checked for the Cornell
//! boxes in `tests/scene_reference.rs`). What does not is written as the
//! nearest Mitsuba equivalent and listed in [`MitsubaExport::approximations`]:
//! a conductor with F0 < 1 (Mitsuba's constant reflectance instead of
//! Schlick's), glossy plastic (`roughplastic`), tinted glass, procedural
//! textures (baked to images), the sky (baked to a lat-long map) and motion
//! (exported at shutter open).
//!
//! Mitsuba conventions used: `lookat` sensor with `fov_axis = "y"`, the
//! `thinlens` sensor for an aperture, a box pixel filter, bitmaps in linear
//! EXR with bilinear filtering and wrapping (OBJ `vt` flipped by Mitsuba's
//! loader as by ours), emitters one-sided on the triangle's front.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use crate::environment::Environment;
use crate::error::{RenderError, Result};
use crate::materials::{Albedo, Bsdf, Material};
use crate::scene::Scene;
use crate::textures::Texture;

/// What [`export_mitsuba`] wrote.
#[derive(Clone, Debug, Default)]
pub struct MitsubaExport {
    /// The scene XML.
    pub xml_path: PathBuf,
    /// Parts of the scene that Mitsuba renders only approximately like dasr.
    pub approximations: Vec<String>,
}

/// Resolution of baked procedural textures and of the baked sky.
const BAKE_SIZE: u32 = 512;

fn v3(v: Vec3) -> String {
    format!("{:.9}, {:.9}, {:.9}", v.x, v.y, v.z)
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> RenderError + '_ {
    move |e| RenderError::io(path, e)
}

/// Writes `scene` as a Mitsuba 3 scene into `dir` (created if needed):
/// `scene.xml`, `mesh_*.obj` and `texture_*.exr`/`sky.exr`, rendering at
/// `width` x `height` with `spp` samples and paths of at most `max_depth`
/// segments (Mitsuba's `max_depth` counts the same way).
pub fn export_mitsuba(
    scene: &Scene,
    dir: &Path,
    width: u32,
    height: u32,
    spp: u32,
    max_depth: u32,
) -> Result<MitsubaExport> {
    scene.validate()?;
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut approx = Vec::new();
    let mut xml = String::from("<scene version=\"3.0.0\">\n");
    let _ =
        writeln!(xml, "  <integrator type=\"path\"><integer name=\"max_depth\" value=\"{max_depth}\"/></integrator>");
    // Camera.
    let c = &scene.camera;
    let lens = c.aperture_radius > 0.0;
    let _ = writeln!(xml, "  <sensor type=\"{}\">", if lens { "thinlens" } else { "perspective" });
    let _ = writeln!(
        xml,
        "    <string name=\"fov_axis\" value=\"y\"/>\n    <float name=\"fov\" value=\"{}\"/>",
        c.vertical_fov_deg
    );
    if lens {
        let _ = writeln!(
            xml,
            "    <float name=\"aperture_radius\" value=\"{}\"/>\n    <float name=\"focus_distance\" value=\"{}\"/>",
            c.aperture_radius, c.focus_distance
        );
    }
    let _ = writeln!(
        xml,
        "    <transform name=\"to_world\"><lookat origin=\"{}\" target=\"{}\" up=\"{}\"/></transform>",
        v3(c.position),
        v3(c.target),
        v3(c.up)
    );
    let _ =
        writeln!(xml, "    <sampler type=\"independent\"><integer name=\"sample_count\" value=\"{spp}\"/></sampler>");
    let _ = writeln!(
        xml,
        "    <film type=\"hdrfilm\"><integer name=\"width\" value=\"{width}\"/><integer name=\"height\" value=\"{height}\"/><rfilter type=\"box\"/><string name=\"pixel_format\" value=\"rgb\"/></film>\n  </sensor>"
    );
    if scene.instances.iter().any(|i| i.motion.is_some()) && c.shutter_close > c.shutter_open {
        approx.push("moving instances are exported at their shutter-open position".into());
    }
    // Textures, as linear EXR.
    // (file, uv period): a baked texture covers one period of uv, and
    // Mitsuba's `to_uv` scales uv by 1 / period.
    let mut texture_files = Vec::new();
    for (i, t) in scene.textures.iter().enumerate() {
        let name = format!("texture_{i}.exr");
        let (w, h, texels, period) = match t {
            Texture::Image(img) => (img.width, img.height, img.texels.clone(), 1.0),
            other => {
                let period = match other {
                    // Two squares of 1 / scale each make one period.
                    Texture::Checker { scale, .. } if scale.abs() > 1e-6 => 2.0 / scale.abs(),
                    _ => {
                        approx.push(format!(
                            "texture {i} is procedural and aperiodic, baked over uv [0, 1) and repeated"
                        ));
                        1.0
                    }
                };
                let n = BAKE_SIZE;
                let texels = (0..n * n)
                    .map(|k| {
                        let (x, y) = (k % n, k / n);
                        other.eval(Vec2::new((x as f32 + 0.5) / n as f32, 1.0 - (y as f32 + 0.5) / n as f32) * period)
                    })
                    .collect();
                (n, n, texels, period)
            }
        };
        write_rgb_exr(&dir.join(&name), w, h, &texels)?;
        texture_files.push((name, period));
    }
    // Materials.
    for (i, m) in scene.materials.iter().enumerate() {
        xml += &bsdf_xml(m, i, &texture_files, &mut approx);
    }
    // Geometry: one OBJ per (instance, material), in world space at t = 0.
    for (k, inst) in scene.instances.iter().enumerate() {
        let mesh = &scene.meshes[inst.mesh];
        let mut mats: Vec<u32> = match inst.material_override {
            Some(m) => vec![m],
            None => mesh.material_ids.clone(),
        };
        mats.sort_unstable();
        mats.dedup();
        let normal_m = inst.transform.matrix3.inverse().transpose();
        for &mat in &mats {
            let name = format!("mesh_{k}_{mat}.obj");
            let mut obj = String::new();
            for p in &mesh.positions {
                let p = inst.transform.transform_point3(*p);
                let _ = writeln!(obj, "v {:.9} {:.9} {:.9}", p.x, p.y, p.z);
            }
            let has_n = mesh.normals.len() == mesh.positions.len();
            let has_uv = mesh.uvs.len() == mesh.positions.len();
            if has_n {
                for n in &mesh.normals {
                    let n = Vec3::from(normal_m * glam::Vec3A::from(*n)).normalize_or(Vec3::Y);
                    let _ = writeln!(obj, "vn {:.9} {:.9} {:.9}", n.x, n.y, n.z);
                }
            }
            if has_uv {
                for uv in &mesh.uvs {
                    let _ = writeln!(obj, "vt {:.9} {:.9}", uv.x, uv.y);
                }
            }
            let mirror = inst.transform.matrix3.determinant() < 0.0;
            for (t, tri) in mesh.indices.iter().enumerate() {
                if inst.material_override.is_none() && mesh.material_ids[t] != mat {
                    continue;
                }
                let tri = if mirror { [tri[0], tri[2], tri[1]] } else { *tri };
                let corner = |i: u32| {
                    let i = i + 1;
                    match (has_uv, has_n) {
                        (true, true) => format!("{i}/{i}/{i}"),
                        (false, true) => format!("{i}//{i}"),
                        (true, false) => format!("{i}/{i}"),
                        (false, false) => format!("{i}"),
                    }
                };
                let _ = writeln!(obj, "f {} {} {}", corner(tri[0]), corner(tri[1]), corner(tri[2]));
            }
            let path = dir.join(&name);
            std::fs::write(&path, obj).map_err(io(&path))?;
            let emission = scene.materials[mat as usize].emission;
            let _ = write!(
                xml,
                "  <shape type=\"obj\"><string name=\"filename\" value=\"{name}\"/><boolean name=\"face_normals\" value=\"{}\"/><ref id=\"m{mat}\"/>",
                !has_n
            );
            if emission.max_element() > 0.0 {
                let _ =
                    write!(xml, "<emitter type=\"area\"><rgb name=\"radiance\" value=\"{}\"/></emitter>", v3(emission));
            }
            xml += "</shape>\n";
        }
    }
    // Environment.
    match &scene.environment {
        Some(Environment::Constant(c)) => {
            let _ =
                writeln!(xml, "  <emitter type=\"constant\"><rgb name=\"radiance\" value=\"{}\"/></emitter>", v3(*c));
        }
        Some(env @ Environment::Sky { .. }) => {
            approx.push(format!("the sky is baked to a {}x{} lat-long map", 2 * BAKE_SIZE, BAKE_SIZE));
            let (w, h) = (2 * BAKE_SIZE, BAKE_SIZE);
            // Mitsuba's envmap: row 0 is straight up (+Y); the sky does not
            // depend on azimuth, so the map's horizontal origin is irrelevant.
            let texels = (0..w * h)
                .map(|k| {
                    let (x, y) = (k % w, k / w);
                    let theta = (y as f32 + 0.5) / h as f32 * std::f32::consts::PI;
                    let phi = (x as f32 + 0.5) / w as f32 * std::f32::consts::TAU;
                    env.eval(Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin()))
                })
                .collect::<Vec<_>>();
            write_rgb_exr(&dir.join("sky.exr"), w, h, &texels)?;
            xml += "  <emitter type=\"envmap\"><string name=\"filename\" value=\"sky.exr\"/></emitter>\n";
        }
        None => {}
    }
    xml += "</scene>\n";
    let xml_path = dir.join("scene.xml");
    std::fs::write(&xml_path, xml).map_err(io(&xml_path))?;
    Ok(MitsubaExport { xml_path, approximations: approx })
}

fn reflectance(name: &str, a: &Albedo, textures: &[(String, f32)]) -> String {
    match a {
        Albedo::Constant(c) => format!("<rgb name=\"{name}\" value=\"{}\"/>", v3(*c)),
        Albedo::Texture(t) => {
            let (file, period) = &textures[*t];
            // Mitsuba's OBJ loader flips v (v' = 1 - v) before `to_uv`; the
            // baked image must be looked up at 1 - v / period, so
            // v'' = s v' + (1 - s).
            let s = 1.0 / period;
            let t = 1.0 - s;
            format!(
                "<texture type=\"bitmap\" name=\"{name}\"><string name=\"filename\" value=\"{file}\"/><boolean name=\"raw\" value=\"true\"/><string name=\"filter_type\" value=\"bilinear\"/><string name=\"wrap_mode\" value=\"repeat\"/><transform name=\"to_uv\"><scale x=\"{s}\" y=\"{s}\"/><translate x=\"0\" y=\"{t}\"/></transform></texture>"
            )
        }
    }
}

fn bsdf_xml(m: &Material, i: usize, textures: &[(String, f32)], approx: &mut Vec<String>) -> String {
    let body = match &m.bsdf {
        Bsdf::Diffuse { albedo } => {
            format!("<bsdf type=\"diffuse\">{}</bsdf>", reflectance("reflectance", albedo, textures))
        }
        Bsdf::Conductor { albedo, roughness } => {
            if *albedo != Albedo::Constant(Vec3::ONE) {
                approx.push(format!("material '{}': Schlick F0 conductor as a constant reflectance", m.name));
            }
            let refl = reflectance("specular_reflectance", albedo, textures);
            if *roughness > 0.0 {
                format!("<bsdf type=\"roughconductor\"><string name=\"material\" value=\"none\"/><string name=\"distribution\" value=\"ggx\"/><float name=\"alpha\" value=\"{roughness}\"/>{refl}</bsdf>")
            } else {
                format!("<bsdf type=\"conductor\"><string name=\"material\" value=\"none\"/>{refl}</bsdf>")
            }
        }
        Bsdf::Dielectric { ior, roughness, tint } => {
            if *tint != Vec3::ONE {
                approx.push(format!("material '{}': tinted glass as Mitsuba's specular_transmittance", m.name));
            }
            let t = format!("<rgb name=\"specular_transmittance\" value=\"{}\"/>", v3(*tint));
            if *roughness > 0.0 {
                format!("<bsdf type=\"roughdielectric\"><string name=\"distribution\" value=\"ggx\"/><float name=\"alpha\" value=\"{roughness}\"/><float name=\"int_ior\" value=\"{ior}\"/><float name=\"ext_ior\" value=\"1\"/>{t}</bsdf>")
            } else {
                format!("<bsdf type=\"dielectric\"><float name=\"int_ior\" value=\"{ior}\"/><float name=\"ext_ior\" value=\"1\"/>{t}</bsdf>")
            }
        }
        Bsdf::Glossy { albedo, roughness, ior } => {
            approx.push(format!("material '{}': glossy plastic as Mitsuba's (rough)plastic", m.name));
            let d = reflectance("diffuse_reflectance", albedo, textures);
            if *roughness > 0.0 {
                format!("<bsdf type=\"roughplastic\"><string name=\"distribution\" value=\"ggx\"/><float name=\"alpha\" value=\"{roughness}\"/><float name=\"int_ior\" value=\"{ior}\"/>{d}</bsdf>")
            } else {
                format!("<bsdf type=\"plastic\"><float name=\"int_ior\" value=\"{ior}\"/>{d}</bsdf>")
            }
        }
    };
    // dasr's diffuse, conductor and glossy surfaces are two-sided; glass
    // has an inside and an outside in both renderers.
    let body = if matches!(m.bsdf, Bsdf::Dielectric { .. }) {
        body.replacen("<bsdf type=", &format!("<bsdf id=\"m{i}\" type="), 1)
    } else {
        format!("<bsdf type=\"twosided\" id=\"m{i}\">{body}</bsdf>")
    };
    format!("  <!-- {} -->\n  {body}\n", m.name.replace("--", "- -"))
}

fn write_rgb_exr(path: &Path, w: u32, h: u32, texels: &[Vec3]) -> Result<()> {
    let ch = |f: fn(&Vec3) -> f32| texels.iter().map(f).collect::<Vec<f32>>();
    crate::output::write_exr_channels(
        path,
        w,
        h,
        vec![("R".into(), ch(|c| c.x)), ("G".into(), ch(|c| c.y)), ("B".into(), ch(|c| c.z))],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cornell_box_exports_exactly() {
        let dir = std::env::temp_dir().join(format!("dasr-mitsuba-export-{}", std::process::id()));
        let e = export_mitsuba(&crate::showcase::cornell_box(), &dir, 64, 64, 16, 5).unwrap();
        assert!(e.approximations.is_empty(), "{:?}", e.approximations);
        let xml = std::fs::read_to_string(&e.xml_path).unwrap();
        assert!(xml.contains("emitter type=\"area\"") && xml.contains("39.3077"));
        assert_eq!(xml.matches("<shape").count(), 6, "walls (3 materials), light, two boxes");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn approximations_are_listed_and_textures_written() {
        let dir = std::env::temp_dir().join(format!("dasr-mitsuba-export-ship-{}", std::process::id()));
        let e = export_mitsuba(&crate::showcase::showcase("spaceship").unwrap(), &dir, 32, 32, 4, 5).unwrap();
        assert!(e.approximations.iter().any(|a| a.contains("hull")), "{:?}", e.approximations);
        assert!(dir.join("texture_0.exr").is_file() && dir.join("sky.exr").is_file());
        let xml = std::fs::read_to_string(&e.xml_path).unwrap();
        assert!(xml.contains("to_uv") && xml.contains("envmap"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
