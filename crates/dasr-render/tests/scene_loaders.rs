//! The OBJ/MTL loader and the TOML scene file on good and bad input: each
//! bad input is the documented RenderError naming the file (never a panic),
//! and the example scenes in `scenes/` load to what they claim.

mod scene_support;

use dasr_render::obj::load_obj;
use dasr_render::scene_file::{load_scene_description, load_scene_file};
use dasr_render::showcase::cornell_box;
use dasr_render::{Albedo, Bsdf, RenderError, Scene, Texture};
use glam::Vec3;
use scene_support::{png_bytes, scenes_dir, TempDir};

const CUBE_FACE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n";

/// Loads `obj` (with optional MTL and extra files) from a fresh directory
/// and returns the error's text, asserting it is the expected variant.
fn obj_error(obj: &str, mtl: Option<&str>, expect: fn(&RenderError) -> bool) -> String {
    let dir = TempDir::new("obj");
    if let Some(m) = mtl {
        dir.write("m.mtl", m);
    }
    let path = dir.write("model.obj", obj);
    let err = load_obj(&path).expect_err("expected an error");
    assert!(expect(&err), "wrong variant: {err:?}");
    err.to_string()
}

fn is_obj(e: &RenderError) -> bool {
    matches!(e, RenderError::Obj { .. })
}

#[test]
fn missing_obj_is_an_io_error_naming_the_file() {
    let e = load_obj(std::path::Path::new("/nonexistent/dir/x.obj")).unwrap_err();
    assert!(matches!(e, RenderError::Io { .. }));
    assert!(e.to_string().contains("x.obj"));
}

#[test]
fn malformed_obj_names_the_file_and_line() {
    let msg = obj_error("v 0 0 0\nv 1 0 0\nv 1 zero 0\nf 1 2 3\n", None, is_obj);
    assert!(msg.contains("model.obj") && msg.contains("line 3"), "{msg}");
    // Truncated: the last vertex lost its coordinates.
    let msg = obj_error("v 0 0 0\nv 1 0 0\nv 1\n", None, is_obj);
    assert!(msg.contains("line 3"), "{msg}");
    // A face with a broken index.
    let msg = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", None, is_obj);
    assert!(msg.contains("line 4"), "{msg}");
}

#[test]
fn out_of_range_indices_are_errors() {
    let msg = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", None, is_obj);
    assert!(msg.contains("model.obj"), "{msg}");
    let msg = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -7\n", None, is_obj);
    assert!(msg.contains("model.obj"), "{msg}");
    let msg = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", None, is_obj);
    assert!(msg.contains("model.obj"), "{msg}");
}

#[test]
fn non_finite_vertices_are_errors() {
    for bad in ["nan", "inf", "-inf", "1e39"] {
        let msg = obj_error(&format!("v 0 0 0\nv 1 0 0\nv 0 {bad} 0\nf 1 2 3\n"), None, is_obj);
        assert!(msg.contains("non-finite") && msg.contains("model.obj"), "{bad}: {msg}");
    }
    let msg = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 nan\nf 1//1 2//1 3//1\n", None, is_obj);
    assert!(msg.contains("non-finite normal"), "{msg}");
}

#[test]
fn zero_area_triangles_are_dropped_and_counted() {
    let dir = TempDir::new("degenerate");
    // One good triangle, one with a repeated vertex, one collinear.
    let path = dir.write("m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\nf 1 2 4\n");
    let obj = load_obj(&path).unwrap();
    assert_eq!(obj.dropped_triangles, 2);
    assert_eq!(obj.triangle_count(), 1);
    // Only degenerate triangles: nothing left, an error naming the file.
    let msg = obj_error("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", None, is_obj);
    assert!(msg.contains("model.obj") && msg.contains("no triangles") && msg.contains("zero area"), "{msg}");
}

#[test]
fn obj_or_mtl_without_content_is_an_error_naming_the_file() {
    // Random text: tobj skips every line it does not know, leaving nothing.
    let noise = "Lorem ipsum dolor sit amet,\nconsectetur adipiscing elit.\n#$%^&*()\n\u{7f}\n";
    let msg = obj_error(noise, None, is_obj);
    assert!(msg.contains("model.obj") && msg.contains("no triangles"), "{msg}");
    // Vertices but no faces, or only a line: still nothing to render.
    let msg = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\n", None, is_obj);
    assert!(msg.contains("model.obj") && msg.contains("no triangles"), "{msg}");
    // An MTL of random text defines no material.
    let msg = obj_error(&format!("mtllib m.mtl\n{CUBE_FACE}f 1 2 3 4\n"), Some(noise), is_obj);
    assert!(msg.contains("m.mtl") && msg.contains("model.obj") && msg.contains("no material"), "{msg}");
}

