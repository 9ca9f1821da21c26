//! Videos as LeRobot stores them: one MP4 file holding many episodes' frames of one camera,
//! H.264 (yuv420p) encoded in-process with OpenH264 and muxed with the `mp4` crate; and decoded
//! back (for tests and for scoring world models) with the same library.
//!
//! Why H.264 and not LeRobot's default AV1: AV1 can be encoded in Rust (rav1e) but decoding it
//! needs the system's libdav1d; OpenH264 is compiled from source and does both, and every
//! decoder LeRobot uses (PyAV, torchcodec) reads H.264.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use bytes::Bytes;
use libero_interface::RgbImage;
use mp4::{AvcConfig, FourCC, MediaConfig, Mp4Config, Mp4Sample, Mp4Writer, TrackConfig, TrackType};
use openh264::OpenH264API;
use openh264::encoder::{BitRate, Encoder, EncoderConfig, FrameRate, QpRange, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer};

#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("H.264: {0}")]
    Codec(String),
    #[error("{path}: {detail}")]
    File { path: String, detail: String },
    #[error("images must have even sides for yuv420p video, not {0}×{1}")]
    OddSize(usize, usize),
}

fn codec(e: impl std::fmt::Display) -> VideoError {
    VideoError::Codec(e.to_string())
}

/// One episode of one camera, encoded: the samples of an MP4 track (length-prefixed NAL units)
/// and the parameter sets they need.
#[derive(Debug, Clone, Default)]
pub struct Encoded {
    pub width: usize,
    pub height: usize,
    pub sps: Vec<u8>,
    pub pps: Vec<u8>,
    /// Each frame's bytes and whether it is a key frame.
    pub frames: Vec<(Vec<u8>, bool)>,
}

/// The quantiser range: fine enough that decoded frames stay above 35 dB PSNR against what was
/// rendered (yuv420p's halved colour alone costs about 42 dB on LIBERO's scenes).
const QP: (u8, u8) = (4, 14);
const BITRATE: u32 = 100_000_000;

/// Encodes an episode's frames of one camera as they come.
pub struct EpisodeEncoder {
    encoder: Encoder,
    out: Encoded,
}

impl EpisodeEncoder {
    pub fn new(width: usize, height: usize, fps: f32) -> Result<Self, VideoError> {
        if width % 2 == 1 || height % 2 == 1 {
            return Err(VideoError::OddSize(width, height));
        }
        // Quality mode with a bitrate no episode reaches, so the quantiser stays at the low end
        // of QP (rate control off would use OpenH264's fixed layer QP 26 and ignore QP).
        let config = EncoderConfig::new()
            .rate_control_mode(RateControlMode::Quality)
            .bitrate(BitRate::from_bps(BITRATE))
            .qp(QpRange::new(QP.0, QP.1))
            .max_frame_rate(FrameRate::from_hz(fps))
            .skip_frames(false);
        let mut encoder = Encoder::with_api_config(OpenH264API::from_source(), config).map_err(codec)?;
        // OpenH264 warns on stderr, at its first frame, that a bitrate needs frame skipping;
        // this one is never reached, and frames must never be skipped (they pair with actions).
        // The crate sets its log level only after that warning, so errors only from the start.
        let mut level = openh264_sys2::WELS_LOG_ERROR;
        // SAFETY: the trace level is an `int` option OpenH264 accepts before initialisation
        // (`CWelsH264SVCEncoder::SetOption`), and `level` outlives the call.
        unsafe { encoder.raw_api().set_option(openh264_sys2::ENCODER_OPTION_TRACE_LEVEL, (&raw mut level).cast()) };
        Ok(EpisodeEncoder { encoder, out: Encoded { width, height, ..Encoded::default() } })
    }

    /// Adds one upright RGB frame.
    pub fn push(&mut self, image: &RgbImage) -> Result<(), VideoError> {
        let yuv = YUVBuffer::from_rgb_source(RgbSliceU8::new(&image.data, (image.width, image.height)));
        let annex_b = self.encoder.encode(&yuv).map_err(codec)?.to_vec();
        let mut sample = Vec::new();
        let mut key = false;
        for nal in nal_units(&annex_b) {
            match nal[0] & 0x1f {
                7 => self.out.sps = nal.to_vec(),
                8 => self.out.pps = nal.to_vec(),
                t => {
                    key |= t == 5;
                    sample.extend_from_slice(&(nal.len() as u32).to_be_bytes());
                    sample.extend_from_slice(nal);
                }
            }
        }
        self.out.frames.push((sample, key));
        Ok(())
    }

