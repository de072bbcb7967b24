use vservo::image::GrayImage;
use vservo::motion::synthetic::{add_noise, SineTexture};
use vservo::motion::*;

fn similarity(w: usize, h: usize) -> MotionModel {
    let (s, th) = (1.01f64, 0.01f64);
    let o = [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
    MotionModel::new(
        MotionModelKind::Affine,
        o,
        [1.5, -1.0, s * th.cos() - 1.0, -s * th.sin(), s * th.sin(), s * th.cos() - 1.0, 0.0, 0.0],
    )
}

fn epe(a: &MotionModel, b: &MotionModel, w: usize, h: usize) -> f64 {
    let mut s = 0.0;
    for v in 0..h {
        for u in 0..w {
            let (x, y) = a.displacement(u as f64, v as f64);
            let (p, q) = b.displacement(u as f64, v as f64);
            s += (x - p).hypot(y - q);
        }
    }
    s / (w * h) as f64
}

#[test]
fn explore() {
    for &(w, h) in &[(256usize, 256usize), (640, 480)] {
        let t = SineTexture::new(11, 40, 0.2, 35.0);
        let truth = similarity(w, h);
        let mut a = t.render(w, h, None);
        add_noise(&mut a, 2.0, 1);
        let mut b = t.render(w, h, Some(&truth));
        add_noise(&mut b, 2.0, 2);
        let (i1, i2): (GrayImage, GrayImage) = (a.to_u8(), b.to_u8());
        for kind in [MotionModelKind::Affine, MotionModelKind::Quadratic] {
            let mut est = MotionEstimator::new(MotionConfig::new(kind)).unwrap();
            let t0 = std::time::Instant::now();
            let r = est.estimate(&i1, &i2, None, None);
            let dt = t0.elapsed();
            match r {
                Ok(r) => println!("{w}x{h} {kind:?} epe {:.5} passes {} conv {} share {:.3} cond {:.3e} energy {:.2} scale {:.2} {:?} {:?}", epe(r.model(), &truth, w, h), r.passes(), r.converged(), r.support_share(), r.conditioning(), r.gradient_energy(), r.scale(), dt, r.model().params()),
                Err(e) => println!("{w}x{h} {kind:?} error {e}"),
            }
        }
    }
}
