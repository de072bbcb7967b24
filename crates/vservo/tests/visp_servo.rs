//! vservo's servo task against ViSP's own runs (`tests/data/visp/`, see its README):
//! `servoSimuPoint2DCamVelocity1` (one point, desired interaction matrix) and
//! `servoSimuFourPoints2DCamVelocity` (four points, mean interaction matrix, twist clamping).
//! Same models, so the same numbers at every iteration, to the precision ViSP printed.

use nalgebra::{DVector, Isometry3, Matrix6, Point3, Vector6};
use vservo::camera::NormalizedPoint;
use vservo::feature::{InteractionMatrix, PointFeature};
use vservo::robot::{FreeCamera, Robot};
use vservo::servo::{project_points, Gain, InteractionMatrixChoice, ServoTask};

/// ViSP's simulated camera period. Nominally 40 ms, but `vpRobotSimulator` initialises it
/// from the *float* literal `0.040f`, so it is `(double)0.040f = 0.039999999105930328` s.
/// With exactly 0.040 the runs drift from ViSP's by about 7e-10 (relative) an iteration; see
/// `exact_40_ms_drifts_from_visp`.
const DT: f64 = 0.040f32 as f64;

/// One iteration of the simulation, as logged.
struct Row {
    features: Vec<PointFeature>,
    error_squared_norm: f64,
    unsaturated: Vector6<f64>,
    excess_axes: [bool; 6],
}

/// ViSP's loop: measure the features at the current pose, compute the law, move the camera
/// by exp(v dt) after the simulator's saturation.
fn simulate(
    object: &[Point3<f64>],
    c_m_o_start: Isometry3<f64>,
    desired: Vec<PointFeature>,
    choice: InteractionMatrixChoice,
    iterations: usize,
    dt: f64,
) -> (Vec<Row>, InteractionMatrix, DVector<f64>) {
    let mut camera = FreeCamera::new(Isometry3::identity());
    let w_m_o = camera.camera_pose() * c_m_o_start;
    let limits = Vector6::new(1.0, 1.0, 1.0, 90f64.to_radians(), 90f64.to_radians(), 90f64.to_radians());
    let mut task = ServoTask::<PointFeature, 6>::new(desired, choice, Gain::constant(1.0).unwrap())
        .unwrap()
        .with_command_limits(limits)
        .unwrap();
    let mut rows = Vec::new();
    for _ in 0..iterations {
        let c_m_o = camera.camera_pose().inverse() * w_m_o;
        let features = project_points(&c_m_o, object).unwrap();
        task.set_features(features.clone()).unwrap();
        let (step, report) = task.step(&mut camera, dt).unwrap();
        // The task's limits are the camera's: the camera has nothing left to clamp.
        assert_eq!(report.rate_scale, 1.0);
        assert_eq!(step.diagnostics.rank, step.diagnostics.error.len().min(6));
        rows.push(Row {
            features,
            error_squared_norm: step.diagnostics.error_squared_norm,
            unsaturated: step.diagnostics.unsaturated_command,
            excess_axes: step.diagnostics.saturated_axes,
        });
    }
    // The task's last interaction matrix and error, as ViSP's `task.print()` shows them.
    (rows, task.interaction_matrix().unwrap(), task.error().unwrap())
}

/// Half a unit in the last digit ViSP printed (`1.2656` → 5e-5, `9.48307e-12` → 5e-18).
fn half_unit_last_digit(printed: &str) -> f64 {
    let (mantissa, exponent) = match printed.split_once(['e', 'E']) {
        Some((m, e)) => (m, e.parse::<i32>().unwrap()),
        None => (printed, 0),
    };
    let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len()) as i32;
    0.5 * 10f64.powi(exponent - decimals)
}

/// Checks `ours` against ViSP's printed value: within 1e-6 relative or 1e-12 absolute, or,
/// when ViSP printed fewer digits than that, within its rounding. Returns the relative
/// deviation.
fn check(what: &str, iteration: usize, ours: f64, printed: &str) -> f64 {
    let visp: f64 = printed.parse().unwrap();
    let dev = (ours - visp).abs();
    // ViSP's printed value is itself rounded: its half unit in the last digit adds to the tolerance.
    let allowed = (1e-6 * visp.abs()).max(1e-12) + half_unit_last_digit(printed) * (1.0 + 1e-9);
    assert!(
        dev <= allowed,
        "{what}, iteration {iteration}: vservo {ours:e}, ViSP {printed} (|diff| {dev:e})"
    );
    if visp == 0.0 {
        dev
    } else {
        dev / visp.abs()
    }
}

