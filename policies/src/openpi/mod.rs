//! A remote policy speaking openpi's websocket protocol (`scripts/serve_policy.py`), with the
//! LIBERO client's preprocessing: both 256² cameras turned 180° from OpenGL's bottom-up order
//! (upright and mirrored left–right), resized with padding to 224² as PIL's bilinear filter does,
//! `uint8`; the 8-D state; the prompt. Spec: `openpi:ws://HOST:PORT[+ws://HOST:PORT...][?OPTIONS]`,
//! where several servers are shared out over the evaluation's workers and OPTIONS are
//! `prompt=libero` (send LIBERO's file-name-derived `task.language`), `timeout=SECONDS` (one
//! request) and `connect_timeout=SECONDS`.
//!
//! The VLAT extension: a request may carry `num_samples` (K) and `noise_scale`; the response's
//! `actions` is then K×H×7, and a response may carry `tracks`, a map from view (`agentview`,
//! `wrist`) to N×H×2 (K×N×H×2 when sampling) pixel positions in the image as it was sent.

pub mod connection;
pub mod wire;

use std::time::Duration;

use libero_interface::{
    ActionChunk, Needs, Observation, Policy, PolicyError, Preprocessing, Prompt, RgbImage, SampleRequest, Simulator,
    TaskInfo, TrackSeries, View, mirrored_u,
};
use rmpv::Value;

pub use connection::{Connection, Settings};
use wire::NdArray;

/// LIBERO renders 256² images; openpi's LIBERO client resizes them to 224².
pub const RENDER_SIZE: usize = 256;
pub const MODEL_SIZE: usize = 224;

/// The address and options of a remote model, from the text after `openpi:` (or a world
/// model's or critic's `ws://...`).
#[derive(Debug, Clone, PartialEq)]
pub struct Remote {
    pub urls: Vec<String>,
    pub settings: Settings,
    pub prompt: Prompt,
}

impl Remote {
    pub fn parse(text: &str) -> Result<Remote, PolicyError> {
        let bad = |why: String| {
            PolicyError::Spec(format!(
                "remote '{text}': {why} (expected ws://HOST:PORT[+ws://HOST:PORT...][?prompt=libero&timeout=S&connect_timeout=S])"
            ))
        };
        let (urls, options) = text.split_once('?').unwrap_or((text, ""));
        let urls: Vec<String> = urls.split('+').map(str::to_string).collect();
        if let Some(u) = urls.iter().find(|u| !u.starts_with("ws://") || u.len() <= 5) {
            return Err(bad(format!("'{u}' is not a ws:// address")));
        }
        let mut remote = Remote { urls, settings: Settings::default(), prompt: Prompt::Bddl };
        for option in options.split('&').filter(|o| !o.is_empty()) {
            let (key, value) = option.split_once('=').ok_or_else(|| bad(format!("option '{option}' has no value")))?;
            let seconds = || {
                value
                    .parse::<f64>()
                    .ok()
                    .filter(|s| s.is_finite() && *s > 0.0)
                    .map(Duration::from_secs_f64)
                    .ok_or_else(|| bad(format!("{key} must be a positive number of seconds")))
            };
            match key {
                "prompt" if value == "libero" => remote.prompt = Prompt::Libero,
                "prompt" if value == "bddl" => remote.prompt = Prompt::Bddl,
                "prompt" => return Err(bad("prompt is bddl or libero".into())),
                "timeout" => remote.settings.request_timeout = seconds()?,
                "connect_timeout" => remote.settings.connect_timeout = seconds()?,
                "max_reply_mb" => {
                    remote.settings.max_reply_bytes = value
                        .parse::<usize>()
                        .ok()
                        .filter(|mb| (1..=4095).contains(mb))
                        .map(|mb| mb << 20)
                        .ok_or_else(|| bad("max_reply_mb must be a whole number of MiB from 1 to 4095".into()))?
                }
                _ => return Err(bad(format!("unknown option '{key}'"))),
            }
        }
        Ok(remote)
    }

