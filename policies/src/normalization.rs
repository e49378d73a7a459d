//! Running observation normalisation (Gymnasium's `NormalizeObservation`, SB3's
//! `RunningMeanStd`): PPO updates the statistics while it collects rollouts; every checkpoint
//! stores them and inference applies them frozen, so a policy sees exactly the inputs it was
//! trained on.

use serde::{Deserialize, Serialize};

/// Per-component running mean and variance, merged batch by batch (Chan et al.'s parallel
/// algorithm), applied as clip((x − mean)/√(var + ε), −clip, clip).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunningMeanStd {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    /// Number of samples merged so far (starts at a tiny ε as in Gymnasium, so var is defined).
    pub count: f64,
    /// Normalised values are clipped to ±clip (Gymnasium/CleanRL: 10).
    pub clip: f64,
    /// ε under the square root (1e-8).
    pub epsilon: f64,
}

impl RunningMeanStd {
    /// Statistics of an empty stream of `dim`-vectors: mean 0, var 1.
    pub fn new(dim: usize, clip: f64) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
            clip,
            epsilon: 1e-8,
        }
    }

    /// The identity map (mean 0, var 1, no clipping) for a policy trained without normalisation.
    pub fn identity(dim: usize) -> Self {
        Self {
            clip: f64::MAX,
            epsilon: 0.0,
            ..Self::new(dim, 0.0)
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merges a batch of row-major `dim`-vectors into the statistics.
    pub fn update(&mut self, batch: &[f32]) {
        let d = self.dim();
        if d == 0 || batch.is_empty() {
            return;
        }
        let n = (batch.len() / d) as f64;
        for j in 0..d {
            let column = batch.chunks_exact(d).map(|row| f64::from(row[j]));
            let batch_mean = column.clone().sum::<f64>() / n;
            let batch_var = column.map(|x| (x - batch_mean).powi(2)).sum::<f64>() / n;
            let delta = batch_mean - self.mean[j];
            let total = self.count + n;
            self.mean[j] += delta * n / total;
            let m2 =
                self.var[j] * self.count + batch_var * n + delta * delta * self.count * n / total;
            self.var[j] = m2 / total;
        }
        self.count += n;
    }

    /// Normalises one vector in place.
    pub fn normalize(&self, x: &mut [f32]) {
        for ((x, &m), &v) in x.iter_mut().zip(&self.mean).zip(&self.var) {
            let z = (f64::from(*x) - m) / (v + self.epsilon).sqrt();
            *x = z.clamp(-self.clip, self.clip) as f32;
        }
    }

    /// Normalises a batch of row-major vectors in place.
    pub fn normalize_batch(&self, batch: &mut [f32]) {
        let d = self.dim().max(1);
        batch
            .chunks_exact_mut(d)
            .for_each(|row| self.normalize(row));
    }

    /// Whether every statistic is finite and every variance non-negative.
    pub fn is_valid(&self) -> bool {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        finite(&self.mean)
            && finite(&self.var)
            && self.var.iter().all(|&v| v >= 0.0)
            && self.count.is_finite()
            && self.count > 0.0
            && self.clip > 0.0
            && self.epsilon >= 0.0
            && self.epsilon.is_finite()
            && self.var.len() == self.mean.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merged_batches_equal_one_pass_statistics() {
        let data: Vec<f32> = (0..200)
            .map(|i| ((i * 37 % 101) as f32) * 0.1 - 3.0)
            .collect();
        let mut merged = RunningMeanStd::new(2, 10.0);
        merged.count = 0.0;
        merged.update(&data[..60]);
        merged.update(&data[60..]);
        for j in 0..2 {
            let col: Vec<f64> = data.chunks(2).map(|r| f64::from(r[j])).collect();
            let mean = col.iter().sum::<f64>() / col.len() as f64;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / col.len() as f64;
            assert!((merged.mean[j] - mean).abs() < 1e-12);
            assert!((merged.var[j] - var).abs() < 1e-10);
        }
    }

    #[test]
    fn identity_leaves_values_unchanged() {
        let n = RunningMeanStd::identity(3);
        let mut x = [1.5f32, -200.0, 0.25];
        n.normalize(&mut x);
        assert_eq!(x, [1.5, -200.0, 0.25]);
    }
}
