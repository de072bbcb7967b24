//! Camera calibration files: the camera matrix `K`, the lens distortion and the image size,
//! from
//!
//! - a ROS `camera_info` YAML (what `camera_calibration` and `camera_calibration_parsers`
//!   write): `image_width`, `image_height`, `camera_name`, `camera_matrix {rows, cols,
//!   data}`, `distortion_model`, `distortion_coefficients {rows, cols, data}` (the
//!   rectification and projection matrices are not used);
//! - an OpenCV calibration YAML (`cv::FileStorage`, as OpenCV's calibration sample writes
//!   it): a `%YAML:1.0` first line, `camera_matrix` and `distortion_coefficients` as
//!   `!!opencv-matrix` mappings `{rows, cols, dt, data}`, `image_width`, `image_height`,
//!   and `fisheye_model: 1` for the fisheye model (otherwise the model is told by the number
//!   of coefficients: 4 or 5 plumb_bob, 8 rational_polynomial);
//! - a `sensor_msgs/msg/CameraInfo` message of a recording ([`crate::cdr::CameraInfo`]).
//!
//! OpenCV's directive and tags are not YAML 1.2, so they are taken out before parsing
//! (the rest of the file is plain YAML).

use std::path::Path;

use vservo::camera::CameraIntrinsics;
use vservo::lens::{CalibratedCamera, LensDistortion};
use yaml_rust2::{Yaml, YamlLoader};

use crate::cdr::CameraInfo;
use crate::error::VideoError;

/// Largest calibration file read (bytes).
pub const MAX_CALIBRATION_BYTES: u64 = 1 << 20;

/// A camera calibration: `K`, the lens, and the image size it was made at.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The camera's name, when the file gives one.
    pub camera_name: Option<String>,
    /// Width of the calibrated images (pixels), when given.
    pub width: Option<u32>,
    /// Height of the calibrated images (pixels), when given.
    pub height: Option<u32>,
    /// The camera matrix `[fx, s, cx; 0, fy, cy; 0, 0, 1]`, row-major.
    pub k: [f64; 9],
    /// The lens distortion.
    pub distortion: LensDistortion,
    /// Where the calibration came from (a file, a topic).
    pub source: String,
}

