//! Brings weight files up to the current format (`dasr_nn::weights::FORMAT`): each file is
//! verified as it stands, then rewritten atomically with the same tensors, its metadata, its
//! network role when `--role` is given (the file stem, for a models directory) and the
//! checksum over data and metadata. Prints `file old-checksum new-checksum` per file.
//!
//! cargo run --release -p dasr-nn --example upgrade_weights -- [--role] FILE.safetensors...

use std::path::Path;

use dasr_nn::weights::{rewrite_metadata, stored_checksum, FORMAT, NETWORK_KEY};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut role = false;
    let mut files = Vec::new();
    for a in std::env::args().skip(1) {
        if a == "--role" {
            role = true;
        } else {
            files.push(a);
        }
    }
    for f in files {
        let path = Path::new(&f);
        let old = stored_checksum(path)?;
        let bytes = std::fs::read(path)?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let set: Vec<(&str, &str)> = if role { vec![(NETWORK_KEY, stem.as_str())] } else { vec![] };
        let out = rewrite_metadata(&bytes, FORMAT, &set).map_err(|m| format!("{f}: {m}"))?;
        dasr_io::write_atomically(path, &out).map_err(|e| format!("{f}: {e}"))?;
        println!("{f} {old} {}", stored_checksum(path)?);
    }
    Ok(())
}
