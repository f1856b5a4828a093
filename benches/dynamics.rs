//! RNEA per call (one sample, and four at once through `rnea_lanes`) and the energy of a
//! 1,000-sample trajectory on the bundled robot (sample by sample, and batched).
//! Run: cargo bench --bench dynamics

use criterion::{criterion_group, criterion_main, Criterion};
use ps_dynamics::{rnea, rnea_lanes, DynamicsModel, EnergyWorkspace, LaneValues, PowerModel, Regen, LANES};
use ps_model::{load_urdf, Drives, Tool, UrdfOptions};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let robot = load_urdf(Path::new("robots/irb1600/irb1600_10_12.urdf"), &UrdfOptions::default()).unwrap();
    let drives = Drives::load(Path::new("robots/irb1600/irb1600_10_12.drives.toml"), &robot).unwrap();
    let model = DynamicsModel::new(&robot, Some(&Tool::bundled_default()));
    let mut data = model.new_data();
    let mut rng = SmallRng::seed_from_u64(3);
    let states: Vec<[f64; 18]> = (0..1024)
        .map(|_| std::array::from_fn(|i| rng.random_range(-2.0..2.0) * if i < 6 { 1.0 } else { 3.0 }))
        .collect();
    let mut tau = [0.0; 6];
    let mut i = 0;
    c.bench_function("rnea", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            let s = &states[i];
            rnea(
                &model,
                &mut data,
                black_box(&s[0..6]),
                black_box(&s[6..12]),
                black_box(&s[12..18]),
                &mut tau,
            )
            .unwrap();
            black_box(tau[0])
        })
    });
    // The same states, LANES at a time, joint-major; one iteration is LANES samples.
    let batches: Vec<Vec<LaneValues>> = states
        .chunks_exact(LANES)
        .map(|b| (0..18).map(|i| std::array::from_fn(|l| b[l][i])).collect())
        .collect();
    let mut lanes = model.new_lane_data();
    let mut tau_lanes = [[0.0; LANES]; 6];
    let mut j = 0;
    c.bench_function("rnea_lanes (LANES samples)", |b| {
        b.iter(|| {
            j = (j + 1) % batches.len();
            let s = &batches[j];
            rnea_lanes(
                &model,
                &mut lanes,
                black_box(&s[0..6]),
                black_box(&s[6..12]),
                black_box(&s[12..18]),
                &mut tau_lanes,
            )
            .unwrap();
            black_box(tau_lanes[0][0])
        })
    });
    let power = PowerModel::new(Some(&drives), Regen::DcBus);
    let mut ws = EnergyWorkspace::new(&model);
    c.bench_function("energy_1000_samples", |b| {
        b.iter(|| {
            ws.reset();
            for (k, s) in states.iter().take(1000).enumerate() {
                ws.push(&model, &power, k as f64 * 0.004, &s[0..6], &s[6..12], &s[12..18]);
            }
            black_box(ws.energy_j(&power))
        })
    });
    c.bench_function("energy_1000_samples_batched", |b| {
        b.iter(|| {
            ws.reset();
            ws.push_samples(
                &model,
                &power,
                1000,
                |k| {
                    let s = &states[k];
                    (k as f64 * 0.004, &s[0..6], &s[6..12], &s[12..18])
                },
                |_, _| {},
            );
            black_box(ws.energy_j(&power))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