#[test]
fn missing_mtl_is_an_error_naming_both_files() {
    let msg = obj_error(&format!("mtllib nothere.mtl\n{CUBE_FACE}f 1 2 3 4\n"), None, is_obj);
    assert!(msg.contains("nothere.mtl") && msg.contains("model.obj"), "{msg}");
}

#[test]
fn malformed_mtl_names_the_mtl_and_line() {
    let msg = obj_error(
        &format!("mtllib m.mtl\n{CUBE_FACE}usemtl a\nf 1 2 3 4\n"),
        Some("newmtl a\nKd 0.5 0.5\nNs 10\n"),
        is_obj,
    );
    assert!(msg.contains("m.mtl") && msg.contains("line 2"), "{msg}");
    let msg = obj_error(&format!("mtllib m.mtl\n{CUBE_FACE}f 1 2 3 4\n"), Some("newmtl a\nNs ten\n"), is_obj);
    assert!(msg.contains("m.mtl") && msg.contains("line 2"), "{msg}");
}

#[test]
fn missing_or_broken_texture_names_texture_and_mtl() {
    let obj = format!("mtllib m.mtl\n{CUBE_FACE}usemtl a\nf 1/1/1 2/2/1 3/3/1 4/4/1\n");
    let dir = TempDir::new("tex");
    dir.write("m.mtl", "newmtl a\nKd 1 1 1\nmap_Kd wood.png\n");
    let path = dir.write("model.obj", &obj);
    let e = load_obj(&path).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, RenderError::Texture { .. }), "{e:?}");
    assert!(msg.contains("wood.png") && msg.contains("m.mtl") && msg.contains("'a'"), "{msg}");
    dir.write("wood.png", b"\x89PNG\r\n\x1a\nthis is not a png");
    let e = load_obj(&path).unwrap_err();
    assert!(matches!(e, RenderError::Texture { .. }) && e.to_string().contains("wood.png"), "{e:?}");
}

