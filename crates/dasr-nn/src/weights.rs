//! Weight files: safetensors with one tensor per conv weight (`enc0.conv0.weight`, OIHW f32)
//! and bias (`enc0.conv0.bias`), loadable in PyTorch with the safetensors package, plus
//! string metadata: format, architecture, channels, widths, activation, normalisation
//! statistics, the training configuration (JSON) and a checksum of the tensor data
//! ([`CHECKSUM_KEY`], see [`tensor_checksum`]) that every load verifies. Writes go to a
//! temporary file that is then renamed, so a reader never sees half a file.

use std::collections::HashMap;
use std::path::Path;

use dfdx::prelude::*;

use crate::architecture::{input_parts, kernel_layers, layers_with_widths, Architecture, LEVELS};
use crate::error::{NnError, Result};
use crate::kernel_prediction::KernelOutput;
use crate::networks::{Denoiser, SamplingMapNetwork};
use crate::preprocess::InputNormalisation;
use crate::unet::UNet;

/// Value of the `format` metadata key of the files this version writes. Their
/// [`CHECKSUM_KEY`] is mandatory and of the [`FULL_CHECKSUM_SCHEME`]: it covers every
/// metadata value (architecture, widths, normalisation, ...) and every tensor.
pub const FORMAT: &str = "dasr-nn/2";

/// The `format` of files written before the checksum covered the metadata: they still load
/// when their tensor-only checksum ([`tensor_checksum`]) matches, with a warning that their
/// metadata is unprotected. Such a file without any checksum is refused.
pub const LEGACY_FORMAT: &str = "dasr-nn/1";

/// Metadata key of the checksum. Its value names its scheme: `crc32-v2:1a2b3c4d`
/// ([`file_checksum`], everything) in the files this version writes, `crc32:1a2b3c4d`
/// ([`tensor_checksum`], tensor data only) in [`LEGACY_FORMAT`] files. A missing key is an
/// error for every format, so renaming it cannot downgrade the check; a `crc32-v2` value is
/// verified whatever the `format` says, and covers the `format` value itself, so editing the
/// format tag cannot downgrade it either.
pub const CHECKSUM_KEY: &str = "checksum";

/// Prefix (scheme name) of the checksum of [`file_checksum`].
pub const FULL_CHECKSUM_SCHEME: &str = "crc32-v2";

/// Prefix (scheme name) of the legacy tensor-only checksum of [`tensor_checksum`].
pub const TENSOR_CHECKSUM_SCHEME: &str = "crc32";

/// Metadata key of a weight file's network role (`sampling-map`, `denoiser-ours`, ...),
/// written when a run's networks are exported under the names the evaluation reads (see
/// [`verify_against_manifest`]); files in a run directory have none.
pub const NETWORK_KEY: &str = "network";

/// The checksum of a safetensors file's tensor data: CRC-32 of every tensor's raw bytes,
/// concatenated in the order of the tensor names (independent of their order in the file),
/// written `crc32:` and eight lower-case hex digits. In Python:
/// `"crc32:%08x" % zlib.crc32(b"".join(t[n].tobytes() for n in sorted(t)))`.
/// The legacy scheme: [`file_checksum`] is what this version writes.
pub fn tensor_checksum<'a>(tensors: impl IntoIterator<Item = (&'a str, &'a [u8])>) -> String {
    let mut tensors: Vec<(&str, &[u8])> = tensors.into_iter().collect();
    tensors.sort_by_key(|(name, _)| *name);
    let mut h = crc32fast::Hasher::new();
    for (_, data) in tensors {
        h.update(data);
    }
    format!("{TENSOR_CHECKSUM_SCHEME}:{:08x}", h.finalize())
}

/// One tensor as [`file_checksum`] sees it: name, dtype (as safetensors spells it, `F32`),
/// shape and raw little-endian data.
pub type ChecksumTensor<'a> = (&'a str, String, Vec<usize>, &'a [u8]);

/// The checksum of everything in a safetensors file that a reader interprets: CRC-32 over,
/// first, every metadata entry except [`CHECKSUM_KEY`] in key order, then every tensor in
/// name order, each field preceded by its length as a little-endian u64 (a metadata entry:
/// key, value; a tensor: name, dtype, the shape's dimensions as u64s, data), so no two
/// different files share a byte stream. Written `crc32-v2:` and eight lower-case hex
/// digits. Header whitespace and the order of keys in the file are not covered: they change
/// nothing a reader sees.
pub fn file_checksum<'a>(
    meta: &HashMap<String, String>,
    tensors: impl IntoIterator<Item = ChecksumTensor<'a>>,
) -> String {
    let mut h = crc32fast::Hasher::new();
    let mut field = |b: &[u8]| {
        h.update(&(b.len() as u64).to_le_bytes());
        h.update(b);
    };
    let mut keys: Vec<&String> = meta.keys().filter(|k| k.as_str() != CHECKSUM_KEY).collect();
    keys.sort();
    field(&(keys.len() as u64).to_le_bytes());
    for k in keys {
        field(k.as_bytes());
        field(meta[k].as_bytes());
    }
    let mut tensors: Vec<ChecksumTensor<'a>> = tensors.into_iter().collect();
    tensors.sort_by(|a, b| a.0.cmp(b.0));
    for (name, dtype, shape, data) in tensors {
        field(name.as_bytes());
        field(dtype.as_bytes());
        let dims: Vec<u8> = shape.iter().flat_map(|&d| (d as u64).to_le_bytes()).collect();
        field(&dims);
        field(data);
    }
    format!("{FULL_CHECKSUM_SCHEME}:{:08x}", h.finalize())
}

/// The [`file_checksum`] of a parsed safetensors file with metadata `meta`.
pub fn file_checksum_of(meta: &HashMap<String, String>, st: &::safetensors::SafeTensors<'_>) -> String {
    file_checksum(
        meta,
        st.iter().map(|(name, view)| (name, format!("{:?}", view.dtype()), view.shape().to_vec(), view.data())),
    )
}

/// Why a file's checksum does not vouch for it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ChecksumError {
    /// No [`CHECKSUM_KEY`] in the metadata.
    Missing,
    /// The stored checksum does not match the content as read: the file is damaged or edited.
    Mismatch {
        /// The checksum stored in the metadata.
        expected: String,
        /// The checksum of the content as read.
        found: String,
    },
    /// A tensor-only (legacy) checksum in a file whose format requires the full one.
    LegacyScheme {
        /// The stored value.
        found: String,
        /// The file's `format`.
        format: String,
    },
    /// A checksum value of no known scheme.
    UnknownScheme(String),
}

