//! The embedding example renders the Cornell box adaptively and writes its image.

#[test]
fn the_embedding_example_renders_adaptively() {
    let out = std::env::temp_dir().join(format!("embed-dasr-{}.exr", std::process::id()));
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_embed-dasr")).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(text.contains("1 + 3 spp, map 0.."), "{text}");
    assert!(std::fs::metadata(&out).unwrap().len() > 128 * 128 * 3 * 2, "an RGB image of 128 x 128");
    std::fs::remove_file(&out).unwrap();
    // Without arguments it says how to call it.
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_embed-dasr")).output().unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("usage: embed-dasr OUT.exr"));
}
