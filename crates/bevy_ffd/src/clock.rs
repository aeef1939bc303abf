//! [`FfdCpuTime`]: the CPU time the plugin's systems take, measured by each system around
//! its own work (so it holds neither the scheduler's time nor other systems').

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

/// Time accumulated in the frame under way.
#[derive(Resource, Default)]
pub(crate) struct Clock(Duration);

/// Adds the time until it is dropped to the frame's clock.
pub(crate) struct Timed<'a> {
    clock: &'a mut Clock,
    start: Instant,
}

impl Clock {
    /// Starts timing a system: keep the guard until the system returns.
    pub(crate) fn start(&mut self) -> Timed<'_> {
        Timed {
            clock: self,
            start: Instant::now(),
        }
    }
}

impl Drop for Timed<'_> {
    fn drop(&mut self) {
        self.clock.0 += self.start.elapsed();
    }
}

/// In `First`: publishes the frame that just ended.
pub(crate) fn publish(mut clock: ResMut<Clock>, mut out: ResMut<FfdCpuTime>) {
    let last_frame = std::mem::take(&mut clock.0);
    out.set_if_neq(FfdCpuTime { last_frame });
}
