//! `PowerOfTwoRenders`: one view rendered at 2^0 … 2^K spp, A alternatives
//! (independent seeds) per level, plus a high-spp reference, and its on-disk
//! form.
//!
//! On disk a view is a directory: one `.plane` file per image and a
//! `manifest.json` written *last*. Each `.plane` file is
//!
//! ```text
//! magic  b"DASRPLN1"           8 bytes
//! width, height, channels, spp  4 x u32 little-endian
//! data                          channels * width * height f32 little-endian (planar)
//! crc32                         u32 little-endian, of everything before it
//! ```
//!
//! Colour stays f32 (fireflies exceed f16's 65504). Every file is written to a
//! temporary name and renamed; the manifest records each file's size and
//! CRC-32, so a view is complete exactly when its manifest exists and every
//! file matches it. Loading verifies all of it, and any damage is an error
//! (the dataset builder then re-renders the view).

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Result, SimulatorError};
use crate::planar::{PlanarImage, CHANNELS, EMISSION_CHANNELS};

const MAGIC: &[u8; 8] = b"DASRPLN1";
const HEADER: usize = 8 + 16;
/// Version of the on-disk layout; part of every manifest.
pub const FORMAT_VERSION: u32 = 1;

/// How many levels and alternatives a store holds, and the reference's spp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoreLayout {
    /// Number of power-of-two levels (K + 1): level i has 2^i spp.
    pub levels: u32,
    /// Independent renders per level (A).
    pub alternatives: u32,
    /// Samples per pixel of the ground-truth reference.
    pub reference_spp: u32,
}

impl Default for StoreLayout {
    /// Levels 1..32 spp (any count up to 63), 2 alternatives, 1024-spp reference.
    fn default() -> Self {
        StoreLayout { levels: 6, alternatives: 2, reference_spp: 1024 }
    }
}

impl StoreLayout {
    /// Largest count composable from one alternative per level: 2^levels − 1.
    pub fn capacity(&self) -> u32 {
        crate::combine::capacity(self.levels)
    }

    /// Samples per pixel rendered for one view, reference included.
    pub fn samples_per_view(&self) -> u64 {
        self.capacity() as u64 * self.alternatives as u64 + self.reference_spp as u64
    }
}

/// One stored image, as recorded in the manifest.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    /// File name inside the view directory.
    pub name: String,
    /// Level (None for the reference).
    pub level: Option<u32>,
    /// Alternative index within the level (0 for the reference).
    pub alternative: u32,
    /// Samples per pixel of this image.
    pub spp: u32,
    /// Render seed of this image.
    pub seed: u64,
    /// Size in bytes.
    pub bytes: u64,
    /// CRC-32 of the whole file but its last 4 bytes.
    pub crc32: u32,
}

/// Everything known about one stored view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewManifest {
    /// [`FORMAT_VERSION`] when written.
    pub format_version: u32,
    /// Identifies the view, e.g. `train/proc-00012` or `showcase/library`.
    pub view: String,
    /// Key of the configuration that produced it (scene generator, renderer
    /// version, settings); views of different keys are never mixed.
    pub config_key: String,
    /// [`dasr_render::RENDERER_VERSION`] of the renderer that wrote it.
    #[serde(default)]
    pub renderer_version: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Levels, alternatives and reference spp.
    pub layout: StoreLayout,
    /// The images, levels first (level-major, then alternative), reference last.
    pub files: Vec<FileEntry>,
    /// Wall-clock seconds spent rendering the view.
    pub render_seconds: f64,
    /// Samples that came out NaN/Inf and were dropped by the renderer.
    pub invalid_samples: u64,
    /// Whether every render's directly seen emission is stored too (`*.emission`, listed after
    /// the reference in the same order). Views written before it was stored have none, and
    /// are complete without it.
    #[serde(default)]
    pub emission: bool,
}

/// Each render's directly seen emission ([`EMISSION_CHANNELS`] planes), in the layout of the
/// renders themselves, for a denoiser that keeps the emission out of what it filters.
#[derive(Clone, Debug)]
pub struct StoredEmission {
    /// `levels[i][a]`: the emission of the 2^i-spp render of alternative a.
    pub levels: Vec<Vec<PlanarImage>>,
    /// The reference's.
    pub reference: PlanarImage,
}