impl Calibration {
    /// The calibrated camera for frames of `width × height` pixels. Refuses a calibration
    /// made at another size (its `K` would not fit the frames), a camera matrix whose last
    /// row is not `0 0 1`, a skew, and focal lengths that are not positive.
    pub fn camera(&self, width: usize, height: usize) -> Result<CalibratedCamera, String> {
        if let (Some(w), Some(h)) = (self.width, self.height) {
            if (w as usize, h as usize) != (width, height) {
                return Err(format!(
                    "{}: the calibration is of {w}x{h} images, the frames are {width}x{height}",
                    self.source
                ));
            }
        }
        let k = &self.k;
        if k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
            return Err(format!(
                "{}: camera matrix's last two rows {:?} are not [0 fy cy; 0 0 1]",
                self.source,
                &k[3..]
            ));
        }
        if k[1].abs() > 1e-9 * k[0].abs() {
            return Err(format!("{}: camera matrix skew {} is not supported (must be 0)", self.source, k[1]));
        }
        let (w, h) = (u32::try_from(width), u32::try_from(height));
        let (Ok(w), Ok(h)) = (w, h) else { return Err(format!("{width}x{height}: too large")) };
        let intrinsics = CameraIntrinsics::new(k[0], k[4], k[2], k[5], w, h)
            .map_err(|e| format!("{}: camera matrix: {e}", self.source))?;
        Ok(CalibratedCamera::new(intrinsics, self.distortion))
    }

    /// The calibration a `sensor_msgs/msg/CameraInfo` message carries (`k`, `d`,
    /// `distortion_model`, the size; a zero size is taken as not given). Refuses binning.
    pub fn from_camera_info(info: &CameraInfo, source: &str) -> Result<Self, String> {
        if info.binning_x > 1 || info.binning_y > 1 {
            return Err(format!("{source}: binning {}x{} is not supported", info.binning_x, info.binning_y));
        }
        let distortion = LensDistortion::from_model(&info.distortion_model, &info.d)
            .map_err(|e| format!("{source}: {e}"))?;
        let size = |v: u32| (v > 0).then_some(v);
        Ok(Self {
            camera_name: None,
            width: size(info.width),
            height: size(info.height),
            k: info.k,
            distortion,
            source: source.to_string(),
        })
    }

    /// Parses the text of a ROS `camera_info` YAML or an OpenCV calibration YAML (see the
    /// module); `source` names it in errors.
    ///
    /// ```
    /// let text = "image_width: 640\nimage_height: 480\ncamera_name: cam\n\
    ///     camera_matrix:\n  rows: 3\n  cols: 3\n  data: [500, 0, 319.5, 0, 500, 239.5, 0, 0, 1]\n\
    ///     distortion_model: plumb_bob\n\
    ///     distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.2, 0.05, 0, 0, 0]\n";
    /// let calibration = vservo_video::calibration::Calibration::parse(text, "cam.yaml").unwrap();
    /// assert_eq!((calibration.width, calibration.k[0]), (Some(640), 500.0));
    /// let camera = calibration.camera(640, 480).unwrap();
    /// assert_eq!(camera.distortion().model_name(), "plumb_bob");
    /// ```
    pub fn parse(text: &str, source: &str) -> Result<Self, String> {
        let fail = |what: String| format!("{source}: {what}");
        // OpenCV's `%YAML:1.0` directive and `!!opencv-matrix` tags are not YAML 1.2.
        let mut cleaned = String::with_capacity(text.len());
        for (i, line) in text.lines().enumerate() {
            if i == 0 && line.starts_with("%YAML") {
                continue;
            }
            cleaned.push_str(&line.replace("!!opencv-matrix", ""));
            cleaned.push('\n');
        }
        let docs = YamlLoader::load_from_str(&cleaned).map_err(|e| fail(format!("not YAML: {e}")))?;
        let doc = docs.first().ok_or_else(|| fail("empty file".into()))?;
        if !matches!(doc, Yaml::Hash(_)) {
            return Err(fail("not a mapping of calibration fields".into()));
        }
        let pick = |names: &[&str]| names.iter().map(|n| &doc[*n]).find(|v| !v.is_badvalue()).cloned();
        let k_node = pick(&["camera_matrix", "cameraMatrix", "Camera_Matrix", "K"])
            .ok_or_else(|| fail("no camera_matrix".into()))?;
        let k = matrix(&k_node).map_err(|e| fail(format!("camera_matrix: {e}")))?;
        let k: [f64; 9] = k
            .try_into()
            .map_err(|v: Vec<f64>| fail(format!("camera_matrix has {} values, not 9", v.len())))?;
        let d = match pick(&[
            "distortion_coefficients",
            "dist_coeffs",
            "distCoeffs",
            "Distortion_Coefficients",
            "D",
        ]) {
            Some(node) => matrix(&node).map_err(|e| fail(format!("distortion_coefficients: {e}")))?,
            None => Vec::new(),
        };
        let model = match &doc["distortion_model"] {
            Yaml::String(s) => s.clone(),
            Yaml::BadValue => {
                let fisheye = matches!(doc["fisheye_model"], Yaml::Integer(1) | Yaml::Boolean(true));
                match (fisheye, d.len()) {
                    (true, _) => "equidistant".into(),
                    (false, 0 | 4 | 5) => "plumb_bob".into(),
                    (false, _) => "rational_polynomial".into(),
                }
            }
            other => return Err(fail(format!("distortion_model {other:?} is not a name"))),
        };
        let distortion = LensDistortion::from_model(&model, &d).map_err(|e| fail(e.to_string()))?;
        let size = |names: &[&str]| -> Result<Option<u32>, String> {
            match pick(names) {
                None => Ok(None),
                Some(Yaml::Integer(v)) if (1..=i64::from(u32::MAX)).contains(&v) => Ok(Some(v as u32)),
                Some(other) => {
                    Err(fail(format!("{}: {other:?} is not a positive whole number of pixels", names[0])))
                }
            }
        };
        let width = size(&["image_width", "width"])?;
        let height = size(&["image_height", "height"])?;
        let camera_name = match &doc["camera_name"] {
            Yaml::String(s) => Some(s.clone()),
            _ => None,
        };
        Ok(Self { camera_name, width, height, k, distortion, source: source.to_string() })
    }

    /// Reads a calibration file (at most [`MAX_CALIBRATION_BYTES`]).
    pub fn read(path: &Path) -> crate::Result<Self> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| VideoError::io(&name, e))?;
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut std::io::Read::take(file, MAX_CALIBRATION_BYTES + 1), &mut bytes)
            .map_err(|e| VideoError::io(&name, e))?;
        if bytes.len() as u64 > MAX_CALIBRATION_BYTES {
            return Err(VideoError::Calibration {
                path: name,
                what: format!("larger than {MAX_CALIBRATION_BYTES} bytes"),
            });
        }
        let text = String::from_utf8(bytes).map_err(|e| VideoError::Calibration {
            path: name.clone(),
            what: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        })?;
        Self::parse(&text, &name).map_err(|what| VideoError::Calibration { path: name, what })
    }
}

