//! The per-sample path allocates nothing: a counting global allocator watches 9D updates
//! with every feature on (position model, prediction, magnetometer calibration).
#![allow(unsafe_code)] // a GlobalAlloc implementation is unsafe by definition

use otolith::kinematics::PositionMethod;
use otolith::{Params, Tracker};
use otolith_sim::{simulate, SimConfig};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;
static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn updates_and_predictions_do_not_allocate() {
    let recording = simulate(&SimConfig::default().with_duration_s(20.0));
    let mut tracker = Tracker::new(Params { position: Some(PositionMethod::Torso), ..Params::default() }).unwrap();
    COUNTING.store(true, Ordering::SeqCst);
    for sample in &recording.samples {
        std::hint::black_box(tracker.update(sample));
        std::hint::black_box(tracker.predict(0.02).ok());
    }
    COUNTING.store(false, Ordering::SeqCst);
    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), 0, "the per-sample path allocated");
}
