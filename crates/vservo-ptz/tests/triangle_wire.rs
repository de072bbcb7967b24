//! The paper-000 triangle loop over the wire: the simulated world supplies the object, the
//! emulator on 127.0.0.1 (VISCA over IP, Pelco-D over TCP) the head, in real time. Beside the
//! ideal head's run of the same seed, no run is lost and the MSE stays within the bound the
//! head's deviation from the commanded motion implies (derived at [`wire_bound`]).

use std::time::Duration;

use vservo::robot::PanTiltHead;
use vservo::simulation::{Condition, HeadRun, RealTimeClock, RunRecord, TriangleConfig, CONDITIONS};
use vservo_ptz::{EmulatedProtocol, Emulator, EmulatorConfig, PtzHead, SpeedTable};

/// Seconds a sample (the scenario file's `sample_period`).
const PERIOD: f64 = 0.05;

/// A run over `protocol` against a fresh emulator (its acceleration limit `acceleration`
/// degrees/s², or its default).
fn run_over(
    protocol: EmulatedProtocol,
    acceleration: Option<f64>,
    config: &TriangleConfig,
    condition: Condition,
    seed: u64,
) -> HeadRun {
    let (scheme, table) = match protocol {
        EmulatedProtocol::ViscaUdp => ("visca-udp", "emulated-triangle-visca"),
        EmulatedProtocol::PelcoTcp => ("pelco-d-tcp", "emulated-triangle-pelco-d"),
        EmulatedProtocol::ViscaTcp => ("visca-tcp", "emulated-triangle-visca"),
    };
    let mut emulator = EmulatorConfig::new(protocol, SpeedTable::load(table).unwrap());
    if let Some(a) = acceleration {
        emulator.acceleration = a;
    }
    let camera = Emulator::start(emulator).unwrap();
    let url = format!("{scheme}://{}?table={table}", camera.local_addr());
    let kinematics = PanTiltHead::new(config.l1, config.l2).unwrap();
    let mut head = PtzHead::open(&url, kinematics, Duration::from_millis(250)).unwrap();
    let q0 = head.goto_joints(config.initial_joints, Duration::from_secs(10)).unwrap();
    // At the initial joints up to the position unit (1/14.4° VISCA, 0.01° Pelco-D).
    assert!((q0 - config.initial_joints).amax() < 0.1_f64.to_radians(), "{q0:?}");
    let mut clock = RealTimeClock::new(PERIOD).unwrap();
    let run = config.run_with_head(condition, seed, &mut head, &mut clock).unwrap();
    assert_eq!(head.watchdog_stops(), 0, "{url}: the loop stalled");
    run
}

/// The bound on the wire run's MSE, from the ideal run's and what the head did.
///
/// Let `u_k` be the law's rates (rad/sample) and `Δq_k = q_k+1 − q_k` the joints' motion read
/// from the camera; the head's deviation is `d_k = Δq_k − u_k`: the speed step's error
/// (applied − commanded) over the sample, the latency `δ` during which the previous command
/// still drives the head (`δ/T · (a_k−1 − a_k)`), and the acceleration limit. On the ideal
/// head `d = 0`. The image error obeys `e_k+1 = (1 − λ) e_k + w_k + L_k d_k` (`L_k` the point
/// Jacobian in the joints, `w_k` what the law does not cancel, common to both runs to first
/// order), so the difference of the two runs is `d` filtered by `1 / (1 − (1 − λ) z⁻¹)`,
/// whose impulse response sums to `1/λ`: by Young's inequality `RMS(δe) <= RMS(|L d|) / λ`,
/// and by the triangle inequality `√MSE_wire <= √MSE_ideal + RMS(|L d|) / λ`.
///
/// Also returns `RMS(|L d|)` and its parts: the speed steps `a_k − u_k` (`a` the applied
/// rate), the latency `δ_k/T · (a_k−1 − a_k)` (an upper estimate: `δ` runs to the end of the
/// step's exchanges, after the drive has reached the camera), and the rest (the acceleration
/// limit, the sensing's timing), each as `RMS(|L ·|)`.
fn wire_bound(config: &TriangleConfig, ideal: &RunRecord, wire: &HeadRun) -> (f64, [f64; 4]) {
    let kinematics = PanTiltHead::new(config.l1, config.l2).unwrap();
    let s = &wire.record.samples;
    let mut sums = [0.0; 4];
    for k in 0..s.len() - 1 {
        let d = (s[k + 1].joints - s[k].joints) - wire.steps[k].commanded;
        let steps = s[k].joint_rates - wire.steps[k].commanded;
        let previous = if k == 0 { s[k].joint_rates } else { s[k - 1].joint_rates };
        let latency = wire.steps[k].latency / PERIOD * (previous - s[k].joint_rates);
        let l = kinematics.point_jacobian(&s[k].joints, s[k].point, s[k].depth_true).unwrap();
        for (sum, part) in sums.iter_mut().zip([d, steps, latency, d - steps - latency]) {
            *sum += (l * part).norm_squared();
        }
    }
    let rms = sums.map(|v| (v / (s.len() - 1) as f64).sqrt());
    let bound = (ideal.mse().sqrt() + rms[0] / config.gain).powi(2);
    (bound, rms)
}