    /// A connection to the server worker `worker` uses.
    pub fn connect(&self, worker: usize) -> Result<Connection, PolicyError> {
        Ok(Connection::new(&self.urls[worker % self.urls.len()], self.settings.clone())?)
    }

    pub fn prompt_for(&self, task: &TaskInfo) -> String {
        self.prompt.text(task).to_string()
    }
}

pub fn failed(e: impl std::fmt::Display) -> PolicyError {
    PolicyError::Failed(e.to_string())
}

pub struct OpenPi {
    remote: Remote,
    connection: Connection,
    prompt: String,
    /// The instruction the episode started with: a perturbation that restates it during the
    /// episode (LIBERO-PRO 2.0's D21) changes `Observation::instruction`, which is then sent.
    told: String,
    /// Actions the episode executes of each chunk (`TaskInfo::replan`).
    replan: usize,
}

impl OpenPi {
    pub fn new(remote: Remote, worker: usize) -> Result<Self, PolicyError> {
        Ok(OpenPi {
            connection: remote.connect(worker)?,
            remote,
            prompt: String::new(),
            told: String::new(),
            replan: 1,
        })
    }

    fn query(&mut self, obs: &Observation, sampling: Option<&SampleRequest>) -> Result<Value, PolicyError> {
        let prompt = if obs.instruction == self.told { &self.prompt } else { &obs.instruction };
        let mut entries = observation_entries(obs, prompt)?;
        if let Some(r) = sampling {
            entries.push(("num_samples", Value::from(r.k as u64)));
            entries.push(("noise_scale", Value::from(r.noise_scale)));
        }
        Ok(self.connection.request(&wire::map(entries))?)
    }
}

/// The LIBERO request entries openpi's example sends.
pub fn observation_entries(obs: &Observation, prompt: &str) -> Result<Vec<(&'static str, Value)>, PolicyError> {
    let image = |name: &str| {
        obs.images
            .get(name)
            .map(|i| to_model_image(i).to_value())
            .ok_or_else(|| failed(format!("the observation has no {name} image")))
    };
    Ok(vec![
        ("observation/image", image("agentview")?),
        ("observation/wrist_image", image("wrist")?),
        ("observation/state", NdArray::f64(vec![8], &obs.state.openpi_state()).to_value()),
        ("prompt", Value::from(prompt)),
    ])
}

impl Policy for OpenPi {
    fn needs(&self) -> Needs {
        Needs { cameras: View::all_names(), image_size: RENDER_SIZE, ..Needs::default() }
    }

    fn connect(&mut self) -> Result<(), PolicyError> {
        Ok(self.connection.ensure_connected()?)
    }

    fn preprocessing(&self) -> Preprocessing {
        Preprocessing {
            images: format!(
                "rotated 180° (openpi's [::-1, ::-1]), resize_with_pad to {MODEL_SIZE}² with PIL's bilinear filter; state eef pos + axis-angle + gripper qpos"
            ),
            prompt: self.remote.prompt.describe().into(),
        }
    }

    fn reset(&mut self, task: &TaskInfo, _: u64) -> Result<(), PolicyError> {
        self.prompt = self.remote.prompt_for(task);
        self.told = task.instruction.clone();
        self.replan = task.replan.max(1);
        Ok(self.connection.ensure_connected()?)
    }

    fn act(&mut self, obs: &Observation) -> Result<ActionChunk, PolicyError> {
        let response = self.query(obs, None)?;
        let mut chunk = chunks(&response, None)
            .map_err(|e| PolicyError::BadReply(format!("{}: {e}", self.connection.url())))?
            .remove(0);
        chunk.server_seconds = server_seconds(&response);
        // openpi's LIBERO client asserts `len(action_chunk) >= replan_steps`.
        if chunk.actions.len() < self.replan {
            return Err(PolicyError::BadReply(format!(
                "{}: a chunk of {} actions, shorter than --replan {}",
                self.connection.url(),
                chunk.actions.len(),
                self.replan
            )));
        }
        Ok(chunk)
    }

