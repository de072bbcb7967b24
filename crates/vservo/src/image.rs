//! Gray-level images in memory: the type the renderer produces and the motion estimator,
//! the detector and the pyramids consume. Row-major, no padding, `(u, v)` = (column, row).

use crate::error::{Error, Result};

/// A single-channel image, row-major: pixel `(u, v)` is `data[v * width + u]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Image<T> {
    width: usize,
    height: usize,
    data: Vec<T>,
}

/// An 8-bit gray image.
pub type GrayImage = Image<u8>;
/// A floating-point gray image (gray levels as `f32`, 0-255 for 8-bit sources).
pub type GrayImageF32 = Image<f32>;

impl<T: Copy + Default> Image<T> {
    /// An image of `width × height` pixels, all `T::default()`.
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height, data: vec![T::default(); width * height] }
    }

    /// An image filled with `value`.
    pub fn filled(width: usize, height: usize, value: T) -> Self {
        Self { width, height, data: vec![value; width * height] }
    }

    /// An image from its row-major pixels; refuses a buffer of the wrong length.
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Result<Self> {
        if data.len() != width * height {
            return Err(Error::SizeMismatch {
                what: "image buffer",
                expected: format!("{width}x{height} = {} pixels", width * height),
                got: format!("{}", data.len()),
            });
        }
        Ok(Self { width, height, data })
    }

    /// An image whose pixel `(u, v)` is `f(u, v)`.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> T) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for v in 0..height {
            // `extend` over a range: no capacity check per pixel, so simple rows vectorise.
            data.extend((0..width).map(|u| f(u, v)));
        }
        Self { width, height, data }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }
    /// `(width, height)`.
    pub fn dimensions(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    /// The row-major pixels.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }
    /// The row-major pixels, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }
    /// The pixels, by value.
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }
    /// Row `v`.
    pub fn row(&self, v: usize) -> &[T] {
        &self.data[v * self.width..(v + 1) * self.width]
    }
    /// Row `v`, mutable.
    pub fn row_mut(&mut self, v: usize) -> &mut [T] {
        &mut self.data[v * self.width..(v + 1) * self.width]
    }
    /// Pixel `(u, v)`, or `None` outside the image.
    pub fn get(&self, u: usize, v: usize) -> Option<T> {
        (u < self.width && v < self.height).then(|| self.data[v * self.width + u])
    }
    /// Pixel `(u, v)`; panics outside the image (for loops whose bounds are the image's).
    pub fn at(&self, u: usize, v: usize) -> T {
        self.data[v * self.width + u]
    }
    /// Sets pixel `(u, v)`; panics outside the image.
    pub fn set(&mut self, u: usize, v: usize, value: T) {
        self.data[v * self.width + u] = value;
    }
    /// Refuses an image whose size is not `width × height`.
    pub fn check_size(&self, what: &'static str, width: usize, height: usize) -> Result<()> {
        if (self.width, self.height) == (width, height) {
            Ok(())
        } else {
            Err(Error::SizeMismatch {
                what,
                expected: format!("{width}x{height}"),
                got: format!("{}x{}", self.width, self.height),
            })
        }
    }
}

impl GrayImage {
    /// The image as `f32` gray levels.
    pub fn to_f32(&self) -> GrayImageF32 {
        Image {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(|&p| f32::from(p)).collect(),
        }
    }

    /// The intensity centroid `(Σ I(u, v) u / Σ I, Σ I(u, v) v / Σ I)` in pixels, with the
    /// intensity sum `Σ I` (a bright spot's position; its sum says whether it is seen at all).
    /// `None` for an image that is black everywhere.
    ///
    /// ```
    /// use vservo::image::GrayImage;
    /// let spot = GrayImage::from_fn(8, 6, |u, v| if (u, v) == (5, 2) || (u, v) == (6, 2) { 100 } else { 0 });
    /// assert_eq!(spot.intensity_centroid(), Some(((5.5, 2.0), 200.0)));
    /// assert_eq!(GrayImage::new(4, 4).intensity_centroid(), None);
    /// ```
    pub fn intensity_centroid(&self) -> Option<((f64, f64), f64)> {
        let (mut sum, mut su, mut sv) = (0.0, 0.0, 0.0);
        for (v, row) in self.data.chunks_exact(self.width.max(1)).enumerate() {
            for (u, &g) in row.iter().enumerate() {
                let g = f64::from(g);
                sum += g;
                su += g * u as f64;
                sv += g * v as f64;
            }
        }
        (sum > 0.0).then(|| ((su / sum, sv / sum), sum))
    }
}

impl GrayImageF32 {
    /// The image rounded and clamped to 8 bits.
    pub fn to_u8(&self) -> GrayImage {
        Image {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(|&p| p.round().clamp(0.0, 255.0) as u8).collect(),
        }
    }
}

impl Image<u8> {
    /// The gray level at `(x, y)` by bilinear interpolation of the four pixels around it,
    /// `None` outside `[0, width - 1] × [0, height - 1]` (or for NaN).
    #[inline]
    pub fn bilinear(&self, x: f64, y: f64) -> Option<f32> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 || !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
            return None;
        }
        // x, y ≥ 0: truncation is the floor. Through i64, whose conversions to and from f64
        // are single instructions (usize's take several on x86-64): the same values.
        let (xt, yt) = (x as i64, y as i64);
        let (fx, fy) = ((x - xt as f64) as f32, (y - yt as f64) as f32);
        let (xi, yi) = (xt as usize, yt as usize);
        let (x1, y1) = ((xi + 1).min(w - 1), (yi + 1).min(h - 1));
        let at = |a: usize, b: usize| f32::from(self.data[b * w + a]);
        Some(
            (at(xi, yi) * (1.0 - fx) + at(x1, yi) * fx) * (1.0 - fy)
                + (at(xi, y1) * (1.0 - fx) + at(x1, y1) * fx) * fy,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_row_major() {
        let img = GrayImage::from_fn(3, 2, |u, v| (10 * v + u) as u8);
        assert_eq!(img.as_slice(), &[0, 1, 2, 10, 11, 12]);
        assert_eq!(img.at(2, 1), 12);
        assert_eq!(img.get(3, 0), None);
        assert!(GrayImage::from_vec(3, 2, vec![0; 5]).is_err());
        assert!(img.check_size("test", 2, 3).is_err());
    }
}
