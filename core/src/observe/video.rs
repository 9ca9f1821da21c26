//! Rollout videos: frames with visual-track overlays (each gripper keypoint in its own colour,
//! its recent past as a trail; grid points in white), written as an animated GIF.

use std::collections::VecDeque;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use libero_interface::RgbImage;

use crate::observe::camera::{CameraError, Renderer};
use crate::observe::noise::EpisodeNoise;
use crate::observe::tracks::{TrackPoint, Tracks};
use crate::sim::Env;

/// Keypoint colours: flange, palm, TCP, finger bases, fingertips.
const COLORS: [[u8; 3]; 7] =
    [[230, 25, 75], [245, 130, 48], [255, 225, 25], [60, 180, 75], [70, 240, 240], [0, 130, 200], [240, 50, 230]];
const TRAIL: usize = 10;

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as usize) < img.width && (y as usize) < img.height {
        let i = 3 * (y as usize * img.width + x as usize);
        img.data[i..i + 3].copy_from_slice(&c);
    }
}

fn dot(img: &mut RgbImage, u: f64, v: f64, r: i64, c: [u8; 3]) {
    let (cx, cy) = (u.floor() as i64, v.floor() as i64);
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy <= r * r {
                put(img, cx + dx, cy + dy, c);
            }
        }
    }
}

fn line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: [u8; 3]) {
    let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        put(img, (a[0] + (b[0] - a[0]) * t).floor() as i64, (a[1] + (b[1] - a[1]) * t).floor() as i64, c);
    }
}

/// Draws gripper keypoints with their trails and, if given, grid points. Track pixels are for an
/// image of `track_size`; the frame may be another size.
pub fn draw(frame: &mut RgbImage, history: &VecDeque<Vec<TrackPoint>>, grid: Option<&[TrackPoint]>, track_size: usize) {
    let s = frame.width as f64 / track_size as f64;
    let r = (frame.width / 128).max(1) as i64;
    for k in 0..COLORS.len() {
        let pts: Vec<&TrackPoint> = history.iter().filter_map(|h| h.get(k)).collect();
        for w in pts.windows(2) {
            if w[0][2] == 1.0 && w[1][2] == 1.0 {
                line(frame, [w[0][0] * s, w[0][1] * s], [w[1][0] * s, w[1][1] * s], COLORS[k]);
            }
        }
        if let Some(p) = pts.last().filter(|p| p[2] == 1.0) {
            dot(frame, p[0] * s, p[1] * s, r + 1, COLORS[k]);
        }
    }
    for p in grid.unwrap_or_default().iter().filter(|p| p[2] == 1.0) {
        dot(frame, p[0] * s, p[1] * s, r, [255, 255, 255]);
    }
}

/// An agentview video (GIF, 20 fps) with the gripper tracks drawn and trailing: what
/// `rollout --video` and `eval --videos` write. Its renderer shows what the policy sees,
/// sensor noise included. The renderer is lent, so that a worker keeps one for all its episodes.
pub struct Recorder<'r> {
    gif: Gif,
    renderer: &'r mut Renderer,
    trail: Trail,
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error(transparent)]
    Video(#[from] VideoError),
    #[error(transparent)]
    Camera(#[from] CameraError),
}

impl<'r> Recorder<'r> {
    /// A video at the renderer's size; `agentview_noise` is the episode's (it is set on the
    /// renderer, `None` clearing the last episode's).
    pub fn create(
        renderer: &'r mut Renderer,
        path: &Path,
        agentview_noise: Option<EpisodeNoise>,
    ) -> Result<Self, RecordError> {
        renderer.set_agentview_noise(agentview_noise);
        let size = renderer.size();
        Ok(Recorder { gif: Gif::create(path, size, size)?, renderer, trail: Trail::default() })
    }

    /// Appends the current agentview frame, with `tracks` drawn (their gripper keypoints join
    /// the trail).
    pub fn frame(&mut self, env: &mut Env, tracks: Option<&Tracks>) -> Result<(), RecordError> {
        let mut frame = self.renderer.render(env, "agentview")?;
        if let Some(t) = tracks {
            self.trail.push(t.agentview.gripper.clone());
            draw(&mut frame, &self.trail.0, None, self.renderer.size());
        }
        Ok(self.gif.frame(&frame)?)
    }
}

/// Keypoint history for trails.
#[derive(Default)]
struct Trail(pub VecDeque<Vec<TrackPoint>>);

impl Trail {
    fn push(&mut self, points: Vec<TrackPoint>) {
        self.0.push_back(points);
        if self.0.len() > TRAIL {
            self.0.pop_front();
        }
    }
}

/// An animated GIF at the control rate (20 Hz).
pub struct Gif {
    encoder: gif::Encoder<BufWriter<File>>,
}

#[derive(Debug, thiserror::Error)]
#[error("cannot write video {path}: {detail}")]
pub struct VideoError {
    path: String,
    detail: String,
}

impl Gif {
    pub fn create(path: &Path, width: usize, height: usize) -> Result<Self, VideoError> {
        let err = |detail: String| VideoError { path: path.display().to_string(), detail };
        let file = File::create(path).map_err(|e| err(e.to_string()))?;
        let mut encoder = gif::Encoder::new(BufWriter::new(file), width as u16, height as u16, &[])
            .map_err(|e| err(e.to_string()))?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(|e| err(e.to_string()))?;
        Ok(Gif { encoder })
    }

    pub fn frame(&mut self, img: &RgbImage) -> Result<(), VideoError> {
        let mut f = gif::Frame::from_rgb_speed(img.width as u16, img.height as u16, &img.data, 10);
        f.delay = 5;
        self.encoder.write_frame(&f).map_err(|e| VideoError { path: "GIF".into(), detail: e.to_string() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlays_mark_visible_points_only() {
        let mut frame = RgbImage { width: 64, height: 64, data: vec![0; 64 * 64 * 3] };
        let mut trail = Trail::default();
        trail.push(vec![[10.0, 10.0, 1.0], [50.0, 50.0, 0.0]]);
        trail.push(vec![[20.0, 10.0, 1.0], [50.0, 50.0, 0.0]]);
        draw(&mut frame, &trail.0, Some(&[[32.0, 32.0, 1.0]]), 64);
        let at = |x: usize, y: usize| &frame.data[3 * (y * 64 + x)..3 * (y * 64 + x) + 3];
        assert_eq!(at(20, 10), COLORS[0]);
        assert_eq!(at(15, 10), COLORS[0], "the trail joins the two samples");
        assert_eq!(at(50, 50), [0, 0, 0], "hidden keypoints are not drawn");
        assert_eq!(at(32, 32), [255, 255, 255]);
    }
}
