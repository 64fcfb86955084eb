//! The loader holds a bounded number of decoded samples, however large the dataset, and its index of the
//! dataset costs a few hundred bytes per row group (its own process, so the process-wide counters see only
//! these loaders; the tests take turns).

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicIsize, Ordering};

use satdata_format::shard::Dataset;
use satdata_trainer::loader::{DatasetInput, Loader, LoaderOptions, Mixture, decoded_rows_alive};

/// The system allocator, counting the bytes alive.
struct Counting;

static LIVE: AtomicIsize = AtomicIsize::new(0);
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as isize, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as isize, Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_add(
            new_size as isize - layout.size() as isize,
            Ordering::Relaxed,
        );
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn mixture(path: std::path::PathBuf) -> Mixture {
    Mixture {
        datasets: vec![DatasetInput { path, weight: None }],
        normalization: None,
    }
}

/// Heap bytes an open loader holds for `dataset` (opened, not yet read), and the dataset's row groups.
fn open_cost(dataset: &std::path::Path) -> (isize, usize) {
    let groups = Dataset::open(dataset)
        .unwrap()
        .manifest
        .shards
        .iter()
        .map(|s| s.row_groups)
        .sum();
    let options = LoaderOptions {
        batch_size: 8,
        prefetch: 0,
        ..LoaderOptions::default()
    };
    let before = LIVE.load(Ordering::Relaxed);
    let loader = Loader::open(&mixture(dataset.to_path_buf()), options).unwrap();
    let cost = LIVE.load(Ordering::Relaxed) - before;
    drop(loader);
    (cost, groups)
}

#[test]
fn an_open_loader_holds_a_few_hundred_bytes_per_row_group() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    // Row groups of 2 rows in shards of about 20 KB: the index of row groups and shards, not the samples,
    // is what grows.
    let make = |name: &str, episodes: usize| {
        common::dataset(
            &tmp.path().join(name),
            &["xhand_right"],
            episodes,
            2.0,
            false,
            2,
            20_000,
            None,
            1,
        )
    };
    let (small, large) = (make("small", 2), make("large", 16));
    // The decoding pool and other process-wide state are made on the first open.
    open_cost(&small);
    let (a, ga) = open_cost(&small);
    let (b, gb) = open_cost(&large);
    assert!(gb >= 4 * ga, "{ga} and {gb} row groups");
    let per_group = (b - a) / (gb - ga) as isize;
    // Parquet's parsed footer alone is 424 bytes per column chunk, 23 columns per row group, and each
    // shard's schema about 12 KB.
    assert!(
        per_group < 1500,
        "{per_group} bytes per row group ({a} for {ga} row groups, {b} for {gb})"
    );
    println!("an open loader: {per_group} bytes per row group ({a} B for {ga}, {b} B for {gb})");
}

#[test]
fn decoded_samples_stay_within_the_bound_on_a_dataset_larger_than_the_window() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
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
    let m = mixture(d);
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
