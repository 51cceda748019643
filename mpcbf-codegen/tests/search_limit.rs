//! The E1004 search for the largest disturbance a failed robust point
//! passes (`synth::Options::search_limit`, `notice`): each probe is told as
//! it finishes, with its scale, its verdict and the time, and the search
//! stops after the probe that reaches the limit, saying so in the cause.

use std::sync::{Arc, Mutex};

use mpcbf_codegen::certify::synth::{self, Cause, NoticeHook, Options};

fn failure(limit: std::time::Duration) -> (Cause, Vec<String>) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let spec = root.join("tests/unsynthesizable/disturbance_too_large.mpcbf");
    let p = mpcbf_dsl::compile(&std::fs::read_to_string(&spec).unwrap(), "lag").unwrap();
    let lines = Arc::new(Mutex::new(Vec::new()));
    let sink = lines.clone();
    let opts = Options {
        search_limit: limit,
        notice: Some(NoticeHook(Arc::new(move |l: &str| {
            sink.lock().unwrap().push(l.to_string())
        }))),
        ..Default::default()
    };
    let err = synth::synthesize(&p, &opts).expect_err("E1004");
    let cause = err.failures.into_iter().next().unwrap().cause;
    let lines = lines.lock().unwrap().clone();
    (cause, lines)
}

#[test]
fn the_search_is_told_probe_by_probe_and_stops_at_its_limit() {
    let (cause, lines) = failure(std::time::Duration::from_secs(30));
    let Cause::DisturbanceTooLarge {
        largest: Some((scale, _)),
        stopped: None,
        ..
    } = cause
    else {
        panic!("{cause:?}")
    };
    assert_eq!(lines.len(), 6, "{lines:#?}");
    assert!(lines[0].contains("`origin`: the disturbance scaled by 0.015625 passes (probe 1 of 6"));
    assert!(lines.iter().all(|l| l.ends_with(" s)")), "{lines:#?}");
    // The bisection's answer, to its resolution (1/64 … 1 in six probes).
    assert!((0.5..0.6).contains(&scale), "{scale}");

    let (cause, lines) = failure(std::time::Duration::ZERO);
    let Cause::DisturbanceTooLarge {
        largest: Some((scale, _)),
        stopped: Some(limit),
        ..
    } = &cause
    else {
        panic!("{cause:?}")
    };
    assert_eq!(
        (lines.len(), *scale, *limit),
        (1, 1.0 / 64.0, 0.0),
        "{lines:#?}"
    );
    let text = cause.to_string();
    assert!(
        text.contains("the search stopped at its limit of 0 s")
            && text.contains("--search-seconds"),
        "{text}"
    );
}
