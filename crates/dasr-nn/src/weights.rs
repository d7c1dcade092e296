//! Weight files: safetensors with one tensor per conv weight (`enc0.conv0.weight`, OIHW f32)
//! and bias (`enc0.conv0.bias`), loadable in PyTorch with the safetensors package, plus
//! string metadata: format, architecture, channels, widths, activation, normalisation
//! statistics and the training configuration (JSON). Writes go to a temporary file that is
//! then renamed, so a reader never sees half a file.

use std::collections::HashMap;
use std::path::Path;

use dfdx::prelude::*;

use crate::architecture::Architecture;
use crate::error::{NnError, Result};
use crate::networks::{Denoiser, SamplingMapNetwork};
use crate::preprocess::InputNormalisation;
use crate::unet::UNet;

/// Value of the `format` metadata key.
pub const FORMAT: &str = "dasr-nn/1";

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
    let bytes = ::safetensors::serialize(views, &Some(meta))
        .map_err(|e| NnError::Format { path: path.into(), message: e.to_string() })?;
    let io = |e| NnError::Io { path: path.into(), source: e };
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, &bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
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

/// Reads a weight file written by [`save_weights`] for architecture `A`, checking the
/// architecture, every tensor's name, dtype and shape, and that all values are finite.
pub fn load_weights<A: Architecture>(path: &Path, dev: &Cpu) -> Result<(UNet<A>, WeightsMetadata)> {
    let bytes = std::fs::read(path).map_err(|e| NnError::Io { path: path.into(), source: e })?;
    let st = ::safetensors::SafeTensors::deserialize(&bytes)
        .map_err(|e| NnError::Format { path: path.into(), message: e.to_string() })?;
    let (_, header) = ::safetensors::SafeTensors::read_metadata(&bytes)
        .map_err(|e| NnError::Format { path: path.into(), message: e.to_string() })?;
    let meta = header.metadata().clone().unwrap_or_default();
    let mismatch = |m: String| NnError::Mismatch { path: path.into(), message: m };
    let get = |k: &str| meta.get(k).ok_or_else(|| mismatch(format!("metadata key `{k}` is missing")));
    if get("format")? != FORMAT {
        return Err(mismatch(format!("metadata `format` is `{}`, expected `{FORMAT}`", get("format")?)));
    }
    if get("architecture")? != A::NAME {
        return Err(mismatch(format!("metadata `architecture` is `{}`, expected `{}`", get("architecture")?, A::NAME)));
    }
    let widths: Vec<usize> =
        serde_json::from_str(get("widths")?).map_err(|e| mismatch(format!("metadata `widths`: {e}")))?;
    if widths != A::WIDTHS {
        return Err(mismatch(format!("metadata `widths` is {widths:?}, expected {:?}", A::WIDTHS)));
    }
    let normalisation: InputNormalisation =
        serde_json::from_str(get("normalisation")?).map_err(|e| mismatch(format!("metadata `normalisation`: {e}")))?;
    normalisation.validate().map_err(|e| mismatch(e.to_string()))?;
    let training: serde_json::Value =
        serde_json::from_str(get("training")?).map_err(|e| mismatch(format!("metadata `training`: {e}")))?;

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
        Ok((Self { unet, normalisation: m.normalisation }, m.training))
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
    fn round_trip_and_errors() {
        let dev = Cpu::default();
        let norm = InputNormalisation { mean: [0.5; 7], std: [0.25; 7] };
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
        // a NaN in a tensor: the header is untouched, so patch the last value
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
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
}