impl std::fmt::Display for ChecksumError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ChecksumError::Missing => write!(
                f,
                "no `{CHECKSUM_KEY}` metadata: its content cannot be verified (every file this project writes has one)"
            ),
            ChecksumError::Mismatch { expected, found } => {
                write!(f, "damaged or edited: checksum expected {expected}, found {found}")
            }
            ChecksumError::LegacyScheme { found, format } => write!(
                f,
                "`{CHECKSUM_KEY}` is `{found}` (tensor data only), but format `{format}` requires `{FULL_CHECKSUM_SCHEME}:` (data and metadata)"
            ),
            ChecksumError::UnknownScheme(v) => write!(
                f,
                "`{CHECKSUM_KEY}` is `{v}`, expected `{FULL_CHECKSUM_SCHEME}:` or `{TENSOR_CHECKSUM_SCHEME}:` and 8 hex digits"
            ),
        }
    }
}

impl std::error::Error for ChecksumError {}

/// Checks the content of `st` (read from `path`) against the checksum in its string
/// metadata `meta`. A `crc32-v2:` value is verified over everything ([`file_checksum`]); a
/// tensor-only `crc32:` value only when `legacy_allowed` (the file's format predates the
/// full checksum), with a warning naming `path` that its metadata is not covered. A missing
/// checksum is always an error.
pub fn verify_checksum(
    path: &Path,
    meta: &HashMap<String, String>,
    st: &::safetensors::SafeTensors<'_>,
    legacy_allowed: bool,
) -> std::result::Result<(), ChecksumError> {
    let Some(expected) = meta.get(CHECKSUM_KEY) else {
        return Err(ChecksumError::Missing);
    };
    let found = if expected.starts_with(&format!("{FULL_CHECKSUM_SCHEME}:")) {
        file_checksum_of(meta, st)
    } else if expected.starts_with(&format!("{TENSOR_CHECKSUM_SCHEME}:")) {
        if !legacy_allowed {
            return Err(ChecksumError::LegacyScheme {
                found: expected.clone(),
                format: meta.get("format").cloned().unwrap_or_default(),
            });
        }
        tracing::warn!(
            "{}: written by an older version; its checksum covers the tensor data only, not the metadata (normalisation, architecture)",
            path.display()
        );
        tensor_checksum(st.iter().map(|(name, view)| (name, view.data())))
    } else {
        return Err(ChecksumError::UnknownScheme(expected.clone()));
    };
    if *expected == found {
        Ok(())
    } else {
        Err(ChecksumError::Mismatch { expected: expected.clone(), found })
    }
}

/// `bytes` (a safetensors file) with the metadata entries of `set` added or replaced, the
/// format tag set to `format` and the full checksum recomputed; tensors unchanged, header
/// canonical ([`serialize_canonical`]). Used to bring a legacy file up to [`FORMAT`]
/// (`set` empty, `format` = [`FORMAT`]) and to record a network role at export.
pub fn rewrite_metadata(bytes: &[u8], format: &str, set: &[(&str, &str)]) -> std::result::Result<Vec<u8>, String> {
    let st = ::safetensors::SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
    let (_, header) = ::safetensors::SafeTensors::read_metadata(bytes).map_err(|e| e.to_string())?;
    let mut meta = header.metadata().clone().unwrap_or_default();
    meta.insert("format".into(), format.into());
    for (k, v) in set {
        meta.insert((*k).into(), (*v).into());
    }
    meta.remove(CHECKSUM_KEY);
    let sum = file_checksum_of(&meta, &st);
    meta.insert(CHECKSUM_KEY.into(), sum);
    let views: Vec<(String, ::safetensors::tensor::TensorView<'_>)> =
        st.tensors().into_iter().map(|(n, v)| (n, v)).collect();
    serialize_canonical(views, meta)
}

/// The checksum a weight file stores ([`CHECKSUM_KEY`]), after verifying the file: what a
/// manifest written beside it must record.
pub fn stored_checksum(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| NnError::Io { path: path.into(), source: e })?;
    let (_, meta) = open_checked(path, &bytes)?;
    Ok(meta.get(CHECKSUM_KEY).cloned().unwrap_or_default())
}

/// Checks that the weight file `path` is the one its manifest describes: the manifest
/// records `expected_checksum` (its `checksum`) and `expected_network` (its `network`, the
/// role such as `denoiser-ours`). The file must verify against its own checksum, that
/// checksum must equal the manifest's (a file copied over another, or a manifest of another
/// network, is refused), its name must be `<expected_network>.safetensors` and, when it
/// records a role ([`NETWORK_KEY`]), that role must be `expected_network`. Each error
/// names the file and both values.
pub fn verify_against_manifest(path: &Path, expected_checksum: &str, expected_network: &str) -> Result<()> {
    let mismatch = |m: String| NnError::Mismatch { path: path.into(), message: m };
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    if stem != expected_network {
        return Err(mismatch(format!(
            "its manifest describes network `{expected_network}`, but the file is named for `{stem}`"
        )));
    }
    let bytes = std::fs::read(path).map_err(|e| NnError::Io { path: path.into(), source: e })?;
    let (_, meta) = open_checked(path, &bytes)?;
    let stored = meta.get(CHECKSUM_KEY).cloned().unwrap_or_default();
    if stored != expected_checksum {
        return Err(mismatch(format!(
            "does not belong to its manifest: the manifest records checksum `{expected_checksum}`, the file holds `{stored}` \
             (another network's file copied over it, or a manifest of another file)"
        )));
    }
    if let Some(role) = meta.get(NETWORK_KEY) {
        if role != expected_network {
            return Err(mismatch(format!(
                "is network `{role}` (metadata `{NETWORK_KEY}`), its manifest describes `{expected_network}`"
            )));
        }
    }
    Ok(())
}

/// Everything in a weight file besides the tensors.
#[derive(Clone, Debug, PartialEq)]
pub struct WeightsMetadata {
    /// Architecture name (e.g. `paper-denoiser`).
    pub architecture: String,
    /// Input normalisation statistics.
    pub normalisation: InputNormalisation,
    /// The training configuration, free-form JSON.
    pub training: serde_json::Value,
}