/// A view's power-of-two renders and reference, in memory.
#[derive(Clone, Debug)]
pub struct PowerOfTwoRenders {
    /// The manifest (file entries filled in when saved or loaded).
    pub manifest: ViewManifest,
    /// `levels[i][a]`: the 2^i-spp render of alternative a.
    pub levels: Vec<Vec<PlanarImage>>,
    /// The ground truth.
    pub reference: PlanarImage,
    /// Every render's directly seen emission, when the view stores it.
    pub emission: Option<StoredEmission>,
}

fn plane_name(level: Option<u32>, alternative: u32) -> String {
    match level {
        Some(l) => format!("level{l:02}-alt{alternative}.plane"),
        None => "reference.plane".to_string(),
    }
}

fn emission_name(level: Option<u32>, alternative: u32) -> String {
    plane_name(level, alternative).replace(".plane", ".emission")
}

/// A `.plane` file's bytes: header, the image's values, CRC-32 of everything before it.
pub(crate) fn encode_plane(img: &PlanarImage, spp: u32) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(HEADER + img.data.len() * 4 + 4);
    bytes.extend_from_slice(MAGIC);
    for v in [img.width, img.height, img.channels() as u32, spp] {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    for v in &img.data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes
}

fn corrupt(path: &Path, message: impl Into<String>) -> SimulatorError {
    SimulatorError::Corrupt { path: path.to_path_buf(), message: message.into() }
}

/// Decodes and verifies a `.plane` file against its manifest entry.
pub(crate) fn decode_plane(
    path: &Path,
    bytes: &[u8],
    entry: &FileEntry,
    width: u32,
    height: u32,
) -> Result<PlanarImage> {
    decode_planes(path, bytes, entry, width, height, CHANNELS)
}

/// Decodes and verifies a file of `channels` planes (a `.plane` or a `.emission`).
fn decode_planes(
    path: &Path,
    bytes: &[u8],
    entry: &FileEntry,
    width: u32,
    height: u32,
    channels: usize,
) -> Result<PlanarImage> {
    if bytes.len() as u64 != entry.bytes {
        return Err(corrupt(path, format!("{} bytes, the manifest says {}", bytes.len(), entry.bytes)));
    }
    if bytes.len() < HEADER + 4 || &bytes[..8] != MAGIC {
        return Err(corrupt(path, "not a dasr plane file (bad magic or too short)"));
    }
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    let crc = u32::from_le_bytes(tail.try_into().expect("4 bytes"));
    let actual = crc32fast::hash(body);
    if crc != actual || crc != entry.crc32 {
        return Err(corrupt(path, format!("CRC-32 {actual:08x}, file says {crc:08x}, manifest {:08x}", entry.crc32)));
    }
    let u = |i: usize| u32::from_le_bytes(body[8 + 4 * i..12 + 4 * i].try_into().expect("4 bytes"));
    let (w, h, c, spp) = (u(0), u(1), u(2), u(3));
    if (w, h, c as usize, spp) != (width, height, channels, entry.spp) {
        return Err(corrupt(
            path,
            format!("header says {w}x{h}x{c} at {spp} spp, expected {width}x{height}x{channels} at {}", entry.spp),
        ));
    }
    let n = channels * w as usize * h as usize;
    if body.len() != HEADER + 4 * n {
        return Err(corrupt(path, format!("{} data bytes for {n} values", body.len() - HEADER)));
    }
    let data = body[HEADER..].chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes"))).collect();
    Ok(PlanarImage { width: w, height: h, data })
}

/// Writes `bytes` to `path` atomically ([`dasr_io::write_atomically`]: a temporary file,
/// flushed, renamed over `path`).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    dasr_io::write_atomically(path, bytes).map_err(|e| SimulatorError::io(e.path, e.source))
}

impl PowerOfTwoRenders {
    /// Samples per pixel at `level`.
    pub fn level_spp(level: u32) -> u32 {
        1 << level
    }

    /// The stored `spp`-sample render of alternative `alternative` (a real render, not a
    /// composition); `None` if `spp` is not a power of two or the store has no such render.
    pub fn uniform_render(&self, spp: u32, alternative: usize) -> Option<&PlanarImage> {
        if !spp.is_power_of_two() {
            return None;
        }
        self.levels.get(spp.trailing_zeros() as usize)?.get(alternative)
    }

