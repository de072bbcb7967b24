//! One control iteration of the image-based servo task: four points (ViSP's example, mean
//! interaction matrix) and 32 points (current interaction matrix), free camera.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Point3};
use vservo::robot::{FreeCamera, Robot};
use vservo::servo::{project_points, Gain, InteractionMatrixChoice, ServoTask};

fn setup(
    n: usize,
    choice: InteractionMatrixChoice,
) -> (FreeCamera, ServoTask<vservo::feature::PointFeature, 6>, Vec<Point3<f64>>, Isometry3<f64>) {
    let object: Vec<Point3<f64>> = (0..n)
        .map(|i| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            Point3::new(a.cos(), a.sin(), 0.1 * (3.0 * a).sin())
        })
        .collect();
    let desired = project_points(&Isometry3::translation(0.0, 0.0, 3.0), &object).unwrap();
    let task = ServoTask::new(desired, choice, Gain::constant(1.0).unwrap()).unwrap();
    (FreeCamera::new(Isometry3::identity()), task, object, Isometry3::translation(0.1, 0.2, 2.0))
}

fn bench(c: &mut Criterion) {
    for (name, n, choice) in [
        ("servo/iteration/4-points-mean", 4, InteractionMatrixChoice::Mean),
        ("servo/iteration/32-points-current", 32, InteractionMatrixChoice::Current),
    ] {
        let (mut camera, mut task, object, w_m_o) = setup(n, choice);
        c.bench_function(name, |b| {
            b.iter(|| {
                // Reset when converged so every sample does the same work.
                if task.iteration() % 500 == 0 {
                    camera.set_camera_pose(Isometry3::identity());
                }
                let c_m_o = camera.camera_pose().inverse() * w_m_o;
                task.set_features(project_points(&c_m_o, &object).unwrap()).unwrap();
                black_box(task.step(&mut camera, 0.04).unwrap());
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