    fn sample(
        &mut self,
        obs: &Observation,
        request: &SampleRequest,
        _: Option<&mut dyn Simulator>,
    ) -> Result<Vec<ActionChunk>, PolicyError> {
        let response = self.query(obs, Some(request))?;
        chunks(&response, Some(request.k)).map_err(|e| PolicyError::BadReply(format!("{}: {e}", self.connection.url())))
    }
}

/// The action chunks (and tracks) of a response: `actions` H×7, or K×H×7 when `k` samples were
/// asked for.
/// `server_timing["infer_ms"]` of an openpi response (its `WebsocketPolicyServer` adds it), in
/// seconds.
fn server_seconds(response: &Value) -> Option<f64> {
    let timing = wire::get(response, "server_timing")?;
    let infer = wire::get(timing, "infer_ms")?;
    infer.as_f64().or_else(|| infer.as_i64().map(|v| v as f64)).map(|ms| ms / 1000.0)
}

fn chunks(response: &Value, k: Option<usize>) -> Result<Vec<ActionChunk>, String> {
    let actions = wire::array(response, "actions").map_err(|e| e.to_string())?;
    let values = actions.to_f64().map_err(|e| e.to_string())?;
    let (n, h) = match (k, actions.shape.as_slice()) {
        (None, [h, 7]) => (1, *h),
        (Some(k), [n, h, 7]) if *n == k => (k, *h),
        (Some(k), shape) => {
            return Err(format!(
                "asked for {k} samples, got actions of shape {shape:?} (expected [{k}, H, 7]; does the server implement num_samples?)"
            ));
        }
        (None, shape) => return Err(format!("actions have shape {shape:?}, expected [H, 7]")),
    };
    let mut out: Vec<ActionChunk> = (0..n)
        .map(|i| ActionChunk {
            actions: (0..h).map(|t| std::array::from_fn(|d| values[(i * h + t) * 7 + d])).collect(),
            ..ActionChunk::default()
        })
        .collect();
    if let Some(tracks) = wire::get(response, "tracks") {
        let views = tracks.as_map().ok_or("'tracks' must be a map from view to array")?;
        for (view, v) in views {
            let view = view.as_str().ok_or("track views must be str keys")?;
            let a = NdArray::from_value(v)
                .ok_or_else(|| format!("tracks['{view}'] is not an array"))?
                .map_err(|e| e.to_string())?;
            let xy = a.to_f64().map_err(|e| e.to_string())?;
            let (kk, pts, steps) = match (k, a.shape.as_slice()) {
                (None, [p, s, 2]) => (1, *p, *s),
                (Some(k), [kk, p, s, 2]) if *kk == k => (k, *p, *s),
                (_, shape) => {
                    return Err(format!(
                        "tracks['{view}'] has shape {shape:?}, expected [{}N, H, 2]",
                        if k.is_some() { "K, " } else { "" }
                    ));
                }
            };
            for (i, chunk) in out.iter_mut().enumerate().take(kk) {
                let view_tracks: Vec<Vec<[f64; 2]>> = (0..pts)
                    .map(|p| {
                        (0..steps)
                            .map(|s| {
                                from_model_pixel([
                                    xy[((i * pts + p) * steps + s) * 2],
                                    xy[((i * pts + p) * steps + s) * 2 + 1],
                                ])
                            })
                            .collect()
                    })
                    .collect();
                chunk.tracks.get_or_insert_with(TrackSeries::new).insert(view.to_string(), view_tracks);
            }
        }
    }
    Ok(out)
}

/// An upright image as openpi's LIBERO client sends it: turned 180° from OpenGL's bottom-up
/// rows (upright, mirrored left–right), then `resize_with_pad` to 224².
pub fn to_model_image(img: &RgbImage) -> NdArray {
    let out = resize_with_pad(&img.mirrored(), MODEL_SIZE, MODEL_SIZE);
    NdArray::u8(vec![out.height, out.width, 3], out.data)
}

