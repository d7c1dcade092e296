//! EXR and PNG output: round trips, channel names, atomicity, bad files, and
//! readability by the reference OpenEXR library.

use std::process::Command;

use dasr_render::output::{read_exr, read_exr_buffers, write_exr, write_png, ToneMap, EXR_CHANNELS};
use dasr_render::RenderBuffers;
use glam::Vec3;

/// A scratch directory of the test, removed when it goes out of scope (a failing test too).
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new().prefix(&format!("dasr-output-{name}-")).tempdir().unwrap()
}

/// A small render with distinct values in every buffer, including a firefly
/// far above f16's range.
fn sample_buffers() -> RenderBuffers {
    let (w, h) = (7, 5);
    let mut b = RenderBuffers::new(w, h);
    for i in 0..b.len() {
        let n = (i % 4) as u32; // includes zero-sample pixels
        let c = Vec3::new(i as f32 * 0.25, 1.0 + i as f32, 0.5);
        b.spp[i] = n;
        b.color_sum[i] = c * n as f32;
        b.color_sq_sum[i] = (c * c + Vec3::splat(0.75)) * n as f32;
        b.albedo_sum[i] = Vec3::new(0.1, 0.2, 0.3) * n as f32;
        b.normal_sum[i] = Vec3::new(0.0, 1.0, 0.0) * n as f32;
        b.depth_sum[i] = 2.5 * n as f32;
        b.visibility_sum[i] = 0.5 * n as f32;
    }
    b.color_sum[3] = Vec3::new(1.0e6, 0.0, 0.0) * b.spp[3] as f32;
    b.color_sq_sum[3] = Vec3::new(1.0e12, 0.0, 0.0) * b.spp[3] as f32;
    b
}

#[test]
fn exr_round_trip_keeps_every_buffer_and_full_range() {
    let dir = temp_dir("roundtrip");
    let path = dir.path().join("render.exr");
    let b = sample_buffers();
    write_exr(&path, &b).unwrap();
    let img = read_exr(&path).unwrap();
    let mut names: Vec<&str> = img.channels.keys().map(String::as_str).collect();
    names.sort_unstable();
    assert_eq!(names, EXR_CHANNELS);
    assert_eq!(img.channel("R", &path).unwrap()[3], 1.0e6, "fireflies keep full range (no f16)");

    let back = read_exr_buffers(&path).unwrap();
    assert_eq!(back.spp, b.spp);
    for i in 0..b.len() {
        let rel = |a: Vec3, e: Vec3| ((a - e).abs().max_element()) / e.abs().max_element().max(1.0);
        assert!(rel(back.color_sum[i], b.color_sum[i]) < 1e-6, "colour at {i}");
        assert!(rel(back.albedo_sum[i], b.albedo_sum[i]) < 1e-6, "albedo at {i}");
        assert!((back.depth_sum[i] - b.depth_sum[i]).abs() < 1e-5, "depth at {i}");
        if b.spp[i] >= 2 {
            assert!(rel(back.color_sq_sum[i], b.color_sq_sum[i]) < 1e-4, "squares at {i}");
        }
    }
    // No temporary file is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn truncated_and_garbage_exr_files_are_errors_naming_the_file() {
    let dir = temp_dir("bad");
    let path = dir.path().join("render.exr");
    write_exr(&path, &sample_buffers()).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.exr");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = read_exr(&cut).unwrap_err().to_string();
    assert!(err.contains("cut.exr"), "{err}");
    let junk = dir.path().join("junk.exr");
    std::fs::write(&junk, b"not an exr at all").unwrap();
    assert!(read_exr(&junk).unwrap_err().to_string().contains("junk.exr"));
    let missing = dir.path().join("missing.exr");
    assert!(read_exr(&missing).unwrap_err().to_string().contains("missing.exr"));
}