/// Writes `unet`'s parameters and metadata to `path` atomically.
pub fn save_weights<A: Architecture>(
    path: &Path,
    unet: &UNet<A>,
    normalisation: &InputNormalisation,
    training: &serde_json::Value,
) -> Result<()> {
    let values = unet.params.as_vec();
    let layers = UNet::<A>::layers();
    let mut bufs: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for l in &layers {
        let w = &values[l.weight_offset..l.weight_offset + l.weight_len()];
        let b = &values[l.bias_offset..l.bias_offset + l.cout];
        bufs.push((
            format!("{}.weight", l.name),
            vec![l.cout, l.cin, 3, 3],
            w.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ));
        bufs.push((format!("{}.bias", l.name), vec![l.cout], b.iter().flat_map(|v| v.to_le_bytes()).collect()));
    }
    let views: Vec<(String, ::safetensors::tensor::TensorView)> = bufs
        .iter()
        .map(|(n, s, d)| {
            let v = ::safetensors::tensor::TensorView::new(::safetensors::Dtype::F32, s.clone(), d)
                .map_err(|e| NnError::Format { path: path.into(), message: e.to_string() })?;
            Ok((n.clone(), v))
        })
        .collect::<Result<_>>()?;
    let json = |v: &dyn erased::Json| v.to_json();
    let mut meta = HashMap::new();
    meta.insert("format".to_string(), FORMAT.to_string());
    meta.insert("architecture".to_string(), A::NAME.to_string());
    meta.insert("in_channels".to_string(), A::IN.to_string());
    meta.insert("out_channels".to_string(), A::OUT.to_string());
    meta.insert("widths".to_string(), json(&A::WIDTHS.to_vec()));
    meta.insert("activation".to_string(), json(&A::ACTIVATION));
    meta.insert("normalisation".to_string(), json(normalisation));
    meta.insert("training".to_string(), training.to_string());
    meta.insert(
        "layout".to_string(),
        "conv weights OIHW float32; NCHW activations; last conv `output` has no activation".to_string(),
    );
    let sum =
        file_checksum(&meta, bufs.iter().map(|(n, s, d)| (n.as_str(), "F32".to_string(), s.clone(), d.as_slice())));
    meta.insert(CHECKSUM_KEY.to_string(), sum);
    let bytes = serialize_canonical(views, meta).map_err(|message| NnError::Format { path: path.into(), message })?;
    dasr_io::write_atomically(path, &bytes).map_err(|e| NnError::Io { path: e.path, source: e.source })
}

/// `safetensors::serialize` with a reproducible header: the crate writes the metadata in
/// `HashMap` order, which changes from process to process, so the same networks would give
/// different bytes. The header is rewritten with every key sorted (same length, so the
/// data offsets stand; padded with spaces as the format allows if serde_json differs).
pub fn serialize_canonical<'a>(
    views: Vec<(String, ::safetensors::tensor::TensorView<'a>)>,
    meta: HashMap<String, String>,
) -> std::result::Result<Vec<u8>, String> {
    let bytes = ::safetensors::serialize(views, &Some(meta)).map_err(|e| e.to_string())?;
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("8-byte length")) as usize;
    let header: std::collections::BTreeMap<String, serde_json::Value> =
        serde_json::from_slice(&bytes[8..8 + n]).map_err(|e| e.to_string())?;
    let sorted: std::collections::BTreeMap<&String, serde_json::Value> = header
        .iter()
        .map(|(k, v)| {
            let v = match v.as_object() {
                Some(o) => serde_json::to_value(o.iter().collect::<std::collections::BTreeMap<_, _>>())
                    .expect("a JSON object re-serialises"),
                None => v.clone(),
            };
            (k, v)
        })
        .collect();
    let mut text = serde_json::to_vec(&sorted).map_err(|e| e.to_string())?;
    if text.len() > n {
        return Err(format!("canonical header is {} bytes, the crate's {n}", text.len()));
    }
    text.resize(n, b' ');
    let mut out = bytes;
    out[8..8 + n].copy_from_slice(&text);
    Ok(out)
}

mod erased {
    pub trait Json {
        fn to_json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_json(&self) -> String {
            serde_json::to_string(self).expect("plain data serialises")
        }
    }
}

/// A weight file's tensors and metadata, after checking its format tag and the checksum of
/// its tensor data.
fn open_checked<'a>(path: &Path, bytes: &'a [u8]) -> Result<(::safetensors::SafeTensors<'a>, HashMap<String, String>)> {
    let st = ::safetensors::SafeTensors::deserialize(bytes)
        .map_err(|e| NnError::Format { path: path.into(), message: e.to_string() })?;
    let (_, header) = ::safetensors::SafeTensors::read_metadata(bytes)
        .map_err(|e| NnError::Format { path: path.into(), message: e.to_string() })?;
    let meta = header.metadata().clone().unwrap_or_default();
    let mismatch = |m: String| NnError::Mismatch { path: path.into(), message: m };
    let legacy = match meta.get("format") {
        Some(f) if f == FORMAT => false,
        Some(f) if f == LEGACY_FORMAT => true,
        Some(f) => {
            return Err(mismatch(format!("metadata `format` is `{f}`, expected `{FORMAT}` (or `{LEGACY_FORMAT}`)")))
        }
        None => return Err(mismatch("metadata key `format` is missing".into())),
    };
    verify_checksum(path, &meta, &st, legacy).map_err(|e| match e {
        ChecksumError::Mismatch { expected, found } => NnError::Damaged { path: path.into(), expected, found },
        other => mismatch(other.to_string()),
    })?;
    Ok((st, meta))
}

/// The input statistics (validated) and the training record of a weight file's metadata.
fn normalisation_and_training(
    path: &Path,
    meta: &HashMap<String, String>,
) -> Result<(InputNormalisation, serde_json::Value)> {
    let mismatch = |m: String| NnError::Mismatch { path: path.into(), message: m };
    let get = |k: &str| meta.get(k).ok_or_else(|| mismatch(format!("metadata key `{k}` is missing")));
    let normalisation: InputNormalisation =
        serde_json::from_str(get("normalisation")?).map_err(|e| mismatch(format!("metadata `normalisation`: {e}")))?;
    normalisation.validate().map_err(|e| mismatch(e.to_string()))?;
    let training: serde_json::Value =
        serde_json::from_str(get("training")?).map_err(|e| mismatch(format!("metadata `training`: {e}")))?;
    Ok((normalisation, training))
}

/// Seed of the fresh channels a widening warm start adds.
const WIDENING_SEED: u64 = 0x0057_1DE5;

/// The initial blend logit of the scale a growing warm start adds below the file's coarsest
/// (`σ(−4)` = 0.018): near the file's output, yet open enough for the gradient to reach it.
pub const GROWN_BLEND_LOGIT: f32 = -4.0;