    pub fn finish(self) -> Encoded {
        self.out
    }
}

/// The NAL units of an Annex B byte stream (start codes removed).
fn nal_units(stream: &[u8]) -> Vec<&[u8]> {
    let mut starts = Vec::new();
    let mut i = 0;
    while i + 3 <= stream.len() {
        if stream[i] == 0 && stream[i + 1] == 0 && stream[i + 2] == 1 {
            starts.push(i + 3);
            i += 3;
        } else {
            i += 1;
        }
    }
    starts
        .iter()
        .enumerate()
        .map(|(k, &s)| {
            let mut end = starts.get(k + 1).map_or(stream.len(), |&n| n - 3);
            // A four-byte start code leaves one zero byte before the next three.
            while end > s && stream[end - 1] == 0 && k + 1 < starts.len() {
                end -= 1;
            }
            &stream[s..end]
        })
        .collect()
}

/// Track timescale: 512 ticks a frame, as ffmpeg writes 20 fps MP4s.
const TICKS_PER_FRAME: u32 = 512;

/// An MP4 file of one camera, episodes appended one after another.
pub struct VideoFile {
    writer: Mp4Writer<BufWriter<File>>,
    sps: Vec<u8>,
    pps: Vec<u8>,
    frames: u64,
    pub path: std::path::PathBuf,
}

impl VideoFile {
    /// Starts a file for episodes encoded like `first`.
    pub fn create(path: &Path, first: &Encoded, fps: u32) -> Result<Self, VideoError> {
        let err =
            |e: &dyn std::fmt::Display| VideoError::File { path: path.display().to_string(), detail: e.to_string() };
        let file = File::create(path).map_err(|e| err(&e))?;
        let brands =
            ["isom", "iso2", "avc1", "mp41"].iter().map(|b| b.parse::<FourCC>().expect("four letters")).collect();
        let config = Mp4Config {
            major_brand: "isom".parse().expect("four letters"),
            minor_version: 512,
            compatible_brands: brands,
            timescale: 1000,
        };
        let mut writer = Mp4Writer::write_start(BufWriter::new(file), &config).map_err(|e| err(&e))?;
        let avc = AvcConfig {
            width: first.width as u16,
            height: first.height as u16,
            seq_param_set: first.sps.clone(),
            pic_param_set: first.pps.clone(),
        };
        writer
            .add_track(&TrackConfig {
                track_type: TrackType::Video,
                timescale: fps * TICKS_PER_FRAME,
                language: "und".into(),
                media_conf: MediaConfig::AvcConfig(avc),
            })
            .map_err(|e| err(&e))?;
        Ok(VideoFile { writer, sps: first.sps.clone(), pps: first.pps.clone(), frames: 0, path: path.to_path_buf() })
    }

    /// Whether an episode's stream can go into this file (same parameter sets).
    pub fn accepts(&self, e: &Encoded) -> bool {
        e.sps == self.sps && e.pps == self.pps
    }

    /// Appends an episode; returns the frame index it starts at.
    pub fn append(&mut self, e: &Encoded) -> Result<u64, VideoError> {
        let from = self.frames;
        for (bytes, key) in &e.frames {
            let sample = Mp4Sample {
                start_time: self.frames * TICKS_PER_FRAME as u64,
                duration: TICKS_PER_FRAME,
                rendering_offset: 0,
                is_sync: *key,
                bytes: Bytes::copy_from_slice(bytes),
            };
            self.writer
                .write_sample(1, &sample)
                .map_err(|e| VideoError::File { path: self.path.display().to_string(), detail: e.to_string() })?;
            self.frames += 1;
        }
        Ok(from)
    }

    /// Writes the index (`moov`): the file is readable from here on.
    pub fn finish(mut self) -> Result<(), VideoError> {
        self.writer
            .write_end()
            .map_err(|e| VideoError::File { path: self.path.display().to_string(), detail: e.to_string() })
    }
}

/// Every frame of an MP4 file's video track, in the orientation stored.
pub fn read_frames(path: &Path) -> Result<Vec<RgbImage>, VideoError> {
    let mut frames = Vec::new();
    decode_frames(path, |_, f| {
        frames.push(f);
        Ok(())
    })?;
    Ok(frames)
}