#[test]
fn non_finite_values_in_an_exr_are_rejected_with_channel_and_pixel() {
    let dir = temp_dir("nan");
    let path = dir.path().join("nan.exr");
    let mut data = vec![0.5f32; 6];
    data[4] = f32::NAN;
    dasr_render::output::write_exr_channels(&path, 3, 2, vec![("R".into(), data)]).unwrap();
    let err = read_exr(&path).unwrap_err().to_string();
    assert!(err.contains("nan.exr") && err.contains("'R'") && err.contains("(1, 1)"), "{err}");
}

#[test]
fn png_preview_is_written_and_tone_map_is_monotone_and_bounded() {
    let dir = temp_dir("png");
    let path = dir.path().join("preview.png");
    let px: Vec<Vec3> = (0..12).map(|i| Vec3::splat(i as f32 * 0.3)).collect();
    write_png(&path, 4, 3, &px, ToneMap::default()).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (4, 3));
    // every pixel in place, each the tone-mapped sRGB byte of its input
    let byte = |v: f32| (dasr_render::output::linear_to_srgb(ToneMap::default().apply(v)) * 255.0 + 0.5) as u8;
    for (i, p) in px.iter().enumerate() {
        assert_eq!(img.get_pixel(i as u32 % 4, i as u32 / 4).0, [byte(p.x); 3], "pixel {i}");
    }
    let short = dasr_render::output::write_png_rgb8(&path, 4, 3, &[0u8; 35]).unwrap_err().to_string();
    assert!(short.contains("preview.png") && short.contains("35 bytes"), "{short}");
    for tone in [ToneMap::Filmic { exposure: 0.0 }, ToneMap::Clamp { exposure: 1.0 }] {
        let mut prev = -1.0;
        for x in [0.0, 1e-4, 0.01, 0.5, 1.0, 10.0, 1e6, f32::INFINITY, f32::NAN] {
            let y = tone.apply(x);
            assert!((0.0..=1.0).contains(&y), "{tone:?}({x}) = {y}");
            if x.is_finite() {
                assert!(y >= prev, "{tone:?} not monotone at {x}");
                prev = y;
            }
        }
    }
    assert!(write_png(&path, 5, 3, &px, ToneMap::default()).is_err());
}

/// The reference OpenEXR library (Python bindings, installed by `.ci/run`)
/// reads what we write, with the same channel names and values.
#[test]
fn reference_openexr_reads_our_files() {
    let dir = temp_dir("openexr");
    let path = dir.path().join("render.exr");
    let b = sample_buffers();
    write_exr(&path, &b).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tools/check_exr.py");
    let out = Command::new("python3").arg(script).arg(&path).output();
    let out = match out {
        Ok(o) if o.status.success() => String::from_utf8(o.stdout).unwrap(),
        Ok(o) if std::env::var_os("DASR_SKIP_OPENEXR").is_some() => {
            eprintln!("skipped: {}", String::from_utf8_lossy(&o.stderr));
            return;
        }
        other => panic!(
            "python3 tools/check_exr.py failed (install with `pip install openexr numpy`, or set DASR_SKIP_OPENEXR=1): {other:?}"
        ),
    };
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), EXR_CHANNELS.len(), "{out}");
    let r: Vec<&str> = lines.iter().find(|l| l.starts_with("R ")).unwrap().split(' ').collect();
    assert_eq!(r[3], "1000000", "max of R as read by OpenEXR: {out}");
    assert_eq!(r[4], "7x5");
    let mean_r: f64 = b.mean_color().iter().map(|c| c.x as f64).sum::<f64>() / b.len() as f64;
    let got: f64 = r[1].parse().unwrap();
    assert!((got - mean_r).abs() / mean_r < 1e-6, "{got} vs {mean_r}");

    // several blocks of a smooth channel and a noisy one, the last block partial
    let (w, h) = (96u32, 70u32);
    let smooth: Vec<f32> = (0..w * h).map(|i| ((i % w) as f32 * 0.1).sin() + (i / w) as f32 * 0.25).collect();
    let noise: Vec<f32> =
        (0..w * h).map(|i| ((i as u64 * 0x9e37_79b9) % 10_007) as f32 * 1.0e-3 + 0.123_456_7).collect();
    let path = dir.path().join("blocks.exr");
    dasr_render::output::write_exr_channels(
        &path,
        w,
        h,
        vec![("R".into(), noise.clone()), ("Y".into(), smooth.clone())],
    )
    .unwrap();
    let out = Command::new("python3").arg(script).arg(&path).output().unwrap();
    let out = String::from_utf8(out.stdout).unwrap();
    for (name, v) in [("R", &noise), ("Y", &smooth)] {
        let line: Vec<&str> =
            out.lines().find(|l| l.starts_with(&format!("{name} "))).expect(&out).split(' ').collect();
        let (min, max) = v.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert_eq!(line[2].parse::<f32>().unwrap(), min, "min of {name} as read by OpenEXR: {out}");
        assert_eq!(line[3].parse::<f32>().unwrap(), max, "max of {name} as read by OpenEXR: {out}");
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        let got: f64 = line[1].parse().unwrap();
        assert!((got - mean).abs() <= 1e-7 * mean.abs(), "mean of {name}: {got} vs {mean}");
        assert_eq!(line[4], "96x70");
    }
}