/// The values of a matrix node: a mapping `{rows, cols, data}` (ROS, OpenCV), checked
/// `rows × cols = len(data)`, or a plain list.
fn matrix(node: &Yaml) -> Result<Vec<f64>, String> {
    let (data, shape) = match node {
        Yaml::Array(_) => (node, None),
        Yaml::Hash(_) => {
            let dim = |key: &str| match &node[key] {
                Yaml::Integer(v) if (1..=64).contains(v) => Ok(Some(*v as usize)),
                Yaml::BadValue => Ok(None),
                other => Err(format!("{key}: {other:?} is not a size of 1 to 64")),
            };
            let shape = match (dim("rows")?, dim("cols")?) {
                (Some(r), Some(c)) => Some(r * c),
                _ => None,
            };
            (&node["data"], shape)
        }
        _ => return Err("neither a list nor a {rows, cols, data} mapping".into()),
    };
    let Yaml::Array(items) = data else { return Err("no data list".into()) };
    let values = items
        .iter()
        .enumerate()
        .map(|(i, v)| match v {
            Yaml::Real(_) => v.as_f64().ok_or_else(|| format!("data[{i}] {v:?} is not a number")),
            Yaml::Integer(n) => Ok(*n as f64),
            other => Err(format!("data[{i}] {other:?} is not a number")),
        })
        .collect::<Result<Vec<f64>, String>>()?;
    if let Some(n) = shape {
        if n != values.len() {
            return Err(format!("rows x cols = {n}, data has {} values", values.len()));
        }
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(format!("data[{i}] is not finite"));
    }
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const ROS: &str = "\
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [412.5, 0.0, 321.25, 0.0, 413.75, 238.5, 0.0, 0.0, 1.0]
distortion_model: rational_polynomial
distortion_coefficients:
  rows: 1
  cols: 8
  data: [0.5, -0.1, 0.001, 0.002, 0.01, 0.8, 0.02, 0.001]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [412.5, 0, 321.25, 0, 0, 413.75, 238.5, 0, 0, 0, 1, 0]
";

    // As OpenCV's FileStorage writes it (the calibration sample's field names).
    const OPENCV: &str = "%YAML:1.0
---
calibration_time: \"Tue 22 Dec 2026\"
image_width: 1280
image_height: 720
flags: 0
fisheye_model: 1
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 6.4218570861816406e+02, 0., 6.3950000000000000e+02, 0.,
       6.4218570861816406e+02, 3.5950000000000000e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -1.3e-02, 1.2e-02, -6.0e-03, 1.0e-03 ]