    /// Checks shapes against the layout and every value for NaN/Inf.
    pub fn validate(&self) -> Result<()> {
        let m = &self.manifest;
        if self.levels.len() != m.layout.levels as usize
            || self.levels.iter().any(|l| l.len() != m.layout.alternatives as usize)
        {
            return Err(SimulatorError::Shape(format!(
                "view '{}': expected {} levels of {} alternatives",
                m.view, m.layout.levels, m.layout.alternatives
            )));
        }
        for (i, level) in self.levels.iter().enumerate() {
            for (a, img) in level.iter().enumerate() {
                if (img.width, img.height) != (m.width, m.height) {
                    return Err(SimulatorError::Shape(format!(
                        "view '{}': level {i} alternative {a} is {}x{}",
                        m.view, img.width, img.height
                    )));
                }
                img.check_finite(&m.view, &format!("level {i} alternative {a}"))?;
            }
        }
        if (self.reference.width, self.reference.height) != (m.width, m.height) {
            return Err(SimulatorError::Shape(format!("view '{}': reference has the wrong size", m.view)));
        }
        self.reference.check_finite(&m.view, "reference")?;
        if m.emission != self.emission.is_some() {
            return Err(SimulatorError::Shape(format!(
                "view '{}': the manifest says emission {}, the store {} it",
                m.view,
                m.emission,
                if self.emission.is_some() { "holds" } else { "lacks" }
            )));
        }
        if let Some(e) = &self.emission {
            let shapes_fit = e.levels.len() == self.levels.len()
                && e.levels.iter().zip(&self.levels).all(|(el, l)| el.len() == l.len())
                && e.levels.iter().flatten().chain([&e.reference]).all(|img| {
                    (img.width, img.height, img.data.len()) == (m.width, m.height, EMISSION_CHANNELS * img.pixels())
                });
            if !shapes_fit {
                return Err(SimulatorError::Shape(format!(
                    "view '{}': the emission images do not fit the renders",
                    m.view
                )));
            }
            for (i, level) in e.levels.iter().enumerate() {
                for (a, img) in level.iter().enumerate() {
                    img.check_finite(&m.view, &format!("emission of level {i} alternative {a}"))?;
                }
            }
            e.reference.check_finite(&m.view, "emission of the reference")?;
        }
        Ok(())
    }

    /// The emission of the stored `spp`-sample render of alternative `alternative`, when
    /// the view stores emission.
    pub fn uniform_emission(&self, spp: u32, alternative: usize) -> Option<&PlanarImage> {
        if !spp.is_power_of_two() {
            return None;
        }
        self.emission.as_ref()?.levels.get(spp.trailing_zeros() as usize)?.get(alternative)
    }

    /// Writes the view into `dir` (created if needed): images first, the
    /// manifest last, each atomically. Fills in the manifest's file entries.
    pub fn save(&mut self, dir: &Path) -> Result<()> {
        self.validate()?;
        fs::create_dir_all(dir).map_err(|e| SimulatorError::io(dir, e))?;
        let renders = self.levels.iter().map(Vec::len).sum::<usize>() + 1;
        let seeds: Vec<u64> = self.manifest.files.iter().map(|f| f.seed).collect();
        let mut files = Vec::new();
        let mut put = |img: &PlanarImage, level: Option<u32>, alternative: u32, spp: u32| -> Result<()> {
            let name =
                if files.len() < renders { plane_name(level, alternative) } else { emission_name(level, alternative) };
            let bytes = encode_plane(img, spp);
            write_atomically(&dir.join(&name), &bytes)?;
            let crc32 = u32::from_le_bytes(bytes[bytes.len() - 4..].try_into().expect("4 bytes"));
            // an emission file records its render's seed
            let seed = seeds.get(files.len() % renders).copied().unwrap_or(0);
            files.push(FileEntry { name, level, alternative, spp, seed, bytes: bytes.len() as u64, crc32 });
            Ok(())
        };
        for (i, level) in self.levels.iter().enumerate() {
            for (a, img) in level.iter().enumerate() {
                put(img, Some(i as u32), a as u32, Self::level_spp(i as u32))?;
            }
        }
        put(&self.reference, None, 0, self.manifest.layout.reference_spp)?;
        if let Some(e) = &self.emission {
            for (i, level) in e.levels.iter().enumerate() {
                for (a, img) in level.iter().enumerate() {
                    put(img, Some(i as u32), a as u32, Self::level_spp(i as u32))?;
                }
            }
            put(&e.reference, None, 0, self.manifest.layout.reference_spp)?;
        }
        self.manifest.emission = self.emission.is_some();
        self.manifest.files = files;
        self.manifest.format_version = FORMAT_VERSION;
        let json = serde_json::to_vec_pretty(&self.manifest).expect("manifest serialises");
        write_atomically(&manifest_path(dir), &json)
    }

