//! Retargeting a frame allocates nothing: forward kinematics, Jacobians and the solver run on buffers made
//! when the retargeter is built. (A counting allocator in this test binary checks it.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use satdata::codebook::Codebook;
use satdata::retarget::Hand;
use satdata::retarget::config::{Method, RetargetConfig};
use satdata::retarget::retargeter::Retargeter;
use satdata::retarget::synthetic::{SyntheticOptions, synthetic_hand};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn retargeting_a_frame_does_not_allocate() {
    let cb = Codebook::builtin().unwrap();
    let cfg = RetargetConfig::builtin("xhand_right").unwrap();
    let emb = cb.embodiment("xhand_right").unwrap();
    let model = Arc::new(cfg.load_model(emb).unwrap());
    let syn = synthetic_hand(
        &cfg,
        &model,
        Hand::Right,
        &SyntheticOptions {
            frames: 50,
            rate: 30.0,
            seed: 1,
            noise: 0.001,
        },
    )
    .unwrap();
    for method in [Method::Vector, Method::DexPilot, Method::Position] {
        let mut r = Retargeter::new(&cfg, model.clone(), emb, Some(method)).unwrap();
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        let mut iterations = 0;
        for w in &syn.world {
            iterations += r.retarget_world(w).unwrap().iterations;
        }
        let after = ALLOCATIONS.load(Ordering::Relaxed);
        assert!(
            iterations > 50,
            "{method:?}: the solver ran ({iterations} iterations)"
        );
        assert_eq!(
            after - before,
            0,
            "{method:?}: {} allocations in 50 frames",
            after - before
        );
    }
}