/// The streamed writer (every sample computed as its block is compressed, dasr's own ZIP
/// blocks) decodes, by exr's reader, to exactly the samples of a file exr's image-level
/// writer writes from owned planes, with the same header: over several blocks of scan lines
/// and a partial last one. Its bytes are the same on one thread and on several.
#[test]
fn a_streamed_exr_decodes_as_one_written_from_owned_planes_on_any_thread_count() {
    use exr::prelude::*;
    let dir = temp_dir("streamed");
    let (w, h) = (13u32, 37u32);
    let mut b = RenderBuffers::new(w, h);
    for i in 0..b.len() {
        let n = (i % 5) as u32;
        let c = Vec3::new(i as f32 * 0.37, (i as f32).sin().abs() * 40.0, 0.5);
        b.spp[i] = n;
        b.color_sum[i] = c * n as f32;
        b.color_sq_sum[i] = (c * c + Vec3::splat(0.3)) * n as f32;
        b.albedo_sum[i] = Vec3::new(0.1, 0.2, (i % 7) as f32 * 0.1) * n as f32;
        b.normal_sum[i] = Vec3::new(0.0, 1.0, (i % 3) as f32 - 1.0) * n as f32;
        b.emission_sum[i] = Vec3::splat((i % 11) as f32) * n as f32;
        b.depth_sum[i] = (1.0 + i as f32 * 0.01) * n as f32;
        b.visibility_sum[i] = 0.5 * n as f32;
    }
    let streamed = dir.path().join("streamed.exr");
    write_exr(&streamed, &b).unwrap();

    let split = |v: Vec<Vec3>| [0, 1, 2].map(|c| v.iter().map(|p| p[c]).collect::<Vec<f32>>());
    let mut planes: Vec<(&str, Vec<f32>)> = Vec::new();
    for (names, v) in [
        (["R", "G", "B"], b.mean_color()),
        (["albedo.R", "albedo.G", "albedo.B"], b.mean_albedo()),
        (["normal.X", "normal.Y", "normal.Z"], b.mean_normal()),
        (["variance.R", "variance.G", "variance.B"], b.color_variance()),
        (["emission.R", "emission.G", "emission.B"], b.mean_emission()),
    ] {
        planes.extend(names.into_iter().zip(split(v)));
    }
    planes.push(("depth.Z", b.mean_depth()));
    planes.push(("visibility.Y", b.mean_visibility()));
    planes.push(("spp", b.spp.iter().map(|&n| n as f32).collect()));
    let list: SmallVec<[AnyChannel<FlatSamples>; 4]> =
        planes.into_iter().map(|(name, data)| AnyChannel::new(name, FlatSamples::F32(data))).collect();
    let layer = Layer::new(
        (w as usize, h as usize),
        LayerAttributes::named("dasr"),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(list),
    );
    let owned = dir.path().join("owned.exr");
    Image::from_layer(layer).write().to_file(&owned).unwrap();
    let (ours, theirs) = (read_exr(&streamed).unwrap(), read_exr(&owned).unwrap());
    assert_eq!((ours.width, ours.height), (theirs.width, theirs.height));
    let mut names: Vec<String> = theirs.channels.keys().cloned().collect();
    names.sort();
    assert_eq!(names, EXR_CHANNELS);
    for name in &names {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
        assert_eq!(bits(&ours.channels[name]), bits(&theirs.channels[name]), "channel {name}");
    }
    // the header: ZIP in blocks of 16 scan lines, as exr's writer says it
    let meta = |p: &std::path::Path| exr::meta::MetaData::read_from_file(p, true).unwrap();
    let (m_ours, m_theirs) = (meta(&streamed), meta(&owned));
    assert_eq!(m_ours.headers[0].compression, Compression::ZIP16);
    assert_eq!(m_ours.headers[0].channels, m_theirs.headers[0].channels);
    assert_eq!(m_ours.headers[0].layer_size, m_theirs.headers[0].layer_size);
    // the same bytes on one thread as on four
    let on = |threads: usize, name: &str| {
        let p = dir.path().join(name);
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| write_exr(&p, &b)).unwrap();
        std::fs::read(p).unwrap()
    };
    assert_eq!(on(1, "one.exr"), on(4, "four.exr"));
    assert_eq!(on(1, "one.exr"), std::fs::read(&streamed).unwrap());
}