#[test]
fn mtl_maps_onto_the_documented_bsdfs() {
    let dir = TempDir::new("mtl");
    std::fs::create_dir_all(dir.path().join("tex")).unwrap();
    std::fs::write(dir.path().join("tex/grey.png"), png_bytes([128, 128, 128])).unwrap();
    dir.write(
        "m.mtl",
        "newmtl plain\nKd 0.2 0.3 0.4\n\n\
         newmtl textured\nKd 1 1 1\nmap_Kd tex/grey.png\n\n\
         newmtl metal\nKd 0 0 0\nKs 0.9 0.8 0.7\nNs 98\nillum 3\n\n\
         newmtl plastic\nKd 0.5 0.1 0.1\nKs 0.5 0.5 0.5\nNs 0\nillum 2\n\n\
         newmtl glass\nKd 0 0 0\nNi 1.45\nTf 0.9 1 0.9\nillum 7\n\n\
         newmtl lamp\nKd 0 0 0\nKe 5 4 3\nillum 1\nKs 1 1 1\n",
    );
    let mut obj = String::from("mtllib m.mtl\n");
    for k in 0..6 {
        obj += &format!("v {k} 0 0\nv {k}.5 0 0\nv {k} 1 0\n");
    }
    obj += "vt 0 0\nvt 1 0\nvt 0 1\n";
    for (k, name) in ["plain", "textured", "metal", "plastic", "glass", "lamp", "nosuch"].iter().enumerate() {
        let k = k.min(5);
        obj += &format!("o obj{k}\nusemtl {name}\nf {}/1 {}/2 {}/3\n", 3 * k + 1, 3 * k + 2, 3 * k + 3);
    }
    let path = dir.write("model.obj", &obj);
    let scene = load_obj(&path).unwrap();
    let by_name = |n: &str| scene.materials.iter().find(|m| m.name == n).unwrap_or_else(|| panic!("no material {n}"));
    assert_eq!(by_name("plain").bsdf, Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::new(0.2, 0.3, 0.4)) });
    match &by_name("textured").bsdf {
        Bsdf::Diffuse { albedo: Albedo::Texture(t) } => match &scene.textures[*t] {
            // sRGB 128 is linear 0.2158.
            Texture::Image(img) => assert!((img.texels[0].x - 0.2158).abs() < 1e-3, "{}", img.texels[0]),
            other => panic!("{other:?}"),
        },
        other => panic!("{other:?}"),
    }
    match by_name("metal").bsdf {
        Bsdf::Conductor { albedo: Albedo::Constant(f0), roughness } => {
            assert_eq!(f0, Vec3::new(0.9, 0.8, 0.7));
            assert!((roughness - 0.1414).abs() < 1e-3, "{roughness}"); // sqrt(2 / (98 + 2))
        }
        ref other => panic!("{other:?}"),
    }
    assert!(matches!(by_name("plastic").bsdf, Bsdf::Glossy { roughness, .. } if (roughness - 1.0).abs() < 1e-6));
    assert_eq!(by_name("glass").bsdf, Bsdf::Dielectric { ior: 1.45, roughness: 0.0, tint: Vec3::new(0.9, 1.0, 0.9) });
    let lamp = by_name("lamp");
    assert_eq!(lamp.emission, Vec3::new(5.0, 4.0, 3.0));
    assert!(matches!(lamp.bsdf, Bsdf::Diffuse { .. }), "illum 1 ignores Ks");
    // The face whose usemtl names no material gets the default grey.
    let last = scene.meshes.last().unwrap();
    assert_eq!(scene.materials[last.material_ids[0] as usize].name, "default");
    // Moving into a scene renumbers material and texture ids.
    let mut s = Scene::default();
    s.textures.push(Texture::Checker { a: Vec3::ZERO, b: Vec3::ONE, scale: 1.0 });
    s.add_material(dasr_render::Material {
        name: "x".into(),
        bsdf: Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ONE) },
        emission: Vec3::ZERO,
    });
    let ids = scene.append_to(&mut s);
    for &i in &ids {
        s.meshes[i].validate(s.materials.len()).unwrap();
        assert!(s.meshes[i].material_ids.iter().all(|&m| m >= 1));
    }
    let tex = s.materials.iter().find(|m| m.name == "textured").unwrap();
    assert_eq!(tex.bsdf, Bsdf::Diffuse { albedo: Albedo::Texture(1) });
}

#[test]
fn obj_keeps_normals_and_uvs() {
    let dir = TempDir::new("attrs");
    let path = dir.write("m.obj", format!("{CUBE_FACE}f 1/1/1 2/2/1 3/3/1 4/4/1\n"));
    let obj = load_obj(&path).unwrap();
    let m = &obj.meshes[0];
    assert_eq!(m.indices.len(), 2, "the quad is triangulated");
    assert_eq!(m.normals.len(), m.positions.len());
    assert_eq!(m.uvs.len(), m.positions.len());
    assert!(m.normals.iter().all(|n| *n == Vec3::Z));
}

// ---------------------------------------------------------------------------
// Scene files
// ---------------------------------------------------------------------------

const SCENE: &str = r#"
[camera]
position = [0, 1, 4]
target = [0, 1, 0]

[materials.white]
type = "diffuse"
albedo = [0.8, 0.8, 0.8]

[[objects]]
shape = { type = "box" }
material = "white"
"#;

fn scene_error(text: &str) -> (RenderError, String) {
    let dir = TempDir::new("toml");
    let path = dir.write("scene.toml", text);
    let e = load_scene_file(&path).expect_err("expected an error");
    let msg = e.to_string();
    (e, msg)
}

