//! The per-signal Kalman filters against ViSP's own outputs (golden CSVs in `data/visp/`,
//! produced by ViSP's `vpLinearKalmanFilterInstantiation`; see `data/visp/README.md`).

use vservo::estimation::{ColoredNoiseAccelerationFilter, ConstantVelocityPositionFilter, SignalFilter};

fn rows(csv: &str) -> Vec<Vec<f64>> {
    csv.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
        .collect()
}

/// Agreement to the printed precision (10 significant digits, so 1e-9 relative with a
/// floor for values printed near zero).
fn close(ours: f64, theirs: f64) -> bool {
    (ours - theirs).abs() <= 1e-9 * theirs.abs().max(1e-3) + 1e-15
}

#[test]
fn colored_noise_acceleration_reproduces_visp() {
    let data = rows(include_str!("data/visp/testKalmanAcceleration.csv"));
    assert_eq!(data.len(), 101);
    let mut f = ColoredNoiseAccelerationFilter::new(0.9, 0.2, 1e-4, 1e-6, 1e-6).unwrap();
    for row in &data {
        let z = 3.0 + 0.3 * (2.0 * std::f64::consts::PI * row[0] / 100.0).sin();
        assert!(close(z, row[1]), "measurement {z} vs {}", row[1]);
        f.filter(z).unwrap();
        let est = f.state();
        let pre = f.predicted_state();
        for (i, (ours, theirs)) in est.iter().chain(pre.iter()).zip(&row[2..8]).enumerate() {
            assert!(
                close(*ours, *theirs),
                "iteration {}, column {i}: ours {ours:.10e}, ViSP {theirs:.10e}",
                row[0]
            );
        }
    }
}

#[test]
fn constant_velocity_position_reproduces_visp() {
    let data = rows(include_str!("data/visp/testKalmanVelocity.csv"));
    assert_eq!(data.len(), 201);
    let mut filters: Vec<_> =
        (0..2).map(|_| ConstantVelocityPositionFilter::new(0.04, 1e-6, 1e-6).unwrap()).collect();
    for row in &data {
        for (i, f) in filters.iter_mut().enumerate() {
            let z = 3.0 + 2.0 * i as f64 + 0.3 * (2.0 * std::f64::consts::PI * row[0] / 200.0).sin();
            assert!(close(z, row[1 + i]), "measurement {z} vs {}", row[1 + i]);
            f.filter(z).unwrap();
            let s = f.state();
            let (pos, vel) = (row[3 + 2 * i], row[4 + 2 * i]);
            assert!(close(s[0], pos), "iteration {}, signal {i}: position {} vs {pos}", row[0], s[0]);
            assert!(close(s[1], vel), "iteration {}, signal {i}: velocity {} vs {vel}", row[0], s[1]);
        }
    }
}