/// Decodes an MP4 file's video track frame by frame, handing each (with its index in the file)
/// to `take`, so that a file of many episodes is never held decoded whole.
pub fn decode_frames(
    path: &Path,
    mut take: impl FnMut(usize, RgbImage) -> Result<(), VideoError>,
) -> Result<usize, VideoError> {
    let err = |e: &dyn std::fmt::Display| VideoError::File { path: path.display().to_string(), detail: e.to_string() };
    let file = File::open(path).map_err(|e| err(&e))?;
    let size = file.metadata().map_err(|e| err(&e))?.len();
    let mut reader = mp4::Mp4Reader::read_header(BufReader::new(file), size).map_err(|e| err(&e))?;
    let (&id, track) = reader
        .tracks()
        .iter()
        .find(|(_, t)| t.track_type().ok() == Some(TrackType::Video))
        .ok_or_else(|| err(&"no video track"))?;
    let (w, h) = (track.width() as usize, track.height() as usize);
    let mut prefix = Vec::new();
    for ps in
        [track.sequence_parameter_set().map_err(|e| err(&e))?, track.picture_parameter_set().map_err(|e| err(&e))?]
    {
        prefix.extend_from_slice(&[0, 0, 0, 1]);
        prefix.extend_from_slice(ps);
    }
    let count = reader.sample_count(id).map_err(|e| err(&e))?;
    let mut decoder = openh264::decoder::Decoder::new().map_err(codec)?;
    let rgb = |yuv: &openh264::decoder::DecodedYUV| {
        let mut data = vec![0; w * h * 3];
        yuv.write_rgb8(&mut data);
        RgbImage { width: w, height: h, data }
    };
    let mut n = 0;
    for s in 1..=count {
        let sample =
            reader.read_sample(id, s).map_err(|e| err(&e))?.ok_or_else(|| err(&format!("sample {s} missing")))?;
        let mut packet = if sample.is_sync { prefix.clone() } else { Vec::new() };
        let mut at = 0;
        while at + 4 <= sample.bytes.len() {
            let len = u32::from_be_bytes(sample.bytes[at..at + 4].try_into().expect("four bytes")) as usize;
            packet.extend_from_slice(&[0, 0, 0, 1]);
            packet.extend_from_slice(&sample.bytes[at + 4..at + 4 + len]);
            at += 4 + len;
        }
        if let Some(yuv) = decoder.decode(&packet).map_err(codec)? {
            take(n, rgb(&yuv))?;
            n += 1;
        }
    }
    for yuv in decoder.flush_remaining().map_err(codec)? {
        take(n, rgb(&yuv))?;
        n += 1;
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(t: usize) -> RgbImage {
        let (w, h) = (64, 48);
        let data = (0..w * h).flat_map(|i| {
            let (x, y) = (i % w, i / w);
            let (x, y, t) = (x as f64, y as f64, t as f64);
            // Shading varies fast, colour slowly, as in a rendered scene (yuv420p halves colour).
            let shade = 100.0 * ((x + 2.0 * t) / 6.0).sin() * (y / 5.0 - t / 9.0).cos();
            [120.0 + shade + x / 2.0, 128.0 + shade, 136.0 + shade - y / 2.0].map(|v| v as u8)
        });
        RgbImage { width: w, height: h, data: data.collect() }
    }

    #[test]
    fn episodes_appended_to_one_file_decode_back_close_to_what_was_encoded() {
        let dir = std::env::temp_dir().join(format!("video-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("file-000.mp4");
        let episode = |from: usize, n: usize| {
            let mut e = EpisodeEncoder::new(64, 48, 20.0).unwrap();
            for t in from..from + n {
                e.push(&frame(t)).unwrap();
            }
            e.finish()
        };
        let (a, b) = (episode(0, 7), episode(7, 5));
        assert!(a.frames[0].1 && b.frames[0].1, "every episode starts with a key frame");
        let mut file = VideoFile::create(&path, &a, 20).unwrap();
        assert!(file.accepts(&b));
        assert_eq!((file.append(&a).unwrap(), file.append(&b).unwrap()), (0, 7));
        file.finish().unwrap();
        let frames = read_frames(&path).unwrap();
        assert_eq!(frames.len(), 12);
        for (t, f) in frames.iter().enumerate() {
            let want = frame(t);
            let mse = f.data.iter().zip(&want.data).map(|(&x, &y)| (x as f64 - y as f64).powi(2)).sum::<f64>()
                / want.data.len() as f64;
            let psnr = 10.0 * (255.0f64.powi(2) / mse.max(1e-9)).log10();
            assert!(psnr > 35.0, "frame {t}: {psnr:.1} dB");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn odd_sizes_are_refused() {
        assert!(matches!(EpisodeEncoder::new(63, 48, 20.0), Err(VideoError::OddSize(63, 48))));
    }
}
