//! The loader holds a bounded number of decoded samples, however large the dataset (its own process, so
//! the process-wide counter sees only this loader).

mod common;

use satdata_trainer::loader::{DatasetInput, Loader, LoaderOptions, Mixture, decoded_rows_alive};

#[test]
fn decoded_samples_stay_within_the_bound_on_a_dataset_larger_than_the_window() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::dataset(
        &tmp.path().join("a"),
        &["xhand_right", "inspire_right"],
        6,
        4.0,
        true,
        16,
        200_000,
        None,
        5,
    );
    let m = Mixture {
        datasets: vec![DatasetInput {
            path: d,
            weight: None,
        }],
        normalization: None,
    };
    let (window, group, prefetch) = (64u64, 16u64, 2u64);
    let mut l = Loader::open(
        &m,
        LoaderOptions {
            batch_size: 32,
            window_rows: window as usize,
            prefetch: prefetch as usize,
            ..LoaderOptions::default()
        },
    )
    .unwrap();
    let rows = l.epoch_len();
    // The documented bound: (1 + prefetch) windows of at most window + group - 1 samples.
    let bound = (1 + prefetch) * (window + group - 1);
    assert!(
        rows > 5 * bound,
        "the dataset ({rows}) must be much larger than the bound ({bound})"
    );
    let mut peak = 0;
    let mut served = 0;
    for _epoch in 0..2 {
        while let Some(b) = l.next_batch().unwrap() {
            served += b.size as u64;
            peak = peak.max(decoded_rows_alive() as u64);
        }
    }
    assert_eq!(served, 2 * rows);
    assert!(peak <= bound, "peak {peak} decoded samples, bound {bound}");
    assert!(peak >= window, "the window is really held ({peak})");
    drop(l);
    // Decoding threads finish their windows, then everything is released.
    for _ in 0..100 {
        if decoded_rows_alive() == 0 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert_eq!(decoded_rows_alive(), 0);
}