/// Starts architecture `A` from another architecture's weight file (a warm start): the
/// file's checksum is verified and every layer of `A` is read by name. A tensor of the same
/// shape is copied; a weight with more input channels in `A` than in the file (a new input
/// channel, such as the sample count) takes the file's channels first and zeros for the
/// rest, so the network computes what the file's did.
///
/// A file of the same kernels and outputs with narrower widths (its metadata `widths`, each
/// at most `A`'s) is *widened*: every old channel keeps its place within its part of the
/// layer's input (a decoder unit's upsampled half and skip half separately,
/// [`crate::architecture::input_parts`]) and its weights; the weights from every new channel
/// into an old one are zero, and the new channels' own weights are a fresh initialisation
/// (`UNet::new`'s He initialisation, with a fixed seed). The new channels therefore feed nothing the old ones
/// compute, and `A` starts computing exactly what the file's network did, while the gradient
/// reaches every new weight from the first step. Any other difference (a missing layer,
/// other kernels or outputs, fewer inputs or narrower widths in `A`) is an error naming the
/// file and the tensor.
///
/// A kernel-predicting file with fewer kernel scales than `A` (its heads `head0..head{n-1}`,
/// the same kernel size) is *grown*: the trunk and every head the file has are copied; the
/// head of the file's coarsest scale gains its blend logit, with zero weights and the bias
/// [`GROWN_BLEND_LOGIT`], and the new scales' heads keep a fresh initialisation. The grown
/// network starts as the file's plus `σ(GROWN_BLEND_LOGIT)` (1.8 %) of the step to the new
/// coarser scale, and learns how far to open it. Returns the network and the file's
/// metadata (its normalisation included).
pub fn warm_start_weights<A: Architecture>(path: &Path, dev: &Cpu) -> Result<(UNet<A>, WeightsMetadata)> {
    let bytes = std::fs::read(path).map_err(|e| NnError::Io { path: path.into(), source: e })?;
    let (st, meta) = open_checked(path, &bytes)?;
    let mismatch = |m: String| NnError::Mismatch { path: path.into(), message: m };
    let get = |k: &str| meta.get(k).ok_or_else(|| mismatch(format!("metadata key `{k}` is missing")));
    let (normalisation, training) = normalisation_and_training(path, &meta)?;
    let architecture = get("architecture")?.clone();
    let file_widths: Vec<usize> =
        serde_json::from_str(get("widths")?).map_err(|e| mismatch(format!("metadata `widths`: {e}")))?;
    let old_widths: [usize; LEVELS + 1] = file_widths
        .clone()
        .try_into()
        .map_err(|_| mismatch(format!("metadata `widths` is {file_widths:?}, expected {} values", LEVELS + 1)))?;
    if old_widths.iter().zip(A::WIDTHS).any(|(&o, n)| o == 0 || o > n) {
        return Err(mismatch(format!(
            "metadata `widths` is {file_widths:?}: `{}` ({:?}) can only start from widths between 1 and its own",
            A::NAME,
            A::WIDTHS
        )));
    }
    let widened = old_widths != A::WIDTHS;
    // a kernel-predicting file with fewer scales than A: its heads are the first ones
    let file_kernels = A::KERNELS.map(|k| {
        let scales = (0..k.scales).take_while(|j| st.tensor(&format!("head{j}.weight")).is_ok()).count();
        KernelOutput { scales: scales.max(1), ..k }
    });
    let grown = file_kernels != A::KERNELS;
    let old_layers = match file_kernels {
        Some(k) if grown => kernel_layers(A::IN, old_widths, k),
        _ => layers_with_widths::<A>(old_widths),
    };
    let (old_parts, new_parts) = (input_parts::<A>(old_widths), input_parts::<A>(A::WIDTHS));
    let mut values =
        if widened || grown { crate::unet::he_init::<A>(WIDENING_SEED) } else { vec![0.0f32; UNet::<A>::num_params()] };
    for (k, l) in UNet::<A>::layers().into_iter().enumerate() {
        let Some(old) = old_layers.get(k) else {
            // a head of a scale the file does not have: its fresh initialisation
            continue;
        };
        let read = |name: &str| -> Result<(Vec<usize>, Vec<f32>)> {
            let t = st.tensor(name).map_err(|_| {
                mismatch(format!("tensor `{name}` of `{}` is missing (the file is `{architecture}`)", A::NAME))
            })?;
            if t.dtype() != ::safetensors::Dtype::F32 {
                return Err(mismatch(format!("tensor `{name}` has dtype {:?}, expected F32", t.dtype())));
            }
            let v: Vec<f32> = t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(NnError::NonFinite { path: path.into(), tensor: name.into(), index: i });
            }
            Ok((t.shape().to_vec(), v))
        };
        let wname = format!("{}.weight", l.name);
        let (ws, w) = read(&wname)?;
        // only the network's input layer (the first) may gain input channels of its own
        let fits = ws.len() == 4
            && ws[0] == old.cout
            && ws[2..] == [3, 3]
            && (ws[1] == old.cin || (k == 0 && ws[1] < old.cin));
        if !fits {
            let inputs = if k == 0 { format!("{} or fewer", old.cin) } else { old.cin.to_string() };
            let widths = if widened { format!(" (widths {file_widths:?})") } else { String::new() };
            return Err(mismatch(format!(
                "tensor `{wname}` has shape {ws:?}; `{}`{widths} needs [{}, {inputs}, 3, 3]",
                A::NAME,
                old.cout
            )));
        }
        // where each of the file's input channels goes in A's layer
        let cin = ws[1];
        let mut to_new = Vec::with_capacity(cin);
        let (mut old_start, mut new_start) = (0, 0);
        for (&o, &n) in old_parts[k].iter().zip(&new_parts[k]) {
            to_new.extend((0..o).map(|i| new_start + i).take(cin.saturating_sub(old_start)));
            old_start += o;
            new_start += n;
        }
        for o in 0..old.cout {
            let dst = &mut values[l.weight_offset + o * l.cin * 9..][..l.cin * 9];
            dst.fill(0.0);
            for (i, &ni) in to_new.iter().enumerate() {
                dst[ni * 9..][..9].copy_from_slice(&w[(o * cin + i) * 9..][..9]);
            }
        }
        let bname = format!("{}.bias", l.name);
        let (bs, b) = read(&bname)?;
        if bs != [old.cout] {
            return Err(mismatch(format!("tensor `{bname}` has shape {bs:?}, expected [{}]", old.cout)));
        }
        values[l.bias_offset..l.bias_offset + old.cout].copy_from_slice(&b);
        // the file's coarsest head gains the blend logit towards the new scale
        for o in if grown && l.name.starts_with("head") { old.cout..l.cout } else { 0..0 } {
            values[l.weight_offset + o * l.cin * 9..][..l.cin * 9].fill(0.0);
            values[l.bias_offset + o] = GROWN_BLEND_LOGIT;
        }
    }
    let unet = UNet::from_params(dev, values)?;
    Ok((unet, WeightsMetadata { architecture, normalisation, training }))
}