avg_reprojection_error: 2.1e-01
";

    #[test]
    fn ros_camera_info_yaml() {
        let c = Calibration::parse(ROS, "ros.yaml").unwrap();
        assert_eq!(
            (c.camera_name.as_deref(), c.width, c.height),
            (Some("narrow_stereo"), Some(640), Some(480))
        );
        assert_eq!(c.k[2], 321.25);
        assert_eq!(
            c.distortion,
            LensDistortion::RationalPolynomial { k: [0.5, -0.1, 0.01, 0.8, 0.02, 0.001], p: [0.001, 0.002] }
        );
        let cam = c.camera(640, 480).unwrap();
        assert_eq!(
            (cam.intrinsics().px(), cam.intrinsics().py(), cam.intrinsics().v0()),
            (412.5, 413.75, 238.5)
        );
        assert!(c.camera(320, 240).unwrap_err().contains("640x480"));
    }

    #[test]
    fn opencv_file_storage_yaml() {
        let c = Calibration::parse(OPENCV, "cv.yml").unwrap();
        assert_eq!((c.width, c.height), (Some(1280), Some(720)));
        assert_eq!(c.distortion, LensDistortion::Equidistant { k: [-0.013, 0.012, -0.006, 0.001] });
        assert_eq!(c.k[0], "6.4218570861816406e+02".parse::<f64>().unwrap());
        // Without the fisheye flag, 5 coefficients are plumb_bob.
        let plain = OPENCV
            .replace("fisheye_model: 1", "fisheye_model: 0")
            .replace("rows: 4", "rows: 5")
            .replace("1.0e-03 ]", "1.0e-03, 0.0 ]");
        let c = Calibration::parse(&plain, "cv.yml").unwrap();
        assert!(matches!(c.distortion, LensDistortion::PlumbBob { .. }));
    }

    #[test]
    fn malformed_files_say_what_is_wrong() {
        let e = Calibration::parse("image_width: 640\n", "a.yaml").unwrap_err();
        assert!(e.contains("a.yaml") && e.contains("camera_matrix"), "{e}");
        let e = Calibration::parse(&ROS.replace("cols: 8", "cols: 7"), "a.yaml").unwrap_err();
        assert!(e.contains("rows x cols = 7"), "{e}");
        let e =
            Calibration::parse(&ROS.replace("rational_polynomial", "kannala_brandt"), "a.yaml").unwrap_err();
        assert!(e.contains("kannala_brandt"), "{e}");
        let e = Calibration::parse(&ROS.replace("412.5, 0.0", "412.5, 3.0"), "a.yaml").unwrap();
        assert!(e.camera(640, 480).unwrap_err().contains("skew"));
        assert!(Calibration::parse(&ROS.replace("[0.5,", "[zero,"), "a.yaml")
            .unwrap_err()
            .contains("data[0]"));
        assert!(Calibration::parse("- [", "a.yaml").unwrap_err().contains("not YAML"));
    }

    #[test]
    fn camera_info_message_calibration() {
        let info = CameraInfo {
            stamp_ns: None,
            height: 480,
            width: 640,
            distortion_model: "plumb_bob".into(),
            d: vec![-0.2, 0.05, 0.0, 0.0, 0.0],
            k: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0],
            r: [0.0; 9],
            p: [0.0; 12],
            binning_x: 0,
            binning_y: 0,
        };
        let c = Calibration::from_camera_info(&info, "/cam/camera_info").unwrap();
        assert!(c.camera(640, 480).is_ok());
        let binned = CameraInfo { binning_x: 2, ..info };
        assert!(Calibration::from_camera_info(&binned, "t").unwrap_err().contains("binning"));
    }

    proptest! {
        #[test]
        fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
            let _ = Calibration::parse(&text, "x");
            let _ = Calibration::parse(&format!("%YAML:1.0\ncamera_matrix: !!opencv-matrix\n  {text}"), "x");
        }

        #[test]
        fn mutated_ros_files_never_panic(at in 0usize..700, byte in 0u8..128) {
            let mut bytes = ROS.as_bytes().to_vec();
            let at = at % bytes.len();
            bytes[at] = byte;
            if let Ok(text) = String::from_utf8(bytes) {
                if let Ok(c) = Calibration::parse(&text, "x") {
                    let _ = c.camera(640, 480);
                }
            }
        }
    }
}