/// RMS of `|commanded − applied|` (rad/sample): the speed steps' share of `d`.
fn quantization_rms(wire: &HeadRun) -> f64 {
    let s = &wire.record.samples;
    let sum: f64 = s.iter().zip(&wire.steps).map(|(s, t)| (t.commanded - s.joint_rates).norm_squared()).sum();
    (sum / s.len() as f64).sqrt()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn check(
    protocol: EmulatedProtocol,
    acceleration: Option<f64>,
    config: &TriangleConfig,
    condition: Condition,
    seed: u64,
) -> [f64; 5] {
    let ideal = config.run(condition, seed).unwrap();
    let wire = run_over(protocol, acceleration, config, condition, seed);
    let r = &wire.record;
    assert!(r.lost.is_none(), "{protocol:?} {}: lost {:?}", condition.name(), r.lost);
    assert_eq!(r.samples.len(), config.samples);
    assert_eq!(wire.steps.len(), config.samples);
    let (bound, parts) = wire_bound(config, &ideal, &wire);
    let latency = median(wire.steps.iter().map(|s| s.latency).collect());
    let q = quantization_rms(&wire);
    eprintln!(
        "{protocol:?} (acceleration {acceleration:?}) {}: MSE ideal {:.5}, wire {:.5}, bound {:.5} \
         (RMS |L d| {:.5}: steps {:.5}, latency {:.5}, rest {:.5}); quantization RMS {:.5} \
         rad/sample, median latency {:.2} ms",
        condition.name(),
        ideal.mse(),
        r.mse(),
        bound,
        parts[0],
        parts[1],
        parts[2],
        parts[3],
        q,
        1e3 * latency
    );
    assert!(r.mse() <= bound, "{protocol:?} {}: MSE {} over the bound {bound}", condition.name(), r.mse());
    // The steps did act: a wire run is not the ideal run replayed.
    assert!(q > 0.0);
    [ideal.mse(), r.mse(), bound, q, latency]
}

/// CI: the first 100 samples (5 s a run) of distance_motion, over each protocol.
#[test]
fn the_triangle_runs_over_visca_ip_and_pelco_d_tcp_within_the_bound() {
    let mut config = TriangleConfig::paper();
    config.samples = 100;
    check(EmulatedProtocol::ViscaUdp, None, &config, Condition::DistanceMotion, 1);
    check(EmulatedProtocol::PelcoTcp, None, &config, Condition::DistanceMotion, 1);
}

/// The README's figures: the whole triangle (600 samples, 30 s a run), the four conditions,
/// over both protocols, and over VISCA-IP with no acceleration limit (10⁶ °/s²) to separate
/// its cost (about 6 minutes):
/// `cargo test --release -p vservo-ptz --test triangle_wire -- --ignored --nocapture`.
#[test]
#[ignore]
fn the_full_triangle_over_both_protocols() {
    let config = TriangleConfig::paper();
    println!("| condition | MSE ideal head | MSE VISCA-IP | bound | MSE Pelco-D-TCP | bound | VISCA-IP, no acceleration limit |");
    for condition in CONDITIONS {
        let v = check(EmulatedProtocol::ViscaUdp, None, &config, condition, 1);
        let p = check(EmulatedProtocol::PelcoTcp, None, &config, condition, 1);
        let f = check(EmulatedProtocol::ViscaUdp, Some(1e6), &config, condition, 1);
        println!(
            "| {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | quantization {:.5} / {:.5} rad/sample, latency {:.2} / {:.2} ms",
            condition.name(),
            v[0],
            v[1],
            v[2],
            p[1],
            p[2],
            f[1],
            v[3],
            p[3],
            1e3 * v[4],
            1e3 * p[4]
        );
    }
}