/// Reads a weight file written by [`save_weights`] for architecture `A`, checking the
/// tensor-data checksum (a file without one loads with a warning), the architecture, every
/// tensor's name, dtype and shape, and that all values are finite.
pub fn load_weights<A: Architecture>(path: &Path, dev: &Cpu) -> Result<(UNet<A>, WeightsMetadata)> {
    let bytes = std::fs::read(path).map_err(|e| NnError::Io { path: path.into(), source: e })?;
    load_weights_from::<A>(path, &bytes, dev)
}

/// [`load_weights`] of the bytes of a file read from `path`.
fn load_weights_from<A: Architecture>(path: &Path, bytes: &[u8], dev: &Cpu) -> Result<(UNet<A>, WeightsMetadata)> {
    let (st, meta) = open_checked(path, bytes)?;
    let mismatch = |m: String| NnError::Mismatch { path: path.into(), message: m };
    let get = |k: &str| meta.get(k).ok_or_else(|| mismatch(format!("metadata key `{k}` is missing")));
    if get("architecture")? != A::NAME {
        return Err(mismatch(format!("metadata `architecture` is `{}`, expected `{}`", get("architecture")?, A::NAME)));
    }
    let widths: Vec<usize> =
        serde_json::from_str(get("widths")?).map_err(|e| mismatch(format!("metadata `widths`: {e}")))?;
    if widths != A::WIDTHS {
        return Err(mismatch(format!("metadata `widths` is {widths:?}, expected {:?}", A::WIDTHS)));
    }
    let (normalisation, training) = normalisation_and_training(path, &meta)?;

    let layers = UNet::<A>::layers();
    let expected: usize = 2 * layers.len();
    if st.len() != expected {
        let names: Vec<String> =
            layers.iter().flat_map(|l| [format!("{}.weight", l.name), format!("{}.bias", l.name)]).collect();
        let extra: Vec<String> = st.names().into_iter().filter(|n| !names.contains(n)).cloned().collect();
        return Err(mismatch(format!("holds {} tensors, expected {expected}; unexpected: {extra:?}", st.len())));
    }
    let mut values = vec![0.0f32; UNet::<A>::num_params()];
    for l in &layers {
        for (suffix, shape, off) in
            [("weight", vec![l.cout, l.cin, 3, 3], l.weight_offset), ("bias", vec![l.cout], l.bias_offset)]
        {
            let name = format!("{}.{suffix}", l.name);
            let t = st.tensor(&name).map_err(|_| mismatch(format!("tensor `{name}` is missing")))?;
            if t.dtype() != ::safetensors::Dtype::F32 {
                return Err(mismatch(format!("tensor `{name}` has dtype {:?}, expected F32", t.dtype())));
            }
            if t.shape() != shape.as_slice() {
                return Err(mismatch(format!("tensor `{name}` has shape {:?}, expected {shape:?}", t.shape())));
            }
            let n: usize = shape.iter().product();
            for (i, c) in t.data().chunks_exact(4).enumerate() {
                let v = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                if !v.is_finite() {
                    return Err(NnError::NonFinite { path: path.into(), tensor: name, index: i });
                }
                values[off + i] = v;
            }
            debug_assert_eq!(t.data().len(), 4 * n);
        }
    }
    let unet = UNet::from_params(dev, values)?;
    Ok((unet, WeightsMetadata { architecture: A::NAME.to_string(), normalisation, training }))
}

impl<A: Architecture> SamplingMapNetwork<A> {
    /// Saves the network with its normalisation and a training configuration.
    pub fn save(&self, path: &Path, training: &serde_json::Value) -> Result<()> {
        save_weights(path, &self.unet, &self.normalisation, training)
    }
    /// Loads a network saved with [`SamplingMapNetwork::save`].
    pub fn load(path: &Path, dev: &Cpu) -> Result<(Self, serde_json::Value)> {
        let (unet, m) = load_weights::<A>(path, dev)?;
        Ok((Self { unet, normalisation: m.normalisation }, m.training))
    }
}