fn data(name: &str) -> String {
    let path = format!("{}/tests/data/visp/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// `|| s - s* || = ...` lines of a ViSP stdout.
fn stdout_sumsq(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut iteration = 0;
    for line in text.lines() {
        if let Some(n) = line.strip_prefix("---------------------------------------------") {
            iteration = n.trim().parse().unwrap();
        } else if let Some(v) = line.strip_prefix("|| s - s* || = ") {
            out.push((iteration, v.trim().to_string()));
        }
    }
    out
}

#[test]
fn one_point_desired_interaction_matrix_matches_visp() {
    let object = [Point3::origin()];
    let desired = vec![PointFeature::new(NormalizedPoint::new(0.0, 0.0), 1.0).unwrap()];
    let (rows, _, _) = simulate(
        &object,
        Isometry3::translation(0.1, 0.2, 2.0),
        desired,
        InteractionMatrixChoice::Desired,
        100,
        DT,
    );

    // The replica CSV: x, y, Z, ||e||² and v, 10 significant digits.
    let csv = data("servoSimuPoint2DCamVelocity1.replica.csv");
    let mut max_rel = 0f64;
    let mut n = 0;
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let i: usize = f[0].parse().unwrap();
        let row = &rows[i - 1];
        let p = &row.features[0];
        check("x", i, p.point.x, f[1]);
        check("y", i, p.point.y, f[2]);
        check("Z", i, p.depth, f[3]);
        max_rel = max_rel.max(check("||e||²", i, row.error_squared_norm, f[4]));
        for c in 0..6 {
            check("v", i, row.unsaturated[c], f[5 + c]);
        }
        assert!(!row.excess_axes.iter().any(|&b| b), "no clamping in this run");
        n += 1;
    }
    assert_eq!(n, 100);
    // ViSP's own stdout (6 significant digits).
    let printed = stdout_sumsq(&data("servoSimuPoint2DCamVelocity1.stdout.txt"));
    assert_eq!(printed.len(), 100);
    for (i, v) in &printed {
        check("||e||² (stdout)", *i, rows[i - 1].error_squared_norm, v);
    }
    println!("one point: max relative deviation of ||e||² from ViSP's replica CSV {max_rel:.3e}");
    assert!(max_rel < 1e-6);
}

#[test]
fn four_points_mean_interaction_matrix_with_clamping_matches_visp() {
    let object = [
        Point3::new(-1.0, -1.0, 0.0),
        Point3::new(1.0, -1.0, 0.0),
        Point3::new(1.0, 1.0, 0.0),
        Point3::new(-1.0, 1.0, 0.0),
    ];
    let desired = [(-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1)]
        .iter()
        .map(|&(x, y)| PointFeature::new(NormalizedPoint::new(x, y), 1.0).unwrap())
        .collect();
    let (rows, last_l, last_e) = simulate(
        &object,
        Isometry3::translation(0.1, 0.2, 2.0),
        desired,
        InteractionMatrixChoice::Mean,
        1500,
        DT,
    );

    let csv = data("servoSimuFourPoints2DCamVelocity.sumsq.csv");
    let mut max_rel = 0f64;
    let mut clamped = 0;
    let mut max_digits = 0f64;
    let mut n = 0;
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let i: usize = f[0].parse().unwrap();
        let row = &rows[i - 1];
        max_rel = max_rel.max(check("||e||²", i, row.error_squared_norm, f[1]));
        let visp: f64 = f[1].parse().unwrap();
        max_digits =
            max_digits.max((row.error_squared_norm - visp).abs() / (2.0 * half_unit_last_digit(f[1])));
        let excess = f.get(2).map_or("", |s| s.trim());
        // ViSP prints "Excess velocity" exactly when a component is over its limit; only vz
        // ever is, over iterations 1-104.
        assert_eq!(row.excess_axes, [false, false, !excess.is_empty(), false, false, false], "iteration {i}");
        if !excess.is_empty() {
            check("vz before saturation", i, row.unsaturated[2], excess);
            clamped += 1;
        }
        n += 1;
    }
    assert_eq!((n, clamped), (1500, 104));
    // Final state as ViSP printed it: Z = 9.99989, x = ±0.100001.
    let last = &rows[1499].features;
    for p in last {
        check("final Z", 1500, p.depth, "9.99989");
        check("final |x|", 1500, p.point.x.abs(), "0.100001");
    }
    // ViSP's final `task.print()` (10 significant digits): the mean interaction matrix and
    // the error vector, whose components are ~1e-6 after 1500 iterations.
    let excerpt = data("servoSimuFourPoints2DCamVelocity.stdout-excerpt.txt");
    let lines: Vec<&str> = excerpt.lines().collect();
    let at = lines.iter().rposition(|l| l.starts_with("Interaction Matrix Ls")).unwrap();
    for r in 0..8 {
        for (c, v) in lines[at + 1 + r].split_whitespace().enumerate() {
            check(&format!("final L[{r}][{c}]"), 1500, last_l[(r, c)], v);
        }
    }
    let at = lines.iter().rposition(|l| l.starts_with("Error vector")).unwrap();
    let mut max_e_rel = 0f64;
    for (i, v) in lines[at + 1].split_whitespace().enumerate() {
        max_e_rel = max_e_rel.max(check(&format!("final e[{i}]"), 1500, last_e[i], v));
    }
    println!("four points: final error vector within {max_e_rel:.3e} (relative) of ViSP's");
    println!(
        "four points: max relative deviation of ||e||² from ViSP's printed values {max_rel:.3e}, \
         {max_digits:.3} units of the last printed digit"
    );
    // ViSP printed 6 significant digits: every value is ours correctly rounded.
    assert!(max_digits <= 0.5 + 1e-6);
}