/// A block that deflate cannot shrink (random bits) is stored as it is, as OpenEXR stores
/// it, and reads back; a compressible one shrinks. Both decode by exr's reader.
#[test]
fn an_incompressible_block_is_stored_raw_and_reads_back() {
    use dasr_render::output::{write_exr_channels, zip_block};
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let raw: Vec<u8> = (0..4096).map(|_| next() as u8).collect();
    assert_eq!(zip_block(raw.clone()).unwrap(), raw, "random bytes are stored as they are");
    assert!(zip_block(vec![7u8; 4096]).unwrap().len() < 100, "a constant block shrinks");
    let dir = temp_dir("incompressible");
    let (w, h) = (64u32, 40u32);
    // random finite floats: random mantissa and sign, exponents of moderate values
    let noise: Vec<f32> = (0..w * h)
        .map(|_| {
            let r = next();
            f32::from_bits(((r as u32) & 0x807f_ffff) | (((r >> 40) as u32 % 60 + 100) << 23))
        })
        .collect();
    let smooth: Vec<f32> = (0..w * h).map(|i| (i / w) as f32 * 0.25).collect();
    let path = dir.path().join("mixed.exr");
    write_exr_channels(&path, w, h, vec![("R".into(), noise.clone()), ("Y".into(), smooth.clone())]).unwrap();
    let back = read_exr(&path).unwrap();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    assert_eq!(bits(&back.channels["R"]), bits(&noise));
    assert_eq!(bits(&back.channels["Y"]), bits(&smooth));
    let path = dir.path().join("noise.exr");
    write_exr_channels(&path, w, h, vec![("R".into(), noise.clone())]).unwrap();
    assert_eq!(bits(&read_exr(&path).unwrap().channels["R"]), bits(&noise));
}

#[test]
fn a_channel_named_twice_or_a_short_channel_is_an_error_naming_the_file() {
    use dasr_render::output::write_exr_channels;
    let dir = temp_dir("badchannels");
    let path = dir.path().join("bad.exr");
    let e = write_exr_channels(&path, 2, 2, vec![("R".into(), vec![0.0; 4]), ("R".into(), vec![1.0; 4])])
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.exr") && e.contains("'R' is given twice"), "{e}");
    let e = write_exr_channels(&path, 2, 2, vec![("G".into(), vec![0.0; 3])]).unwrap_err().to_string();
    assert!(e.contains("bad.exr") && e.contains("'G' has 3 samples, expected 4"), "{e}");
    assert!(!path.exists());
}
