//! U-Net architectures (Fig. 3 of the paper): channel widths, inputs and outputs, and the
//! layout of the flat parameter vector with standard (PyTorch-style) names.
//!
//! dfdx's optimisers need parameters with compile-time shapes, so each architecture is a
//! type whose parameter count is a compile-time constant computed by [`param_count`].

use dfdx::shapes::{Const, ConstDim};

use crate::conv::Nonlinearity;
use crate::kernel_prediction::{KernelOutput, Pyramid};
use crate::params::ConvLayer;

/// Number of encoder (and decoder) units.
pub const LEVELS: usize = 5;

/// Inputs are padded to a multiple of this (five 2x2 poolings).
pub const SIZE_MULTIPLE: usize = 1 << LEVELS;

/// A U-Net architecture: 5 encoder units (two 3x3 convs, then 2x2 max-pool), a bottleneck
/// (two 3x3 convs), 5 decoder units (2x upsample, concat with the encoder unit's output,
/// two 3x3 convs) and a final 3x3 conv to the output channels, without nonlinearity.
pub trait Architecture: 'static + Send + Sync + Copy + Default + std::fmt::Debug {
    /// Name stored in weight files.
    const NAME: &'static str;
    /// Input channels.
    const IN: usize;
    /// Output channels.
    const OUT: usize;
    /// Widths of encoder units 0..5 and of the bottleneck; decoder unit i has width `WIDTHS[i]`.
    const WIDTHS: [usize; LEVELS + 1];
    /// The nonlinearity after every conv but the last.
    const ACTIVATION: Nonlinearity;
    /// `None`: a final conv predicts the `OUT` channels directly (the paper's networks).
    /// `Some`: a kernel-predicting denoiser, one head per scale on decoder levels
    /// 0..scales ([`crate::kernel_prediction`]); `OUT` is then the colour's 3.
    const KERNELS: Option<KernelOutput> = None;
    /// Total parameter count as a dfdx dimension (`Const<{ param_count(..) }>`).
    type NumParams: ConstDim;
}

const fn conv_params(cin: usize, cout: usize) -> usize {
    cout * cin * 9 + cout
}

/// Total number of parameters of a U-Net with these inputs, outputs and widths.
pub const fn param_count(inp: usize, out: usize, widths: [usize; LEVELS + 1]) -> usize {
    let mut n = 0;
    let mut c = inp;
    let mut i = 0;
    while i < LEVELS {
        n += conv_params(c, widths[i]) + conv_params(widths[i], widths[i]);
        c = widths[i];
        i += 1;
    }
    n += conv_params(c, widths[LEVELS]) + conv_params(widths[LEVELS], widths[LEVELS]);
    c = widths[LEVELS];
    let mut j = LEVELS;
    while j > 0 {
        j -= 1;
        n += conv_params(c + widths[j], widths[j]) + conv_params(widths[j], widths[j]);
        c = widths[j];
    }
    n + conv_params(c, out)
}

/// Parameters of the encoder, bottleneck and decoder (everything but the output conv).
const fn trunk_params(inp: usize, widths: [usize; LEVELS + 1]) -> usize {
    param_count(inp, 0, widths) - conv_params(widths[0], 0)
}

/// Total number of parameters of a kernel-predicting U-Net: the trunk and one head per scale.
pub const fn kernel_param_count(inp: usize, widths: [usize; LEVELS + 1], k: KernelOutput) -> usize {
    let mut n = trunk_params(inp, widths);
    let mut j = 0;
    while j < k.scales {
        n += conv_params(widths[j], k.head_channels(j));
        j += 1;
    }
    n
}