#[test]
fn scene_file_errors_name_file_line_and_problem() {
    let cases: &[(&str, &str)] = &[
        ("[camera\nposition = [0, 1, 4]", "line 1"),
        ("[camera]\nposition = [0, 1]\ntarget = [0, 0, 0]", "line 2"),
        (&SCENE.replace("albedo = [0.8, 0.8, 0.8]", "albedo = [0.8, 0.8, 0.8]\nshininess = 3"), "shininess"),
        (&SCENE.replace("material = \"white\"", "material = \"black\""), "unknown material 'black'"),
        (&SCENE.replace("type = \"box\"", "type = \"teapot\""), "teapot"),
        (&SCENE.replace("type = \"diffuse\"", "type = \"velvet\""), "velvet"),
        (&SCENE.replace("shape = { type = \"box\" }", "obj = \"gone.obj\""), "gone.obj"),
        (&SCENE.replace("[[objects]]", "[[objects]]\nobj = \"gone.obj\""), "not both"),
        (&SCENE.replace("target = [0, 1, 0]", "target = [0, 1, 4]"), "coincide"),
        (&SCENE.replace("target = [0, 1, 0]", "target = [0, 1, 0]\nfov = 0"), "fov"),
        (&SCENE.replace("albedo = [0.8, 0.8, 0.8]", "albedo = [0.8, 0.8, -0.8]"), "albedo"),
        (&SCENE.replace("type = \"diffuse\"", "type = \"conductor\"\nroughness = 3"), "roughness"),
        (&SCENE.replace("material = \"white\"", "material = \"white\"\nscale = 0"), "scale"),
        (&SCENE.replace("shape = { type = \"box\" }", "shape = { type = \"sphere\", radius = -1 }"), "radius"),
        (&SCENE.replace("material = \"white\"", ""), "material"),
        ("[render]\nwidth = 0\n[camera]\nposition = [0, 1, 4]\ntarget = [0, 0, 0]", "width"),
    ];
    for (text, needle) in cases {
        let (e, msg) = scene_error(text);
        assert!(matches!(e, RenderError::SceneFile { .. }), "{text}: {e:?}");
        assert!(msg.contains("scene.toml") && msg.contains(needle), "expected '{needle}' in: {msg}");
    }
    // Semantic errors carry the line too.
    let (_, msg) = scene_error(&SCENE.replace("material = \"white\"", "material = \"black\""));
    assert!(msg.contains("line 12"), "{msg}");
}

#[test]
fn scene_file_missing_texture_and_missing_file() {
    let (e, msg) = scene_error(&SCENE.replace("albedo = [0.8, 0.8, 0.8]", "albedo_texture = \"nope.png\""));
    assert!(
        matches!(e, RenderError::Texture { .. }) && msg.contains("nope.png") && msg.contains("scene.toml"),
        "{msg}"
    );
    let e = load_scene_file(std::path::Path::new("/nonexistent/scene.toml")).unwrap_err();
    assert!(matches!(e, RenderError::Io { .. }));
    let dir = TempDir::new("utf8");
    let path = dir.write("bad.toml", [0xff, 0xfe, 0x00]);
    assert!(matches!(load_scene_file(&path), Err(RenderError::SceneFile { .. })));
}

#[test]
fn a_scene_without_lights_is_an_error_naming_the_file() {
    // It could only render black.
    let (e, msg) = scene_error(SCENE);
    assert!(matches!(e, RenderError::SceneFile { .. }), "{e:?}");
    assert!(msg.contains("scene.toml") && msg.contains("no light"), "{msg}");
    let (_, msg) = scene_error("[camera]\nposition = [0, 0, 1]\ntarget = [0, 0, 0]\n");
    assert!(msg.contains("no light"), "{msg}");
    // An environment of zero radiance is no light either.
    let black = format!("{SCENE}\n[environment]\ntype = \"constant\"\nradiance = [0, 0, 0]\n");
    assert!(scene_error(&black).1.contains("no light"));
    // Either an environment or an emitter is enough.
    let dir = TempDir::new("lit");
    let sky = SCENE.replace("[camera]", "[environment]\ntype = \"constant\"\nradiance = [0.1, 0.1, 0.1]\n\n[camera]");
    assert!(load_scene_file(&dir.write("sky.toml", sky)).unwrap().validate().unwrap().has_light());
    let lamp = SCENE.replace("albedo = [0.8, 0.8, 0.8]", "albedo = [0.8, 0.8, 0.8]\nemission = [1, 1, 1]");
    assert!(load_scene_file(&dir.write("lamp.toml", lamp)).unwrap().validate().unwrap().emissive_triangles > 0);
}

#[test]
fn scene_naming_an_obj_of_random_text_is_an_error_naming_the_obj() {
    let dir = TempDir::new("noise-obj");
    dir.write("noise.obj", "this is not\na wavefront file\n");
    let text = SCENE.replace("[[objects]]", "[[objects]]\nobj = \"noise.obj\"\n\n[[objects]]");
    let e = load_scene_file(&dir.write("scene.toml", text)).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, RenderError::Obj { .. }) && msg.contains("noise.obj") && msg.contains("no triangles"), "{msg}");
}