/// A pixel of the sent (mirrored, 224²) image in the upright 256² image the benchmark's tracks use.
fn from_model_pixel([u, v]: [f64; 2]) -> [f64; 2] {
    let s = RENDER_SIZE as f64 / MODEL_SIZE as f64;
    [mirrored_u(u * s, RENDER_SIZE), v * s]
}

/// A benchmark-track pixel (upright, `size`²) in the sent image's pixels.
pub fn to_model_pixel([u, v]: [f64; 2], size: usize) -> [f64; 2] {
    let s = MODEL_SIZE as f64 / size as f64;
    [mirrored_u(u, size) * s, v * s]
}

/// `openpi_client.image_tools.resize_with_pad`: keep the aspect ratio, resize with PIL's
/// bilinear filter, centre on a black canvas.
pub fn resize_with_pad(img: &RgbImage, height: usize, width: usize) -> RgbImage {
    if img.width == width && img.height == height {
        return img.clone();
    }
    let ratio = (img.width as f64 / width as f64).max(img.height as f64 / height as f64);
    let (rw, rh) = ((img.width as f64 / ratio) as usize, (img.height as f64 / ratio) as usize);
    let resized = pil_bilinear(img, rw, rh);
    let (px, py) = ((width - rw) / 2, (height - rh) / 2);
    let mut data = vec![0u8; width * height * 3];
    for y in 0..rh {
        data[((y + py) * width + px) * 3..((y + py) * width + px + rw) * 3]
            .copy_from_slice(&resized.data[y * rw * 3..(y + 1) * rw * 3]);
    }
    RgbImage { width, height, data }
}