impl<A: Architecture> Denoiser<A> {
    /// Saves the network with its normalisation and a training configuration.
    pub fn save(&self, path: &Path, training: &serde_json::Value) -> Result<()> {
        save_weights(path, &self.unet, &self.normalisation, training)
    }
    /// Loads a network saved with [`Denoiser::save`].
    pub fn load(path: &Path, dev: &Cpu) -> Result<(Self, serde_json::Value)> {
        let (unet, m) = load_weights::<A>(path, dev)?;
        Ok((Self { unet, normalisation: m.normalisation, emission_apart: false }, m.training))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::architecture::{CpuDenoiser, CpuSamplingMap};

    fn tmpdir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("dasr-nn-test-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_warm_start_with_a_new_input_channel_computes_what_the_file_did() {
        use crate::architecture::{CpuCascadeKernelDenoiser, CpuKernelDenoiser, CpuKernelSppDenoiser};
        use crate::networks::Denoiser;
        use crate::unet::GradientFlow;
        let dev = Cpu::default();
        let d = tmpdir("warm-start");
        let src = Denoiser::<CpuKernelDenoiser>::new(&dev, 7, InputNormalisation::default()).unwrap();
        let f = d.join("kernel.safetensors");
        src.save(&f, &serde_json::json!({})).unwrap();
        let (unet, meta) = warm_start_weights::<CpuKernelSppDenoiser>(&f, &dev).unwrap();
        assert_eq!(meta.architecture, "cpu-kernel-denoiser");
        let spp = Denoiser::<CpuKernelSppDenoiser> { unet, normalisation: meta.normalisation, emission_apart: false };
        let (h, w) = (16, 16);
        let x: Vec<f32> = (0..11 * h * w).map(|i| ((i * 37) % 101) as f32 / 50.0).collect();
        let a = src.forward_log(dev.tensor_from_vec(x.clone(), (1, 11, h, w)), GradientFlow::PARAMS).unwrap().as_vec();
        let x12 = crate::sample_count::append_spp_channel(&x, 1, h, w, &vec![9; h * w]).unwrap();
        let b = spp.forward_log(dev.tensor_from_vec(x12, (1, 12, h, w)), GradientFlow::PARAMS).unwrap().as_vec();
        assert_eq!(a, b);
        // the same layout under another pyramid: the same parameters
        let (c, _) = warm_start_weights::<CpuCascadeKernelDenoiser>(&f, &dev).unwrap();
        assert_eq!(c.params.as_vec(), src.unet.params.as_vec());
        // another trunk cannot start from it; the error names the file and the tensor
        let e = warm_start_weights::<CpuDenoiser>(&f, &dev).unwrap_err().to_string();
        assert!(e.contains("kernel.safetensors") && e.contains("output.weight"), "{e}");
        // fewer inputs than the file: refused
        let g = d.join("spp.safetensors");
        spp.save(&g, &serde_json::json!({})).unwrap();
        let e = warm_start_weights::<CpuKernelDenoiser>(&g, &dev).unwrap_err().to_string();
        assert!(e.contains("enc0.conv0.weight"), "{e}");
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_widening_warm_start_computes_what_the_narrower_file_did() {
        use crate::architecture::{CpuKernelSppDenoiser, CpuWideKernelSppDenoiser};
        use crate::networks::Denoiser;
        use crate::unet::GradientFlow;
        let dev = Cpu::default();
        let d = tmpdir("widen");
        // a narrow network with every parameter non-zero (biases included)
        let n = UNet::<CpuKernelSppDenoiser>::num_params();
        let values: Vec<f32> = crate::unet::he_init::<CpuKernelSppDenoiser>(3)
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.02 * (((i * 7919) % 1000) as f32 / 500.0 - 1.0))
            .collect();
        assert_eq!(values.len(), n);
        let norm = InputNormalisation { mean: [0.1; 7], std: [0.9; 7], ..Default::default() };
        let src = Denoiser::<CpuKernelSppDenoiser> {
            unet: UNet::from_params(&dev, values).unwrap(),
            normalisation: norm,
            emission_apart: false,
        };
        let f = d.join("narrow.safetensors");
        src.save(&f, &serde_json::json!({})).unwrap();
        let (unet, meta) = warm_start_weights::<CpuWideKernelSppDenoiser>(&f, &dev).unwrap();
        assert_eq!(meta.architecture, "cpu-kernel-denoiser-spp");
        let wide = Denoiser::<CpuWideKernelSppDenoiser> {
            unet,
            normalisation: meta.normalisation.clone(),
            emission_apart: false,
        };
        assert_eq!(meta.normalisation, src.normalisation);
        let (h, w) = (32, 32);
        let x: Vec<f32> = (0..12 * h * w).map(|i| ((i * 37) % 101) as f32 / 50.0).collect();
        let input = || dev.tensor_from_vec(x.clone(), (1, 12, h, w));
        let a = src.forward_log(input(), GradientFlow::PARAMS).unwrap().as_vec();
        let b = wide.forward_log(input(), GradientFlow::PARAMS).unwrap().as_vec();
        let worst = a.iter().zip(&b).map(|(p, q)| (p - q).abs() / (1e-3 + p.abs())).fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "widened network differs by {worst} (relative)");
        // the new channels are live: their own weights are a fresh initialisation, not zeros
        let wl = &UNet::<CpuWideKernelSppDenoiser>::layers()[1]; // enc0.conv1, 24 -> 24
        let p = wide.unet.params.as_vec();
        let new_row = &p[wl.weight_offset + 20 * wl.cin * 9..][..wl.cin * 9];
        assert!(new_row.iter().any(|&v| v != 0.0));
        // and what reaches an old channel from a new one is zero
        let old_row = &p[wl.weight_offset + 3 * wl.cin * 9..][..wl.cin * 9];
        assert!(old_row[16 * 9..].iter().all(|&v| v == 0.0));
        // a wide file cannot start a narrower network: the error names the file and the widths
        let g = d.join("wide.safetensors");
        wide.save(&g, &serde_json::json!({})).unwrap();
        let e = warm_start_weights::<CpuKernelSppDenoiser>(&g, &dev).unwrap_err().to_string();
        assert!(e.contains("wide.safetensors") && e.contains("[24, 32, 48, 64, 80, 80]"), "{e}");
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_growing_warm_start_adds_a_scale_near_what_the_file_computed() {
        use crate::architecture::{CpuKernelSpp5Denoiser, CpuKernelSppDenoiser};
        use crate::networks::Denoiser;
        use crate::unet::GradientFlow;
        let dev = Cpu::default();
        let d = tmpdir("grow");
        let norm = InputNormalisation { mean: [0.1; 7], std: [0.9; 7], ..Default::default() };
        let src = Denoiser::<CpuKernelSppDenoiser>::new(&dev, 5, norm).unwrap();
        let f = d.join("four.safetensors");
        src.save(&f, &serde_json::json!({})).unwrap();
        let (unet, meta) = warm_start_weights::<CpuKernelSpp5Denoiser>(&f, &dev).unwrap();
        assert_eq!(meta.architecture, "cpu-kernel-denoiser-spp");
        let five = Denoiser::<CpuKernelSpp5Denoiser> { unet, normalisation: meta.normalisation, emission_apart: false };
        // the trunk and the four heads are the file's; head3 gains its blend logit
        let (old, new) = (UNet::<CpuKernelSppDenoiser>::layers(), UNet::<CpuKernelSpp5Denoiser>::layers());
        assert_eq!(new.len(), old.len() + 1);
        let (p, q) = (src.unet.params.as_vec(), five.unet.params.as_vec());
        for (a, b) in old.iter().zip(&new) {
            let wa = &p[a.weight_offset..][..a.cout * a.cin * 9];
            assert_eq!(wa, &q[b.weight_offset..][..a.cout * a.cin * 9], "{}", a.name);
            assert_eq!(&p[a.bias_offset..][..a.cout], &q[b.bias_offset..][..a.cout], "{}", a.name);
        }
        let h3 = &new[old.len() - 1];
        assert_eq!((h3.name.as_str(), h3.cout), ("head3", 26));
        assert!(q[h3.weight_offset + 25 * h3.cin * 9..][..h3.cin * 9].iter().all(|&w| w == 0.0));
        assert_eq!(q[h3.bias_offset + 25], GROWN_BLEND_LOGIT);
        // its output: within the blend's 1.8 % of the step to the new scale of the file's
        let (h, w) = (64, 64);
        let x: Vec<f32> = (0..12 * h * w).map(|i| ((i * 37) % 101) as f32 / 50.0).collect();
        let input = || dev.tensor_from_vec(x.clone(), (1, 12, h, w));
        let a = src.forward_log(input(), GradientFlow::PARAMS).unwrap().as_vec();
        let b = five.forward_log(input(), GradientFlow::PARAMS).unwrap().as_vec();
        let (diff, size) =
            a.iter().zip(&b).fold((0.0f64, 0.0f64), |(d, s), (p, q)| (d + (p - q).abs() as f64, s + p.abs() as f64));
        assert!(diff > 0.0 && diff < 0.02 * size, "grown network differs by {} of {}", diff, size);
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn round_trip_and_errors() {
        let dev = Cpu::default();
        let norm = InputNormalisation { mean: [0.5; 7], std: [0.25; 7], ..Default::default() };
        let net = Denoiser::<CpuDenoiser>::new(&dev, 5, norm.clone()).unwrap();
        let d = tmpdir("weights");
        let path = d.join("denoiser.safetensors");
        let cfg = serde_json::json!({"lr": 1e-4, "batch": 6});
        net.save(&path, &cfg).unwrap();
        let (back, training) = Denoiser::<CpuDenoiser>::load(&path, &dev).unwrap();
        assert_eq!(back.unet.params.as_vec(), net.unet.params.as_vec());
        assert_eq!(back.normalisation, norm);
        assert_eq!(training, cfg);
        // no temporary file left behind
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);

        // wrong architecture
        assert!(matches!(SamplingMapNetwork::<CpuSamplingMap>::load(&path, &dev), Err(NnError::Mismatch { .. })));
        // truncated file
        let bytes = std::fs::read(&path).unwrap();
        let cut = d.join("cut.safetensors");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        assert!(matches!(Denoiser::<CpuDenoiser>::load(&cut, &dev), Err(NnError::Format { .. })));
        // a NaN in a tensor of a file whose checksum was recomputed over it (otherwise the
        // checksum catches it first): the header is untouched, so patch the last value
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
        let bad = rewrite_metadata(&bad, FORMAT, &[]).unwrap();
        let nan = d.join("nan.safetensors");
        std::fs::write(&nan, &bad).unwrap();
        match Denoiser::<CpuDenoiser>::load(&nan, &dev) {
            Err(NnError::NonFinite { tensor, .. }) => assert!(tensor.ends_with("weight") || tensor.ends_with("bias")),
            other => panic!("expected NonFinite, got {other:?}"),
        }
        // missing file
        assert!(matches!(Denoiser::<CpuDenoiser>::load(&d.join("none"), &dev), Err(NnError::Io { .. })));
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// `bytes` (a safetensors file) rewritten with the same tensors and metadata, with
    /// `edit` applied to the metadata (checksum untouched unless `edit` touches it).
    fn with_meta(bytes: &[u8], edit: impl FnOnce(&mut HashMap<String, String>)) -> Vec<u8> {
        let st = ::safetensors::SafeTensors::deserialize(bytes).unwrap();
        let (_, header) = ::safetensors::SafeTensors::read_metadata(bytes).unwrap();
        let mut meta = header.metadata().clone().unwrap();
        edit(&mut meta);
        ::safetensors::serialize(st.tensors(), &Some(meta)).unwrap()
    }

    /// `bytes` as a legacy file: format [`LEGACY_FORMAT`] and the tensor-only checksum.
    fn as_legacy(bytes: &[u8]) -> Vec<u8> {
        let st = ::safetensors::SafeTensors::deserialize(bytes).unwrap();
        let sum = tensor_checksum(st.iter().map(|(n, v)| (n, v.data())));
        with_meta(bytes, |m| {
            m.insert("format".into(), LEGACY_FORMAT.into());
            m.insert(CHECKSUM_KEY.into(), sum);
        })
    }

    /// A fresh denoiser saved in a new directory `tag`: (device, directory, file, network).
    fn saved_denoiser(tag: &str) -> (Cpu, std::path::PathBuf, std::path::PathBuf, Denoiser<CpuDenoiser>) {
        let dev = Cpu::default();
        let net = Denoiser::<CpuDenoiser>::new(
            &dev,
            9,
            InputNormalisation { mean: [0.5; 7], std: [0.25; 7], ..Default::default() },
        )
        .unwrap();
        let d = tmpdir(tag);
        let path = d.join("denoiser.safetensors");
        net.save(&path, &serde_json::json!({"lr": 1e-4})).unwrap();
        (dev, d, path, net)
    }

    #[test]
    fn one_flipped_byte_in_tensor_data_is_damage_naming_the_file() {
        let (dev, d, path, _) = saved_denoiser("flipped");
        let mut bytes = std::fs::read(&path).unwrap();
        let (header_len, _) = ::safetensors::SafeTensors::read_metadata(&bytes).unwrap();
        // a low mantissa bit in the middle of the tensor data: still a finite value
        let at = 8 + header_len + (bytes.len() - 8 - header_len) / 2;
        bytes[at - at % 4] ^= 0x01;
        let bad = d.join("flipped.safetensors");
        std::fs::write(&bad, &bytes).unwrap();
        let e = Denoiser::<CpuDenoiser>::load(&bad, &dev).unwrap_err();
        assert!(matches!(e, NnError::Damaged { .. }), "{e:?}");
        let msg = e.to_string();
        assert!(msg.contains("flipped.safetensors") && msg.contains("damaged"), "{msg}");
        assert!(msg.contains("expected crc32-v2:") && msg.contains("found crc32-v2:"), "{msg}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_missing_or_renamed_checksum_is_an_error_in_every_format() {
        let (dev, d, path, _) = saved_denoiser("no-checksum");
        let bytes = std::fs::read(&path).unwrap();
        for (name, file) in [
            (
                "renamed",
                with_meta(&bytes, |m| {
                    let v = m.remove(CHECKSUM_KEY).unwrap();
                    m.insert("checksum-old".into(), v);
                }),
            ),
            (
                "legacy-renamed",
                with_meta(&as_legacy(&bytes), |m| {
                    m.remove(CHECKSUM_KEY);
                }),
            ),
            // a full checksum stays a full checksum whatever the format tag says
            (
                "format-downgraded",
                with_meta(&bytes, |m| {
                    m.insert("format".into(), LEGACY_FORMAT.into());
                }),
            ),
            // a tensor-only checksum in a current-format file
            (
                "scheme-downgraded",
                with_meta(&bytes, |m| {
                    let v = m[CHECKSUM_KEY].replace("crc32-v2:", "crc32:");
                    m.insert(CHECKSUM_KEY.into(), v);
                }),
            ),
        ] {
            let p = d.join(format!("{name}.safetensors"));
            std::fs::write(&p, file).unwrap();
            let e = Denoiser::<CpuDenoiser>::load(&p, &dev).unwrap_err().to_string();
            assert!(e.contains(&format!("{name}.safetensors")) && e.contains("checksum"), "{name}: {e}");
        }
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_legacy_file_with_its_tensor_checksum_still_loads() {
        let (dev, d, path, net) = saved_denoiser("legacy");
        let old = d.join("old.safetensors");
        let legacy = as_legacy(&std::fs::read(&path).unwrap());
        std::fs::write(&old, &legacy).unwrap();
        let (back, training) = Denoiser::<CpuDenoiser>::load(&old, &dev).unwrap();
        assert_eq!(back.unet.params.as_vec(), net.unet.params.as_vec());
        assert_eq!(training, serde_json::json!({"lr": 1e-4}));
        // brought up to the current format: same tensors, the full checksum, loads the same
        let up = d.join("up.safetensors");
        std::fs::write(&up, rewrite_metadata(&legacy, FORMAT, &[]).unwrap()).unwrap();
        assert!(stored_checksum(&up).unwrap().starts_with("crc32-v2:"));
        let (again, _) = Denoiser::<CpuDenoiser>::load(&up, &dev).unwrap();
        assert_eq!(again.unet.params.as_vec(), net.unet.params.as_vec());
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// Replaces the first occurrence of `from` in the header of `bytes` by `to` (same length).
    fn edit_header(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
        assert_eq!(from.len(), to.len());
        let (n, _) = ::safetensors::SafeTensors::read_metadata(bytes).unwrap();
        let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
        let at = header.find(from).unwrap_or_else(|| panic!("`{from}` not in {header}"));
        let mut out = bytes.to_vec();
        out[8 + at..8 + at + to.len()].copy_from_slice(to.as_bytes());
        out
    }

    #[test]
    fn one_edited_character_of_the_metadata_is_caught() {
        let (dev, d, path, _) = saved_denoiser("edited");
        let bytes = std::fs::read(&path).unwrap();
        // normalisation mean 0.5 -> 0.9, an architecture width, the activation, the format
        for (i, (from, to)) in [("[0.5,", "[0.9,"), ("0.25,", "0.75,"), ("[16,", "[17,"), ("dasr-nn/2", "dasr-nn/1")]
            .into_iter()
            .enumerate()
        {
            let p = d.join(format!("edit{i}.safetensors"));
            std::fs::write(&p, edit_header(&bytes, from, to)).unwrap();
            let e = Denoiser::<CpuDenoiser>::load(&p, &dev).unwrap_err();
            assert!(matches!(e, NnError::Damaged { .. }) || e.to_string().contains("checksum"), "{from}: {e}");
        }
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_manifest_is_checked_against_the_file_beside_it() {
        let (_, d, path, _) = saved_denoiser("manifest");
        let role = d.join("denoiser-ours.safetensors");
        let tagged =
            rewrite_metadata(&std::fs::read(&path).unwrap(), FORMAT, &[(NETWORK_KEY, "denoiser-ours")]).unwrap();
        std::fs::write(&role, &tagged).unwrap();
        let sum = stored_checksum(&role).unwrap();
        verify_against_manifest(&role, &sum, "denoiser-ours").unwrap();
        // another file's checksum in the manifest: refused, naming both
        let e = verify_against_manifest(&role, "crc32-v2:00000000", "denoiser-ours").unwrap_err().to_string();
        assert!(e.contains("denoiser-ours.safetensors") && e.contains("crc32-v2:00000000") && e.contains(&sum), "{e}");
        // a manifest of another network
        let e = verify_against_manifest(&role, &sum, "denoiser-uniform").unwrap_err().to_string();
        assert!(e.contains("denoiser-uniform") && e.contains("denoiser-ours"), "{e}");
        // a file of another role copied under this name
        let other = d.join("denoiser-uniform.safetensors");
        std::fs::write(&other, &tagged).unwrap();
        let e = verify_against_manifest(&other, &sum, "denoiser-uniform").unwrap_err().to_string();
        assert!(e.contains("is network `denoiser-ours`"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_thousand_header_and_data_mutations_are_refused_or_load_the_same_network() {
        use rand::{Rng, SeedableRng};
        let (dev, d, path, net) = saved_denoiser("mutations");
        let bytes = std::fs::read(&path).unwrap();
        let (n, _) = ::safetensors::SafeTensors::read_metadata(&bytes).unwrap();
        let original = net.unet.params.as_vec();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(30);
        let (mut refused, mut same) = (0, 0);
        for _ in 0..1000 {
            let mut b = bytes.clone();
            // four in five in the header (JSON: keys, shapes, offsets, metadata), else data
            let at = if rng.gen_bool(0.8) { 8 + rng.gen_range(0..n) } else { rng.gen_range(8 + n..b.len()) };
            let old = b[at];
            b[at] = match rng.gen_range(0..3) {
                0 => b"0123456789"[rng.gen_range(0..10)],
                1 => rng.gen_range(b' '..=b'~'),
                _ => rng.gen(),
            };
            match load_weights_from::<CpuDenoiser>(Path::new("mutated.safetensors"), &b, &dev) {
                Err(e) => {
                    assert!(e.to_string().contains("mutated.safetensors"), "{e}");
                    refused += 1;
                }
                Ok((unet, meta)) => {
                    // only a change nothing reads (header padding, or no change) may load
                    assert_eq!(unet.params.as_vec(), original, "byte {at}: {old} -> {}", b[at]);
                    assert_eq!(meta.normalisation, net.normalisation);
                    same += 1;
                }
            }
        }
        assert!(refused > 900, "{refused} refused, {same} loaded unchanged");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn checksum_is_independent_of_tensor_order() {
        let (a, b) = ([1u8, 2, 3, 4], [5u8, 6, 7, 8]);
        let one = tensor_checksum([("a", &a[..]), ("b", &b[..])]);
        assert_eq!(one, tensor_checksum([("b", &b[..]), ("a", &a[..])]));
        assert_eq!(one, format!("crc32:{:08x}", crc32fast::hash(&[1, 2, 3, 4, 5, 6, 7, 8])));
        let meta: HashMap<String, String> = [("a".to_string(), "1".to_string())].into();
        let full = |m: &HashMap<String, String>, t: &[u8]| file_checksum(m, [("a", "F32".to_string(), vec![1], t)]);
        // every field changes it: metadata value, key, tensor data, shape, dtype
        let base = full(&meta, &a);
        assert_ne!(base, full(&[("a".to_string(), "2".to_string())].into(), &a));
        assert_ne!(base, full(&[("b".to_string(), "1".to_string())].into(), &a));
        assert_ne!(base, full(&meta, &b));
        assert_ne!(base, file_checksum(&meta, [("a", "F32".to_string(), vec![1, 1], &a[..])]));
        assert_ne!(base, file_checksum(&meta, [("a", "I32".to_string(), vec![1], &a[..])]));
        // the stored checksum itself is not covered
        let mut with_sum = meta.clone();
        with_sum.insert(CHECKSUM_KEY.into(), "x".into());
        assert_eq!(base, full(&with_sum, &a));
    }
}
