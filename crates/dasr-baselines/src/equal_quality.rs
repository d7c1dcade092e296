//! The equal-quality (EQ) search of Table 1 and Fig. 6: for one test view,
//! the smallest integer uniform spp whose denoised error is at or below a
//! target (the error of our method).
//!
//! It scans spp = 1, 2, 3, … in order and stops at the first count that
//! meets the target. Uniform renders nest (k + 1 spp is k spp plus one more
//! sample per pixel, see `Renderer::render_more`), so the caller's evaluator
//! renders one more spp per step and the search renders exactly the answer's
//! samples — no more counts than needed — at the price of one denoiser run
//! per step. It makes no monotonicity assumption: it returns the definition.

/// The result of an EQ search.
#[derive(Clone, Debug, PartialEq)]
pub struct EqualQuality {
    /// The smallest spp meeting the target, `None` if even `max_spp` did not.
    pub spp: Option<u32>,
    /// Every (spp, error) evaluated, in order.
    pub evaluations: Vec<(u32, f64)>,
}

/// Scans uniform spp from 1 to `max_spp`; `error(spp)` renders (continuing
/// the previous render) and returns the denoised error at that count.
pub fn equal_quality_spp<E>(
    target: f64,
    max_spp: u32,
    mut error: impl FnMut(u32) -> Result<f64, E>,
) -> Result<EqualQuality, E> {
    let mut evaluations = Vec::new();
    for spp in 1..=max_spp {
        let e = error(spp)?;
        evaluations.push((spp, e));
        if e <= target {
            return Ok(EqualQuality { spp: Some(spp), evaluations });
        }
    }
    Ok(EqualQuality { spp: None, evaluations })
}

/// The EQ search against the real renderer: renders 1 spp, then one more
/// spp per step with `Renderer::render_more` (so the buffers at step k are
/// exactly a k-spp render), and evaluates `error` (e.g. denoise and rMSE
/// against the reference) until it meets `target`. Returns the search and
/// the buffers at the answer (or at `max_spp`); the samples rendered are
/// exactly `answer × pixels`.
pub fn equal_quality_uniform(
    renderer: &dasr_render::Renderer<'_>,
    target: f64,
    max_spp: u32,
    mut error: impl FnMut(&dasr_render::RenderBuffers) -> f64,
) -> dasr_render::Result<(EqualQuality, dasr_render::RenderBuffers)> {
    let s = renderer.settings();
    let m = s.width as usize * s.height as usize;
    let mut buffers = dasr_render::RenderBuffers::new(s.width, s.height);
    let ones = vec![1u32; m];
    let eq = equal_quality_spp(target, max_spp, |_| -> dasr_render::Result<f64> {
        renderer.render_more(&mut buffers, &ones)?;
        Ok(error(&buffers))
    })?;
    Ok((eq, buffers))
}