/// The same four-point run, commanded without the task's limits: FreeCamera's own clamp
/// gives the same trajectory (the two limits agree).
#[test]
fn camera_clamp_alone_gives_the_same_four_point_run() {
    let object = [
        Point3::new(-1.0, -1.0, 0.0),
        Point3::new(1.0, -1.0, 0.0),
        Point3::new(1.0, 1.0, 0.0),
        Point3::new(-1.0, 1.0, 0.0),
    ];
    let desired: Vec<PointFeature> = [(-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1)]
        .iter()
        .map(|&(x, y)| PointFeature::new(NormalizedPoint::new(x, y), 1.0).unwrap())
        .collect();
    let mut camera = FreeCamera::new(Isometry3::identity());
    let w_m_o = Isometry3::translation(0.1, 0.2, 2.0);
    let mut task =
        ServoTask::<_, 6>::new(desired, InteractionMatrixChoice::Mean, Gain::constant(1.0).unwrap()).unwrap();
    let mut first = None;
    for _ in 0..200 {
        let c_m_o = camera.camera_pose().inverse() * w_m_o;
        task.set_features(project_points(&c_m_o, &object).unwrap()).unwrap();
        let step = task.compute_control(&Matrix6::identity()).unwrap();
        let report = camera.step(&step.command, DT).unwrap();
        first.get_or_insert((step.command[2], report.rate_scale));
    }
    let (vz, scale) = first.unwrap();
    assert!((vz - -2.28571).abs() < 5e-6, "vz {vz}");
    assert!((scale - 1.0 / 2.28571).abs() < 1e-5);
}

/// The finding behind [`DT`]: with exactly 40 ms, vservo drifts from ViSP's replica by a
/// relative ~7e-10 per iteration in `x` (ViSP moves 2.2e-8 less each step), with ViSP's
/// float period it agrees to the CSV's 10 printed digits.
#[test]
fn exact_40_ms_drifts_from_visp() {
    let object = [Point3::origin()];
    let desired = || vec![PointFeature::new(NormalizedPoint::new(0.0, 0.0), 1.0).unwrap()];
    let start = Isometry3::translation(0.1, 0.2, 2.0);
    let (exact, _, _) = simulate(&object, start, desired(), InteractionMatrixChoice::Desired, 100, 0.040);
    let (float, _, _) = simulate(&object, start, desired(), InteractionMatrixChoice::Desired, 100, DT);
    let csv = data("servoSimuPoint2DCamVelocity1.replica.csv");
    let last: Vec<f64> = csv.lines().last().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    let rel = |ours: f64| (ours - last[1]).abs() / last[1];
    let (d_exact, d_float) = (rel(exact[99].features[0].point.x), rel(float[99].features[0].point.x));
    println!("x at iteration 100: relative deviation {d_exact:.3e} with 0.040 s, {d_float:.3e} with (double)0.040f");
    assert!(d_exact > 5e-8, "{d_exact:e}");
    assert!(d_float < 1e-9, "{d_float:e}");
}
