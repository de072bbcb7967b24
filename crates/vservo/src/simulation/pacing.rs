//! The time base of a closed loop: simulated samples, or samples paced to the wall clock for
//! a head that moves in real time.
//!
//! A simulated run counts time in samples and never waits. A run on a real (or emulated)
//! camera must give each sample its real duration: the head turns at the commanded rate for
//! as long as the sample lasts, whether the loop is ready or not. [`RealTimeClock`] sleeps to
//! the start of each sample and says when it actually started, so the run can record the
//! actual period and the time each command took.

use std::time::{Duration, Instant};

use crate::error::{positive, Result};

/// When samples start, and the unit conversion between a loop's rates (per sample) and a
/// head's (per second).
pub trait SampleClock {
    /// Seconds a sample: a rate of `r` a sample is `r / sample_period` a second.
    fn sample_period(&self) -> f64;
    /// Waits until sample `k` is due (at once when it is already late) and returns when it
    /// actually started, seconds from the run's start.
    fn wait_for_sample(&mut self, k: usize) -> f64;
    /// Seconds from the run's start, now.
    fn now(&self) -> f64;
}

/// Simulated time: nothing waits, a sample starts exactly when it is due and takes no time.
/// By default one sample is one time unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulatedClock {
    k: usize,
    period: f64,
}

impl Default for SimulatedClock {
    fn default() -> Self {
        Self { k: 0, period: 1.0 }
    }
}

impl SimulatedClock {
    /// Simulated time of `period` seconds a sample (positive and finite).
    pub fn with_period(period: f64) -> Result<Self> {
        Ok(Self { k: 0, period: positive("sample period", period)? })
    }
}

impl SampleClock for SimulatedClock {
    fn sample_period(&self) -> f64 {
        self.period
    }
    fn wait_for_sample(&mut self, k: usize) -> f64 {
        self.k = k;
        self.now()
    }
    fn now(&self) -> f64 {
        self.k as f64 * self.period
    }
}

/// The wall clock: sample `k` is due `k · period` after the clock was made. A late sample is
/// not caught up by shortening the next ones: the schedule stays fixed, so one stall costs
/// one long period, not a burst of short ones.
#[derive(Debug, Clone, Copy)]
pub struct RealTimeClock {
    start: Instant,
    period: f64,
}

impl RealTimeClock {
    /// A clock of `period` seconds a sample, started now. Errors: a period that is not
    /// positive and finite, or above an hour (a typo, not a sample).
    pub fn new(period: f64) -> Result<Self> {
        positive("sample period", period)?;
        if period > 3600.0 {
            return Err(crate::error::Error::InvalidParameter {
                name: "sample period",
                value: period,
                allowed: "at most 3600 s",
            });
        }
        Ok(Self { start: Instant::now(), period })
    }
}

impl SampleClock for RealTimeClock {
    fn sample_period(&self) -> f64 {
        self.period
    }
    fn wait_for_sample(&mut self, k: usize) -> f64 {
        let due = self.start + Duration::from_secs_f64(k as f64 * self.period);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        self.now()
    }
    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simulated_time_counts_samples() {
        let mut c = SimulatedClock::default();
        assert_eq!(c.wait_for_sample(7), 7.0);
        assert_eq!(c.now(), 7.0);
        assert_eq!(c.sample_period(), 1.0);
        let mut c = SimulatedClock::with_period(0.05).unwrap();
        assert_eq!(c.wait_for_sample(4), 0.2);
        assert!(SimulatedClock::with_period(-1.0).is_err());
    }

    #[test]
    fn the_wall_clock_waits_for_the_tick_and_refuses_bad_periods() {
        let mut c = RealTimeClock::new(0.01).unwrap();
        let t = c.wait_for_sample(3);
        // Never early; the upper bound only guards against a hang on a loaded machine.
        assert!((0.03..1.0).contains(&t), "{t}");
        assert!(RealTimeClock::new(0.0).is_err());
        assert!(RealTimeClock::new(f64::NAN).is_err());
        assert!(RealTimeClock::new(1e5).is_err());
    }
}