/// What two tessellations of the same scene share: the sorted distinct
/// world-space vertices and the surface area per material name.
fn world_signature(scene: &Scene) -> (Vec<[f32; 3]>, Vec<(String, f32)>) {
    let mut verts = Vec::new();
    let mut area: std::collections::BTreeMap<String, f32> = Default::default();
    for inst in &scene.instances {
        let mesh = &scene.meshes[inst.mesh];
        for (t, tri) in mesh.indices.iter().enumerate() {
            let p = tri.map(|i| inst.transform.transform_point3(mesh.positions[i as usize]));
            verts.extend(p.iter().map(|v| (*v * 1e4).round().to_array()));
            let name = scene.materials[mesh.material_ids[t] as usize].name.clone();
            *area.entry(name).or_default() += 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
        }
    }
    verts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    verts.dedup();
    (verts, area.into_iter().collect())
}

#[test]
fn cornell_box_file_is_the_same_scene_as_the_code() {
    let d = load_scene_description(&scenes_dir().join("cornell_box.toml")).unwrap();
    let ((va, aa), (vb, ab)) = (world_signature(&d.scene), world_signature(&cornell_box()));
    assert_eq!(va, vb);
    assert_eq!(aa.len(), ab.len());
    for ((na, a), (nb, b)) in aa.iter().zip(&ab) {
        assert_eq!(na, nb);
        assert!((a - b).abs() < 1e-4, "{na}: {a} vs {b}");
    }
    assert_eq!(d.scene.camera, cornell_box().camera);
    assert_eq!((d.render.width, d.render.spp, d.render.max_depth), (256, 64, 5));
}

#[test]
fn example_scenes_load_and_are_lit() {
    let mut found = 0;
    for entry in std::fs::read_dir(scenes_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let scene = load_scene_file(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(scene.validate().unwrap().has_light(), "{}", path.display());
            found += 1;
        }
    }
    assert!(found >= 2);
    // The textured room brings its OBJ's image textures and emissive lamp.
    let room = load_scene_file(&scenes_dir().join("textured_room.toml")).unwrap();
    assert!(room.textures.iter().filter(|t| matches!(t, Texture::Image(_))).count() >= 2);
    assert!(room.materials.iter().any(|m| m.name == "lamp" && m.emission.max_element() > 0.0));
    assert!(room.instances.iter().any(|i| i.motion.is_some()));
    assert!(room.camera.aperture_radius > 0.0);
}

#[test]
fn obj_texture_coordinates_follow_the_obj_convention() {
    // A 2 x 2 image: top row red, green; bottom row blue, white. OBJ's
    // vt (0, 0) is the image's bottom-left, so the quad's corner there is blue.
    let mut img = image::RgbImage::new(2, 2);
    img.put_pixel(0, 0, image::Rgb([255, 0, 0]));
    img.put_pixel(1, 0, image::Rgb([0, 255, 0]));
    img.put_pixel(0, 1, image::Rgb([0, 0, 255]));
    img.put_pixel(1, 1, image::Rgb([255, 255, 255]));
    let dir = TempDir::new("uv");
    img.save(dir.path().join("quad.png")).unwrap();
    dir.write("m.mtl", "newmtl q\nmap_Kd quad.png\n");
    let path = dir.write("m.obj", format!("mtllib m.mtl\n{CUBE_FACE}usemtl q\nf 1/1/1 2/2/1 3/3/1 4/4/1\n"));
    let obj = load_obj(&path).unwrap();
    let mesh = &obj.meshes[0];
    let Bsdf::Diffuse { albedo: Albedo::Texture(t) } = &obj.materials[mesh.material_ids[0] as usize].bsdf else {
        panic!()
    };
    let tex = &obj.textures[*t];
    // The vertex at the position origin has vt (0, 0); a quarter texel in, the colour is blue.
    let origin = mesh.positions.iter().position(|p| *p == Vec3::ZERO).unwrap();
    let uv = mesh.uvs[origin];
    assert_eq!(uv, glam::Vec2::ZERO);
    let c = tex.eval(glam::Vec2::new(0.25, 0.25));
    assert!(c.z > 0.99 && c.x < 0.01 && c.y < 0.01, "bottom-left should be blue, got {c}");
    let c = tex.eval(glam::Vec2::new(0.25, 0.75));
    assert!(c.x > 0.99 && c.y < 0.01, "top-left should be red, got {c}");
}
