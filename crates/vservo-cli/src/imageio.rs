//! Image files: reading any format the `image` crate was built with (PNG, JPEG, PGM/PPM)
//! as gray levels, and writing gray images as PNG.

use std::path::Path;

use vservo::image::GrayImage;

use crate::error::{CliError, CliResult};

/// Reads an image file and converts it to 8-bit gray (ITU-R BT.601 luma, the `image` crate's
/// conversion).
pub fn read_gray(path: &Path) -> CliResult<GrayImage> {
    let img = image::open(path).map_err(|e| CliError::input(path, format!("cannot read image: {e}")))?;
    let gray = img.to_luma8();
    let (w, h) = gray.dimensions();
    GrayImage::from_vec(w as usize, h as usize, gray.into_raw()).map_err(|e| CliError::input(path, e))
}

/// Writes an 8-bit gray image as a PNG (or any format the path's extension names).
pub fn write_gray(path: &Path, img: &GrayImage) -> CliResult<()> {
    let buf = image::GrayImage::from_raw(img.width() as u32, img.height() as u32, img.as_slice().to_vec())
        .ok_or_else(|| CliError::Run(format!("{}: image buffer of the wrong size", path.display())))?;
    buf.save(path).map_err(|e| CliError::Run(format!("{}: {e}", path.display())))
}
