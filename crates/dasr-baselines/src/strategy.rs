//! `SamplingStrategy`: the baselines behind one interface — the initial
//! render and a budget in, an integer map of additional samples out, whose
//! total is exactly `budget × pixels`.

use crate::budget::distribute;
use crate::error::Result;
use crate::input::InitialRender;
use crate::sure::{sure_map, SureConfig};
use crate::variance::{variance_map, VarianceConfig};

/// A baseline sampler.
#[derive(Clone, Debug, PartialEq)]
pub enum SamplingStrategy {
    /// The same number of additional samples at every pixel.
    Uniform,
    /// 4x4-patch variance (Lee, Redner, Uselton 1985).
    Variance(VarianceConfig),
    /// SURE with cross-bilateral filters (Li, Wu, Chuang 2012).
    Sure(SureConfig),
}

impl SamplingStrategy {
    /// Short name for tables and files.
    pub fn name(&self) -> &'static str {
        match self {
            SamplingStrategy::Uniform => "uniform",
            SamplingStrategy::Variance(_) => "variance",
            SamplingStrategy::Sure(_) => "sure",
        }
    }

    /// Additional samples per pixel: `budget` on average, exactly
    /// `budget × pixels` in total, each at most `cap` when given.
    pub fn map(&self, input: &InitialRender, budget: u32, cap: Option<u32>) -> Result<Vec<u32>> {
        match self {
            SamplingStrategy::Uniform => {
                distribute(&vec![1.0; input.pixels()], budget as u64 * input.pixels() as u64, cap)
            }
            SamplingStrategy::Variance(cfg) => variance_map(input, budget, *cfg, cap),
            SamplingStrategy::Sure(cfg) => sure_map(input, budget, cfg, cap),
        }
    }
}