/// The conv layers of a kernel-predicting U-Net: the trunk of [`layers`] in execution order,
/// then `head0..head{scales-1}` (decoder level j's head, `widths[j]` -> its kernel logits
/// and blend logit).
pub fn kernel_layers(inp: usize, widths: [usize; LEVELS + 1], k: KernelOutput) -> Vec<ConvLayer> {
    let mut v = layers(inp, 0, widths);
    v.pop();
    let mut off = v.last().map(|l| l.bias_offset + l.cout).unwrap_or(0);
    for j in 0..k.scales {
        let cout = k.head_channels(j);
        let l = ConvLayer {
            name: format!("head{j}"),
            cin: widths[j],
            cout,
            weight_offset: off,
            bias_offset: off + cout * widths[j] * 9,
        };
        off += conv_params(widths[j], cout);
        v.push(l);
    }
    v
}

/// The conv layers of architecture `A`, in the order of its parameter vector.
pub fn layers_of<A: Architecture>() -> Vec<ConvLayer> {
    layers_with_widths::<A>(A::WIDTHS)
}

/// The conv layers `A` would have with other widths (the same inputs, outputs and kernels):
/// the layout of a narrower network that [`crate::warm_start_weights`] widens into `A`.
pub fn layers_with_widths<A: Architecture>(widths: [usize; LEVELS + 1]) -> Vec<ConvLayer> {
    match A::KERNELS {
        Some(k) => kernel_layers(A::IN, widths, k),
        None => layers(A::IN, A::OUT, widths),
    }
}

/// For every conv layer of `A` with these widths, in [`layers_with_widths`]' order, the sizes
/// of the parts its input channels are concatenated from: one part (the previous layer's
/// output, or the network's input) for every layer but a decoder unit's first, whose input is
/// the upsampled coarser level and then the encoder's skip (`[widths[j + 1], widths[j]]`).
pub fn input_parts<A: Architecture>(widths: [usize; LEVELS + 1]) -> Vec<Vec<usize>> {
    let mut v = Vec::new();
    let mut c = A::IN;
    for &w in widths.iter().take(LEVELS) {
        v.push(vec![c]);
        v.push(vec![w]);
        c = w;
    }
    v.push(vec![c]);
    v.push(vec![widths[LEVELS]]);
    c = widths[LEVELS];
    for j in (0..LEVELS).rev() {
        v.push(vec![c, widths[j]]);
        v.push(vec![widths[j]]);
        c = widths[j];
    }
    match A::KERNELS {
        Some(k) => v.extend((0..k.scales).map(|j| vec![widths[j]])),
        None => v.push(vec![c]),
    }
    v
}

/// The conv layers of a U-Net in execution order, with their names and parameter offsets.
/// The last entry is the output conv.
pub fn layers(inp: usize, out: usize, widths: [usize; LEVELS + 1]) -> Vec<ConvLayer> {
    let mut v = Vec::new();
    let mut off = 0;
    let mut push = |name: String, cin: usize, cout: usize| {
        let l = ConvLayer { name, cin, cout, weight_offset: off, bias_offset: off + cout * cin * 9 };
        off += conv_params(cin, cout);
        v.push(l);
    };
    let mut c = inp;
    for (i, &w) in widths.iter().take(LEVELS).enumerate() {
        push(format!("enc{i}.conv0"), c, w);
        push(format!("enc{i}.conv1"), w, w);
        c = w;
    }
    push("bottleneck.conv0".into(), c, widths[LEVELS]);
    push("bottleneck.conv1".into(), widths[LEVELS], widths[LEVELS]);
    c = widths[LEVELS];
    for j in (0..LEVELS).rev() {
        push(format!("dec{j}.conv0"), c + widths[j], widths[j]);
        push(format!("dec{j}.conv1"), widths[j], widths[j]);
        c = widths[j];
    }
    push("output".into(), c, out);
    v
}

/// The nonlinearity of every architecture: LeakyReLU with slope 0.1, as in the public copy
/// of the authors' code. (With plain ReLU, training on the default dataset collapsed within
/// a few hundred iterations to a network with every unit dead and a constant output.)
pub const ACTIVATION: Nonlinearity = Nonlinearity::LeakyRelu(0.1);

