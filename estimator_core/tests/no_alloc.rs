//! The per-sample path (regressor + known/unknown split + RLS + capture switch, with the
//! prefilter or the noise weighting; or the trajectory fit) allocates nothing, and neither does encoding a
//! checkpoint: counted with a global allocator over thousands of samples, on the test's own
//! thread only (the test harness's threads allocate whenever they like).

mod common;

use estimator_core::Estimator;
use shared_types::ModelFile;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;
thread_local! {
    // per thread: only the test's own allocations count, not those of the test harness's
    // threads (its main thread allocates when it first waits for the result, which a loaded
    // machine may schedule after the counting has begun)
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    if COUNTING.with(Cell::get) {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn estimator_step_allocates_nothing_over_thousands_of_samples() {
    // with the regressor prefilter, so its path is counted too
    allocates_nothing(&common::model_with_prefilter());
}

#[test]
fn noise_weighted_step_allocates_nothing_over_thousands_of_samples() {
    allocates_nothing(&common::model_with_noise());
}

#[test]
fn step_with_an_unknown_com_allocates_nothing_over_thousands_of_samples() {
    // the first-moment columns, the re-centring at capture, the mapped sigmas and the
    // excitation mask, with and without the noise weighting
    for noise in ["", common::NOISE] {
        let text = common::MODEL.replace(
            "estimate = [\"base.mass\", \"base.izz\", \"link3.mass\", \"link3.izz\"]",
            "estimate = [\"base.mass\", \"base.izz\", \"link3.mass\", \"link3.izz\", \
             \"link3.com_x\", \"link3.com_y\"]",
        );
        let model =
            ModelFile::parse(&format!("{text}{noise}"), std::path::Path::new("com.toml")).unwrap();
        allocates_nothing(&model);
    }
}

#[test]
fn trajectory_step_allocates_nothing_over_thousands_of_samples() {
    // the moving-horizon fit: bootstrap passes, window slides, the capture restart
    allocates_nothing(&common::model_with_trajectory());
}

fn allocates_nothing(model: &ModelFile) {
    let samples = common::samples(6000, Some(3000));
    let mut est = Estimator::new(model).unwrap();
    let mut poisoned = samples[10];
    poisoned.ddq[4] = f64::NAN;

    let fingerprint = estimator_core::checkpoint::model_fingerprint(model);
    let mut checkpoint = vec![0u8; estimator_core::checkpoint::CHECKPOINT_CAPACITY];

    let before = ALLOCATIONS.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    let mut captures = 0;
    let mut rejected = 0;
    let mut checkpoint_bytes = 0;
    for (tick, s) in samples.iter().enumerate() {
        captures += usize::from(est.step(s).unwrap().captured_now);
        let _ = est.not_excited_mask();
        rejected += usize::from(est.step(&poisoned).is_err());
        if tick % 100 == 0 {
            checkpoint_bytes = est
                .encode_checkpoint(fingerprint, tick as u64, s.t, &mut checkpoint)
                .unwrap()
                .len();
        }
    }
    COUNTING.with(|c| c.set(false));
    let allocations = ALLOCATIONS.with(Cell::get) - before;

    assert_eq!(allocations, 0, "allocations in the per-sample path");
    assert_eq!(captures, 1);
    assert!(checkpoint_bytes > 100);
    assert_eq!(rejected, samples.len());
    assert_eq!(est.phase(), estimator_core::Phase::PostCapture);
}
