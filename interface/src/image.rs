//! Images, their orientations and the camera views, owned here so that every conversion between
//! orientations is one of the functions below.
//!
//! An [`RgbImage`] is upright: row 0 at the top, as a person looks at it (PNGs, videos, the
//! benchmark's track pixels). Two other orientations meet the benchmark:
//! - **bottom-up**: MuJoCo's and robosuite's images (`obs["agentview_image"]` in LIBERO), read
//!   from OpenGL whose first row is the image's bottom;
//! - **mirrored**: openpi's LIBERO client and its dataset converter turn robosuite's images by
//!   180° (`img[::-1, ::-1]`), which from upright is a left–right mirror.

use std::fmt;
use std::str::FromStr;

/// An upright (row 0 at the top) 8-bit RGB image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    /// `height × width × 3`, row-major.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// The upright image of a bottom-up one (OpenGL's rows, MuJoCo's and robosuite's images).
    pub fn from_bottom_up(width: usize, height: usize, rows: &[u8]) -> RgbImage {
        RgbImage { width, height, data: reverse_rows(rows, width) }
    }

    /// This image bottom-up, as MuJoCo renders it and robosuite returns it.
    pub fn to_bottom_up(&self) -> Vec<u8> {
        reverse_rows(&self.data, self.width)
    }

    /// Mirrored left to right: from upright to openpi's orientation and back.
    pub fn mirrored(&self) -> RgbImage {
        let mut data = Vec::with_capacity(self.data.len());
        for row in self.data.chunks_exact(self.width * 3) {
            for px in row.chunks_exact(3).rev() {
                data.extend_from_slice(px);
            }
        }
        RgbImage { width: self.width, height: self.height, data }
    }
}

/// A pixel's column `u` (continuous: pixel `i` spans `i..i+1`) in the mirrored image of `width`
/// columns, both ways, as [`RgbImage::mirrored`] moves the pixels.
pub fn mirrored_u(u: f64, width: usize) -> f64 {
    width as f64 - u
}

fn reverse_rows(data: &[u8], width: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len());
    for row in data.chunks_exact(width * 3).rev() {
        out.extend_from_slice(row);
    }
    out
}

/// The benchmark's two camera views: LIBERO's `agentview` and the wrist camera
/// (`robot0_eye_in_hand`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum View {
    Agentview,
    Wrist,
}

impl View {
    pub const ALL: [View; 2] = [View::Agentview, View::Wrist];

    /// The name policies, files and the command line use.
    pub const fn name(self) -> &'static str {
        match self {
            View::Agentview => "agentview",
            View::Wrist => "wrist",
        }
    }

    /// LIBERO's observation key for the view's image (robosuite's `{camera}_image`).
    pub const fn libero_key(self) -> &'static str {
        match self {
            View::Agentview => "agentview_image",
            View::Wrist => "robot0_eye_in_hand_image",
        }
    }

    /// Both views' names, as [`crate::Needs::cameras`] lists them.
    pub fn all_names() -> Vec<String> {
        View::ALL.map(|v| v.name().to_string()).to_vec()
    }
}

impl fmt::Display for View {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for View {
    type Err = String;
    fn from_str(s: &str) -> Result<View, String> {
        View::ALL.into_iter().find(|v| v.name() == s).ok_or_else(|| format!("unknown view '{s}' (agentview, wrist)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 3 × 2 pixels, each pixel's value its index.
    fn image() -> RgbImage {
        RgbImage { width: 3, height: 2, data: (0..6).flat_map(|i| [i, i, i]).collect() }
    }

    #[test]
    fn orientations_convert_both_ways() {
        let img = image();
        let px = |d: &[u8]| d.chunks(3).map(|p| p[0]).collect::<Vec<_>>();
        assert_eq!(px(&img.to_bottom_up()), [3, 4, 5, 0, 1, 2]);
        assert_eq!(RgbImage::from_bottom_up(3, 2, &img.to_bottom_up()), img);
        assert_eq!(px(&img.mirrored().data), [2, 1, 0, 5, 4, 3]);
        assert_eq!(img.mirrored().mirrored(), img);
        // Pixel 0's centre (0.5) is the mirrored image's pixel 2's centre.
        assert_eq!(mirrored_u(0.5, 3), 2.5);
    }

    #[test]
    fn views_are_named_once() {
        assert_eq!(View::ALL.map(View::name), ["agentview", "wrist"]);
        assert_eq!("wrist".parse::<View>(), Ok(View::Wrist));
        assert!("top".parse::<View>().unwrap_err().contains("unknown view 'top'"));
    }
}
