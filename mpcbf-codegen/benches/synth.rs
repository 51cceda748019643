//! Build-time costs: synthesizing every spec's invariant sets (verification
//! included) and re-verifying a cached certificate, which is all a build
//! does while the spec is unchanged.
//!
//! Run with `cargo bench -p mpcbf-codegen --bench synth`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use mpcbf_codegen::certify::synth::{Options, synthesize};
use mpcbf_codegen::certify::verify::verify;

fn load(name: &str) -> mpcbf_dsl::Problem {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap();
    let path = root.join("specs").join(name);
    mpcbf_dsl::compile(&std::fs::read_to_string(path).unwrap(), name).unwrap()
}

fn bench(c: &mut Criterion) {
    let specs = [
        "linear2d",
        "double_integrator",
        "superellipse",
        "quadrotor",
        "van_der_pol",
        "van_der_pol_robust",
        "rigid_body",
    ];
    let mut g = c.benchmark_group("synthesize");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(20))
        .warm_up_time(Duration::from_secs(1));
    for name in specs {
        let p = load(&format!("{name}.mpcbf"));
        g.bench_function(name, |b| {
            b.iter(|| synthesize(black_box(&p), &Options::default()).unwrap())
        });
    }
    // A polynomial feedback (degree 1), as the committed Van der Pol
    // certificate was made.
    for name in ["van_der_pol", "rigid_body"] {
        let p = load(&format!("{name}.mpcbf"));
        let opts = Options {
            feedback_degree: 1,
            ..Options::default()
        };
        g.bench_function(format!("{name}/feedback_degree_1"), |b| {
            b.iter(|| synthesize(black_box(&p), &opts).unwrap())
        });
    }
    g.finish();

    let mut g = c.benchmark_group("verify_cached");
    for name in specs {
        let p = load(&format!("{name}.mpcbf"));
        let cert = synthesize(&p, &Options::default()).unwrap().0.into_inner();
        g.bench_function(name, |b| {
            b.iter(|| verify(black_box(&p), cert.clone()).unwrap())
        });
    }
    // The committed polynomial certificates, as a build reuses them.
    for name in ["van_der_pol", "rigid_body"] {
        let p = load(&format!("{name}.mpcbf"));
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .unwrap()
            .join(format!("specs/{name}.cert.json"));
        let cert = mpcbf_codegen::certify::certificate::read(&path).unwrap();
        g.bench_function(format!("{name}/committed"), |b| {
            b.iter(|| verify(black_box(&p), cert.clone()).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
