//! Burn's forward of the shipped policies, for scale beside the fast path serving runs:
//! `cargo bench -p knotfly-agents --bench inference` (`inference/burn/*`; the fast path's
//! `inference/fast/*` is `cargo bench -p knotfly-policies --bench serving`). One observation, the
//! normalisation's mean, through [`Policy::act`].

use criterion::{Criterion, criterion_group, criterion_main};
use knotfly_agents::Policy;
use knotfly_policies::pretrained;
use std::hint::black_box;

fn inference(c: &mut Criterion) {
    for shipped in [
        pretrained::REPLANNER_DEFAULT,
        pretrained::TRACKER_DEFAULT,
        pretrained::TRACKER_THESIS,
    ] {
        let Ok(checkpoint) = shipped.checkpoint() else {
            continue;
        };
        let observation: Vec<f32> = checkpoint
            .meta
            .observation_normalization
            .mean
            .iter()
            .map(|&m| m as f32)
            .collect();
        let policy = Policy::new(&checkpoint);
        c.bench_function(&format!("inference/burn/{}", shipped.name), |b| {
            b.iter(|| policy.act(black_box(&observation)))
        });
    }
}

criterion_group!(benches, inference);
criterion_main!(benches);