    /// Reads the manifest of a stored view, if it is there and parses.
    pub fn read_manifest(dir: &Path) -> Result<ViewManifest> {
        let path = manifest_path(dir);
        let bytes = fs::read(&path).map_err(|e| SimulatorError::io(&path, e))?;
        let manifest: ViewManifest =
            serde_json::from_slice(&bytes).map_err(|e| corrupt(&path, format!("manifest does not parse: {e}")))?;
        if manifest.format_version != FORMAT_VERSION {
            return Err(corrupt(
                &path,
                format!("format version {}, expected {FORMAT_VERSION}", manifest.format_version),
            ));
        }
        Ok(manifest)
    }

    /// Loads and fully verifies a stored view (sizes, CRCs, shapes, finiteness).
    pub fn load(dir: &Path) -> Result<Self> {
        let manifest = Self::read_manifest(dir)?;
        let layout = manifest.layout;
        let renders = layout.levels as usize * layout.alternatives as usize + 1;
        let expected = if manifest.emission { 2 * renders } else { renders };
        if manifest.files.len() != expected {
            return Err(corrupt(
                &manifest_path(dir),
                format!("{} files listed, expected {expected}", manifest.files.len()),
            ));
        }
        // the renders, then (when stored) their emission, in the same order
        let read = |entries: &[FileEntry], channels: usize| -> Result<(Vec<Vec<PlanarImage>>, PlanarImage)> {
            let mut levels: Vec<Vec<PlanarImage>> = (0..layout.levels).map(|_| Vec::new()).collect();
            let mut reference = None;
            for entry in entries {
                let path = dir.join(&entry.name);
                let bytes = fs::read(&path).map_err(|e| SimulatorError::io(&path, e))?;
                let img = decode_planes(&path, &bytes, entry, manifest.width, manifest.height, channels)?;
                match entry.level {
                    Some(l) if (l as usize) < levels.len() && entry.spp == Self::level_spp(l) => {
                        levels[l as usize].push(img)
                    }
                    None if entry.spp == layout.reference_spp => reference = Some(img),
                    _ => return Err(corrupt(&path, format!("entry {entry:?} does not fit the layout {layout:?}"))),
                }
            }
            let reference = reference.ok_or_else(|| corrupt(&manifest_path(dir), "no reference image listed"))?;
            Ok((levels, reference))
        };
        let (levels, reference) = read(&manifest.files[..renders], CHANNELS)?;
        let emission = if manifest.emission {
            let (levels, reference) = read(&manifest.files[renders..], EMISSION_CHANNELS)?;
            Some(StoredEmission { levels, reference })
        } else {
            None
        };
        let renders = PowerOfTwoRenders { manifest, levels, reference, emission };
        renders.validate()?;
        Ok(renders)
    }

    /// True when `dir` holds a complete, undamaged view of `config_key`.
    pub fn is_complete(dir: &Path, config_key: &str) -> bool {
        match Self::read_manifest(dir) {
            Ok(m) if m.config_key == config_key => m.files.iter().all(|f| {
                fs::read(dir.join(&f.name))
                    .map(|b| b.len() as u64 == f.bytes && b.len() >= 4 && crc32fast::hash(&b[..b.len() - 4]) == f.crc32)
                    .unwrap_or(false)
            }),
            _ => false,
        }
    }
}

/// The manifest's path inside a view directory.
pub fn manifest_path(dir: &Path) -> PathBuf {
    dir.join("manifest.json")
}
