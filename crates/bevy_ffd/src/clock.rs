//! [`FfdCpuTime`]: the CPU time the plugin's systems take, measured by each system around
//! its own work (so it holds neither the scheduler's time nor other systems').

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use bevy::prelude::*;

/// CPU time the plugin's systems took in the last complete frame: all of
/// [`FfdSystems`](crate::FfdSystems), and, with [`FfdGpuPlugin`](crate::gpu), the GPU
/// path's systems (its picking set in `PreUpdate` included).
#[derive(Resource, Reflect, Default, Debug, Clone, Copy, PartialEq)]
#[reflect(Resource, Default, Debug)]
pub struct FfdCpuTime {
    /// The sum over the plugin's systems in the last frame.
    pub last_frame: Duration,
}

/// Time accumulated in the frame under way, in nanoseconds. Atomic, so that the systems
/// timing themselves read it as `Res` and the scheduler may run them side by side (a
/// `ResMut` would serialise every system of the plugin).
#[derive(Resource, Default)]
pub(crate) struct Clock(AtomicU64);

/// Adds the time until it is dropped to the frame's clock.
pub(crate) struct Timed<'a> {
    clock: &'a Clock,
    start: Instant,
}

impl Clock {
    /// Starts timing a system: keep the guard until the system returns.
    pub(crate) fn start(&self) -> Timed<'_> {
        Timed {
            clock: self,
            start: Instant::now(),
        }
    }
}

impl Drop for Timed<'_> {
    fn drop(&mut self) {
        let nanos = u64::try_from(self.start.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.clock.0.fetch_add(nanos, Ordering::Relaxed);
    }
}

/// In `First`: publishes the frame that just ended.
pub(crate) fn publish(clock: Res<Clock>, mut out: ResMut<FfdCpuTime>) {
    let last_frame = Duration::from_nanos(clock.0.swap(0, Ordering::Relaxed));
    out.set_if_neq(FfdCpuTime { last_frame });
}
