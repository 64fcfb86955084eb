//! Best-of-N time to read every array of a DP3-layout zarr store whole with `zarrs`.

use std::sync::Arc;
use std::time::Instant;
use zarrs::array::Array;
use zarrs::filesystem::FilesystemStore;

fn main() {
    let path = std::env::args().nth(1).expect("store");
    let reps: usize = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(5);
    let store = Arc::new(FilesystemStore::new(&path).expect("store"));
    let mut best = f64::MAX;
    for _ in 0..reps {
        let t = Instant::now();
        let mut n = 0usize;
        for name in ["/data/action", "/data/state", "/data/point_cloud"] {
            let a = Array::open(store.clone(), name).expect("open");
            let v: Vec<f32> = a
                .retrieve_array_subset_elements(&a.subset_all())
                .expect("read");
            n += v.len();
        }
        let a = Array::open(store.clone(), "/meta/episode_ends").expect("open");
        let e: Vec<i64> = a
            .retrieve_array_subset_elements(&a.subset_all())
            .expect("read");
        n += e.len();
        best = best.min(t.elapsed().as_secs_f64());
        std::hint::black_box(n);
    }
    println!(
        "zarrs: read all arrays: best {:.1} ms over {reps}",
        best * 1e3
    );
}