/// Pillow's `Image.resize(..., BILINEAR)` on 8-bit RGB (`libImaging/Resample.c`): a triangle
/// filter widened by the scale when shrinking, fixed-point weights with 22 fractional bits, a
/// horizontal pass rounded to 8 bits, then a vertical pass.
fn pil_bilinear(img: &RgbImage, out_w: usize, out_h: usize) -> RgbImage {
    const PRECISION_BITS: u32 = 32 - 8 - 2;
    struct Coeffs {
        bounds: Vec<(usize, usize)>,
        weights: Vec<Vec<i64>>,
    }
    fn coeffs(in_size: usize, out_size: usize) -> Coeffs {
        let scale = in_size as f64 / out_size as f64;
        let filterscale = scale.max(1.0);
        let support = filterscale;
        let (mut bounds, mut weights) = (Vec::with_capacity(out_size), Vec::with_capacity(out_size));
        for xx in 0..out_size {
            let center = (xx as f64 + 0.5) * scale;
            let xmin = ((center - support + 0.5) as i64).max(0) as usize;
            let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize - xmin;
            let ss = 1.0 / filterscale;
            let w: Vec<f64> =
                (0..xmax).map(|x| (1.0 - (((x + xmin) as f64 - center + 0.5) * ss).abs()).max(0.0)).collect();
            let total: f64 = w.iter().sum();
            let fixed = w
                .iter()
                .map(|&k| {
                    let k = if total != 0.0 { k / total } else { k } * (1u64 << PRECISION_BITS) as f64;
                    (if k < 0.0 { k - 0.5 } else { k + 0.5 }) as i64
                })
                .collect();
            bounds.push((xmin, xmax));
            weights.push(fixed);
        }
        Coeffs { bounds, weights }
    }
    let clip = |s: i64| (s >> PRECISION_BITS).clamp(0, 255) as u8;
    let half = 1i64 << (PRECISION_BITS - 1);
    let (horiz, vert) = (coeffs(img.width, out_w), coeffs(img.height, out_h));
    let mut temp = vec![0u8; out_w * img.height * 3];
    if out_w != img.width {
        for y in 0..img.height {
            for (xx, (&(xmin, n), k)) in horiz.bounds.iter().zip(&horiz.weights).enumerate() {
                for c in 0..3 {
                    let s: i64 =
                        half + (0..n).map(|x| img.data[(y * img.width + xmin + x) * 3 + c] as i64 * k[x]).sum::<i64>();
                    temp[(y * out_w + xx) * 3 + c] = clip(s);
                }
            }
        }
    } else {
        temp.copy_from_slice(&img.data);
    }
    if out_h == img.height {
        return RgbImage { width: out_w, height: out_h, data: temp };
    }
    let mut data = vec![0u8; out_w * out_h * 3];
    for (yy, (&(ymin, n), k)) in vert.bounds.iter().zip(&vert.weights).enumerate() {
        for x in 0..out_w * 3 {
            let s: i64 = half + (0..n).map(|y| temp[(ymin + y) * out_w * 3 + x] as i64 * k[y]).sum::<i64>();
            data[yy * out_w * 3 + x] = clip(s);
        }
    }
    RgbImage { width: out_w, height: out_h, data }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remote_specs_parse_and_bad_ones_say_why() {
        let r = Remote::parse("ws://a:1+ws://b:2?prompt=libero&timeout=5").unwrap();
        assert_eq!(r.urls, ["ws://a:1", "ws://b:2"]);
        assert_eq!(r.prompt, Prompt::Libero);
        assert_eq!(r.settings.request_timeout, Duration::from_secs(5));
        let err = |s: &str| Remote::parse(s).unwrap_err().to_string();
        assert!(err("http://a:1").contains("not a ws:// address"));
        assert!(err("ws://a:1?timeout=-1").contains("positive number of seconds"));
        assert!(err("ws://a:1?color=red").contains("unknown option 'color'"));
    }

    #[test]
    fn model_images_are_mirrored_and_resized_to_224() {
        let img =
            RgbImage { width: 256, height: 256, data: (0..256 * 256 * 3).map(|i| ((i / 3) % 256) as u8).collect() };
        let a = to_model_image(&img);
        assert_eq!((a.dtype.as_str(), a.shape.as_slice()), ("|u1", &[224, 224, 3][..]));
        // Column x of the upright image is column 255 − x after mirroring: values fall along a row.
        assert!(a.data[0] > a.data[223 * 3]);
        // A flat image stays flat through the filter (weights sum to one).
        let flat = RgbImage { width: 256, height: 256, data: vec![77; 256 * 256 * 3] };
        assert!(to_model_image(&flat).data.iter().all(|&v| v == 77));
        let wide = resize_with_pad(&RgbImage { width: 320, height: 160, data: vec![200; 320 * 160 * 3] }, 224, 224);
        assert_eq!((wide.data[0], wide.data[(112 * 224 + 112) * 3]), (0, 200));
    }

    #[test]
    fn responses_become_chunks_with_tracks_in_benchmark_pixels() {
        let actions =
            NdArray::f32(vec![2, 7], &[0.1, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let tracks =
            wire::map(vec![("agentview", NdArray::f64(vec![1, 2, 2], &[224.0, 0.0, 112.0, 112.0]).to_value())]);
        let response = wire::map(vec![("actions", actions.to_value()), ("tracks", tracks)]);
        let c = chunks(&response, None).unwrap();
        assert_eq!(c.len(), 1);
        assert!((c[0].actions[1][0] - 0.2).abs() < 1e-7 && c[0].actions[1][6] == 1.0);
        assert_eq!(c[0].tracks.as_ref().unwrap()["agentview"][0], [[0.0, 0.0], [128.0, 128.0]]);
        assert!(chunks(&response, Some(3)).unwrap_err().contains("num_samples"));
        let bad = wire::map(vec![("actions", NdArray::f64(vec![6], &[0.0; 6]).to_value())]);
        assert!(chunks(&bad, None).unwrap_err().contains("expected [H, 7]"));
        let [u, v] = to_model_pixel(from_model_pixel([10.0, 20.0]), RENDER_SIZE);
        assert!((u - 10.0).abs() < 1e-9 && (v - 20.0).abs() < 1e-9);
    }
}