macro_rules! architecture {
    ($(#[$meta:meta])* $ty:ident, $name:literal, $inp:literal -> $out:literal, $widths:expr) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
        pub struct $ty;
        impl Architecture for $ty {
            const NAME: &'static str = $name;
            const IN: usize = $inp;
            const OUT: usize = $out;
            const WIDTHS: [usize; LEVELS + 1] = $widths;
            const ACTIVATION: Nonlinearity = ACTIVATION;
            type NumParams = Const<{ param_count($inp, $out, $widths) }>;
        }
    };
}

/// The default denoiser's output: 5x5 kernels at four scales (full, 1/2, 1/4 and 1/8
/// resolution), so the widest kernel spans 40 pixels (a footprint of radius 23).
pub const DEFAULT_KERNELS: KernelOutput = KernelOutput { scales: 4, size: 5, pyramid: Pyramid::Noisy };

/// [`DEFAULT_KERNELS`] with coarser scales that filter the finer scale's result
/// ([`Pyramid::Filtered`]): the same heads, so the same parameters.
pub const CASCADE_KERNELS: KernelOutput = KernelOutput { pyramid: Pyramid::Filtered, ..DEFAULT_KERNELS };

/// [`DEFAULT_KERNELS`] with a fifth scale (1/16 resolution, decoder level 4), so the widest
/// kernel reaches 80 pixels and the footprint's radius is 47 rather than 23: for noise
/// whose correlation length (a dim indirectly lit wall at 4 spp) or whose features (the
/// same scene on a larger film) span more than the four scales reach. One more head, at
/// 1/16 of the pixels: the U-Net's cost is unchanged.
pub const FIVE_SCALE_KERNELS: KernelOutput = KernelOutput { scales: 5, ..DEFAULT_KERNELS };

/// Widths of the paper's source network (Chaitanya et al. 2017; the public copy of this
/// paper's code): 32, 43, 57, 76, 101, bottleneck 101.
pub const PAPER_WIDTHS: [usize; LEVELS + 1] = [32, 43, 57, 76, 101, 101];

/// A smaller network for CPU inference: about a quarter of the paper's FLOPs.
pub const CPU_WIDTHS: [usize; LEVELS + 1] = [16, 24, 32, 48, 64, 64];

/// Wider CPU widths, half as wide again at every level (about twice [`CPU_WIDTHS`]' FLOPs),
/// to test whether capacity is what the CPU-width denoiser lacks: it scores its 128 training
/// views no better than views it never saw (the probe `crates/dasr-eval/examples/generalisation_gap.rs`, at commit 5139f2d). The
/// wide stage 1 (`runs/spp-wide`, 2026-12-20) gained 2-5 % on the test views and 1 % outside
/// the generator.
pub const WIDE_WIDTHS: [usize; LEVELS + 1] = [24, 32, 48, 64, 80, 80];

/// Input channels of both networks: colour (3), albedo (3), normal (3), depth, visibility.
pub const INPUT_CHANNELS: usize = 11;

architecture!(
    /// Sampling-map network with the paper's widths: 11 buffers -> 1 logit per pixel.
    PaperSamplingMap, "paper-sampling-map", 11 -> 1, PAPER_WIDTHS
);
architecture!(
    /// Denoiser with the paper's widths: averaged colour + 8 auxiliary channels -> RGB.
    PaperDenoiser, "paper-denoiser", 11 -> 3, PAPER_WIDTHS
);
architecture!(
    /// Sampling-map network, CPU widths.
    CpuSamplingMap, "cpu-sampling-map", 11 -> 1, CPU_WIDTHS
);
architecture!(
    /// Denoiser, CPU widths.
    CpuDenoiser, "cpu-denoiser", 11 -> 3, CPU_WIDTHS
);

macro_rules! kernel_architecture {
    ($(#[$doc:meta])* $ty:ident, $name:literal, $inp:literal inputs, $kernels:expr) => {
        kernel_architecture!($(#[$doc])* $ty, $name, $inp inputs, $kernels, CPU_WIDTHS);
    };
    ($(#[$doc:meta])* $ty:ident, $name:literal, $inp:literal inputs, $kernels:expr, $widths:expr) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
        pub struct $ty;
        impl Architecture for $ty {
            const NAME: &'static str = $name;
            const IN: usize = $inp;
            const OUT: usize = 3;
            const WIDTHS: [usize; LEVELS + 1] = $widths;
            const ACTIVATION: Nonlinearity = ACTIVATION;
            const KERNELS: Option<KernelOutput> = Some($kernels);
            type NumParams = Const<{ kernel_param_count($inp, $widths, $kernels) }>;
        }
    };
}

kernel_architecture!(
    /// Kernel-predicting denoiser, CPU widths: the same 11 buffers -> RGB as a filtered
    /// combination of the noisy demodulated radiance ([`crate::kernel_prediction`]).
    CpuKernelDenoiser, "cpu-kernel-denoiser", 11 inputs, DEFAULT_KERNELS
);
kernel_architecture!(
    /// [`CpuKernelDenoiser`] whose coarser scales filter the finer scale's filtered result
    /// ([`Pyramid::Filtered`]), so a firefly the finest kernels leave out reaches no coarser
    /// scale. Its parameters have [`CpuKernelDenoiser`]'s layout.
    CpuCascadeKernelDenoiser, "cpu-kernel-denoiser-cascade", 11 inputs, CASCADE_KERNELS
);
kernel_architecture!(
    /// [`CpuKernelDenoiser`] that also takes each pixel's sample count
    /// ([`crate::sample_count`]): 12 input channels, the 11 buffers and `log2(spp) / 6`.
    CpuKernelSppDenoiser, "cpu-kernel-denoiser-spp", 12 inputs, DEFAULT_KERNELS
);
kernel_architecture!(
    /// [`CpuKernelSppDenoiser`] with [`WIDE_WIDTHS`]: the same inputs and kernels, about
    /// twice the FLOPs; warm-started from a CPU-width file by widening
    /// ([`crate::warm_start_weights`]), so it starts computing exactly what that file did.
    CpuWideKernelSppDenoiser, "cpu-wide-kernel-denoiser-spp", 12 inputs, DEFAULT_KERNELS, WIDE_WIDTHS
);
kernel_architecture!(
    /// [`CpuKernelSppDenoiser`] with [`FIVE_SCALE_KERNELS`]: the same trunk, one more kernel
    /// scale; warm-started from a four-scale file by growing ([`crate::warm_start_weights`]:
    /// the new head and the new blend logit start near zero weight, so it starts computing
    /// what that file did, within the blend's `σ` of its initial logit).
    CpuKernelSpp5Denoiser, "cpu-kernel-denoiser-spp-5-scales", 12 inputs, FIVE_SCALE_KERNELS
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_network_has_1_16_million_parameters() {
        let n = param_count(11, 3, PAPER_WIDTHS);
        assert!((1_155_000..1_165_000).contains(&n), "{n}");
        let l = layers(11, 3, PAPER_WIDTHS);
        let last = l.last().unwrap();
        assert_eq!(last.bias_offset + last.cout, n);
        assert_eq!(l.len(), 23);
        assert_eq!(l[0].name, "enc0.conv0");
    }

    #[test]
    fn kernel_layers_tile_the_parameter_vector() {
        let l = layers_of::<CpuKernelDenoiser>();
        let n = kernel_param_count(11, CPU_WIDTHS, DEFAULT_KERNELS);
        let mut off = 0;
        for layer in &l {
            assert_eq!(layer.weight_offset, off, "{}", layer.name);
            off = layer.bias_offset + layer.cout;
        }
        assert_eq!(off, n);
        assert_eq!(l.len(), 22 + DEFAULT_KERNELS.scales);
        assert_eq!(l[22].name, "head0");
        assert_eq!(l[22].cout, 26);
        assert_eq!(l.last().unwrap().cout, 25);
    }
}
