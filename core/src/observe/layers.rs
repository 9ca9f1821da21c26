//! A fixed camera's unchanging part drawn once, not every frame.
//!
//! On a software rasterizer the cost of a frame is the faces and pixels drawn. Agentview stays
//! put for a whole episode, and most of what it sees does not change from one frame to the
//! next: geometry welded to the world (floor, walls, table, furniture, the robot's base) and
//! objects at rest, whose poses stay the same to the last bit of the `float` MuJoCo draws them
//! with. LIBERO's lights cast no shadows, so a moving body does not change another's pixels. So
//! those geoms are drawn into a multisampled colour and depth layer, and each frame
//! `mjr_render` draws only the rest (the arm, a held object); the layer is then laid over it
//! sample by sample where its depth is nearer. With MuJoCo's reverse-Z depth test that is the
//! sample drawing the whole scene keeps, so the image is the whole frame's (`tests/sim.rs`
//! checks every problem class and the variations that move cameras and lights).
//!
//! The layer is drawn again when what it shows changes: the camera, a light, a welded geom (a
//! fixture placed at reset), or any geom in it moving by a bit; and when a geom outside it has
//! kept still for [`SETTLED`] frames. Which geoms it holds changes the time a frame takes, never
//! its pixels. Where the composition would not be exact, the frame is drawn whole: shadows or
//! reflections on (the kitchen tables reflect), a translucent geom (MuJoCo blends those after
//! all opaque ones), no multisampling.

use std::mem::offset_of;

use gl::types::{GLenum, GLint, GLuint};
use mujoco_rs::mujoco_c::{
    mjr_render, mjrContext, mjrRect, mjtGeom, mjtObj, mjtRndFlag, mjvGLCamera, mjvGeom, mjvLight, mjvScene,
};
use mujoco_rs::prelude::MjModel;

use crate::observe::cull;

/// A geom's drawing fields, up to its label (all 4-byte fields, so no padding): type, mesh,
/// material, size, pose, colour.
const GEOM_KEY: usize = offset_of!(mjvGeom, label);
type GeomKey = [u8; GEOM_KEY];

/// Frames a geom outside the layer must keep still before the layer is drawn again with it.
pub(crate) const SETTLED: u32 = 2;

/// A fixed camera's layer and what it was drawn from.
struct Layer {
    camera: usize,
    fbo: GLuint,
    color: GLuint,
    depth: GLuint,
    /// The camera, lights, flags and welded geoms the layer shows.
    key: Vec<u8>,
    /// The other geoms in it (model geom id) as they were drawn.
    members: Vec<(usize, GeomKey)>,
    /// Per model geom: as it was in this camera's last frame, and for how many frames since.
    last: Vec<Option<(GeomKey, u32)>>,
    /// How often the layer was drawn (tests).
    draws: usize,
}

pub(crate) struct Layers {
    /// The compositing program; `None` where this OpenGL cannot compile it (frames are drawn
    /// whole).
    program: Option<GLuint>,
    layers: Vec<Layer>,
    /// Per model geom: whether its body is welded to the world.
    welded: Vec<bool>,
    ngeom: usize,
    key: Vec<u8>,
    dynamic: Vec<mjvGeom>,
}

const VERTEX: &str = "#version 400
void main() {
    // One triangle over the whole viewport.
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}";

// Reading gl_SampleID runs the shader once per sample, so every sample takes the layer's own.
const FRAGMENT: &str = "#version 400
uniform sampler2DMS color;
uniform sampler2DMS depth;
out vec4 rgba;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    rgba = texelFetch(color, p, gl_SampleID);
    gl_FragDepth = texelFetch(depth, p, gl_SampleID).r;
}";

/// Texture units the layer is read from, apart from the units MuJoCo's drawing binds (0, 1).
const UNITS: [u32; 2] = [6, 7];

fn bytes<T>(v: &T, len: usize) -> &[u8] {
    // SAFETY: `len` is at most the size of `T`, a plain C struct read as bytes.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), len.min(size_of::<T>())) }
}

fn geom_key(g: &mjvGeom) -> GeomKey {
    bytes(g, GEOM_KEY).try_into().expect("GEOM_KEY bytes")
}

/// A model geom (not a site or decoration) and its id.
fn model_geom(g: &mjvGeom) -> Option<usize> {
    (g.objtype == mjtObj::mjOBJ_GEOM as i32 && g.objid >= 0).then_some(g.objid as usize)
}

impl Layers {
    /// Needs the renderer's context current.
    pub(crate) fn new(model: &MjModel) -> Layers {
        // SAFETY: the caller's context is current; the program is this context's.
        let program = unsafe { compile() };
        if let Err(e) = &program {
            static NOTICE: std::sync::Once = std::sync::Once::new();
            NOTICE.call_once(|| eprintln!("note: drawing every frame whole ({e})"));
        }
        let welded = model.geom_bodyid().iter().map(|&b| model.body_weldid()[b as usize] == 0).collect();
        let ngeom = model.ffi().ngeom as usize;
        Layers { program: program.ok(), layers: Vec::new(), welded, ngeom, key: Vec::new(), dynamic: Vec::new() }
    }

    /// How often `camera`'s layer has been drawn.
    pub(crate) fn draws(&self, camera: usize) -> usize {
        self.layers.iter().find(|l| l.camera == camera).map_or(0, |l| l.draws)
    }

    /// Draws `scn` (updated for `camera`, which is fixed in the world) into MuJoCo's offscreen
    /// buffer in layers; false, having drawn nothing, where only a whole frame is faithful.
    ///
    /// # Safety
    /// The context `con` belongs to is current, and `scn` was made for its model.
    pub(crate) unsafe fn render(
        &mut self,
        camera: usize,
        viewport: mjrRect,
        scn: &mut mjvScene,
        con: &mjrContext,
    ) -> bool {
        let Some(program) = self.program else { return false };
        let geoms = unsafe { std::slice::from_raw_parts_mut(scn.geoms, scn.ngeom as usize) };
        let translucent = |g: &mjvGeom| g.rgba[3] < 0.995 && g.rgba[3] > 0.0;
        let head = average(&scn.camera);
        // mjr_render's rule: a plane seen from behind is drawn translucent.
        let behind = |g: &mjvGeom| {
            g.type_ == mjtGeom::mjGEOM_PLANE as i32
                && (0..3).map(|k| (head[k] - g.pos[k]) * g.mat[2 + 3 * k]).sum::<f32>() < 0.0
        };
        let lights = &scn.lights[..scn.nlight.clamp(0, 100) as usize];
        let flag = |f: mjtRndFlag| scn.flags[f as usize] != 0;
        let welded = |g: &mjvGeom| model_geom(g).is_some_and(|id| self.welded[id]);
        if con.offSamples == 0
            || scn.enabletransform != 0
            || scn.stereo != 0
            || flag(mjtRndFlag::mjRND_SEGMENT)
            || (con.shadowFBO != 0 && cull::casts_shadows(scn))
            || cull::reflects(scn, geoms)
            || geoms.iter().any(|g| translucent(g) || behind(g))
        {
            return false;
        }

        // What the layer's welded part shows: the camera, the lights, the flags, the welded geoms.
        let mut key = std::mem::take(&mut self.key);
        key.clear();
        key.extend_from_slice(bytes(&scn.camera, size_of::<[mjvGLCamera; 2]>()));
        for l in lights {
            key.extend_from_slice(bytes(l, offset_of!(mjvLight, headlight) + 2));
            key.extend_from_slice(bytes(&[l.bulbradius, l.intensity, l.range], 12));
        }
        key.extend_from_slice(&scn.flags);
        for g in geoms.iter().filter(|g| welded(g)) {
            key.extend_from_slice(&geom_key(g));
        }
        let at = match self.layers.iter().position(|l| l.camera == camera) {
            Some(at) => at,
            None => match unsafe { Layer::new(camera, viewport.width.max(viewport.height), self.ngeom, con) } {
                Ok(layer) => {
                    self.layers.push(layer);
                    self.layers.len() - 1
                }
                Err(_) => {
                    self.key = key;
                    return false;
                }
            },
        };
        let layer = &mut self.layers[at];

        // How long each other geom has kept still, and whether the layer still shows it as it is.
        let mut unchanged = true;
        let mut settled = false;
        let mut member = vec![false; self.ngeom];
        for (id, k) in &layer.members {
            member[*id] = true;
            unchanged &= geoms.iter().any(|g| model_geom(g) == Some(*id) && geom_key(g) == *k);
        }
        for g in geoms.iter().filter(|g| !welded(g) && g.rgba[3] > 0.0) {
            let Some(id) = model_geom(g) else { continue };
            let k = geom_key(g);
            let still = match &mut layer.last[id] {
                Some((last, frames)) if *last == k => {
                    *frames += 1;
                    *frames
                }
                slot => {
                    *slot = Some((k, 0));
                    0
                }
            };
            settled |= !member[id] && still >= SETTLED;
        }
        if layer.key != key || !unchanged || settled {
            // The layer: the welded geoms and every other geom unchanged since the last frame,
            // in the scene's order (a tie in depth goes to the geom drawn later).
            layer.members.clear();
            self.dynamic.clear();
            self.dynamic.extend_from_slice(geoms);
            let mut n = 0;
            for g in &self.dynamic {
                let id = model_geom(g);
                let still =
                    id.is_some_and(|id| layer.last[id].as_ref().is_some_and(|(_, f)| *f >= 1)) && g.rgba[3] > 0.0;
                if welded(g) || still {
                    if let Some(id) = id.filter(|_| !welded(g)) {
                        layer.members.push((id, geom_key(g)));
                    }
                    geoms[n] = g.clone();
                    n += 1;
                }
            }
            scn.ngeom = n as i32;
            unsafe {
                gl::BindFramebuffer(gl::FRAMEBUFFER, layer.fbo);
                // Ends with mjr_restoreBuffer, which binds MuJoCo's offscreen buffer again.
                mjr_render(viewport, scn, con);
            }
            std::mem::swap(&mut layer.key, &mut key);
            layer.draws += 1;
            member.fill(false);
            for (id, _) in &layer.members {
                member[*id] = true;
            }
            geoms.clone_from_slice(&self.dynamic);
            scn.ngeom = geoms.len() as i32;
        }
        self.key = key;

        // Geoms of alpha 0 change no pixel (blended with weight 0, depth not written): left out.
        self.dynamic.clear();
        self.dynamic.extend(
            geoms
                .iter()
                .filter(|g| !welded(g) && !model_geom(g).is_some_and(|id| member[id]) && g.rgba[3] > 0.0)
                .cloned(),
        );
        let n = self.dynamic.len();
        for (slot, g) in geoms.iter_mut().zip(self.dynamic.drain(..)) {
            *slot = g;
        }
        scn.ngeom = n as i32;
        unsafe {
            mjr_render(viewport, scn, con);
            composite(program, layer);
        }
        true
    }

    /// Frees the GL objects.
    ///
    /// # Safety
    /// The context they belong to is current.
    pub(crate) unsafe fn free(&mut self) {
        for l in self.layers.drain(..) {
            unsafe {
                gl::DeleteFramebuffers(1, &l.fbo);
                gl::DeleteTextures(2, [l.color, l.depth].as_ptr());
            }
        }
        if let Some(p) = self.program.take() {
            unsafe { gl::DeleteProgram(p) };
        }
    }
}

/// mjv_averageCamera's position: the head of the two eyes.
fn average(cams: &[mjvGLCamera; 2]) -> [f32; 3] {
    [0, 1, 2].map(|k| 0.5 * (cams[0].pos[k] + cams[1].pos[k]))
}

impl Layer {
    /// A layer the size of the viewport, with MuJoCo's sample count and depth format, so that
    /// the same faces rasterize to the same samples and depths.
    unsafe fn new(camera: usize, size: i32, ngeom: usize, con: &mjrContext) -> Result<Layer, String> {
        unsafe {
            let mut depth_format: GLint = 0;
            gl::BindRenderbuffer(gl::RENDERBUFFER, con.offDepthStencil);
            gl::GetRenderbufferParameteriv(gl::RENDERBUFFER, gl::RENDERBUFFER_INTERNAL_FORMAT, &mut depth_format);
            let mut t = [0; 2];
            gl::GenTextures(2, t.as_mut_ptr());
            for (tex, format) in t.iter().zip([gl::RGBA8 as GLenum, depth_format as GLenum]) {
                gl::BindTexture(gl::TEXTURE_2D_MULTISAMPLE, *tex);
                gl::TexImage2DMultisample(gl::TEXTURE_2D_MULTISAMPLE, con.offSamples, format, size, size, gl::TRUE);
            }
            gl::BindTexture(gl::TEXTURE_2D_MULTISAMPLE, 0);
            let mut fbo = 0;
            gl::GenFramebuffers(1, &mut fbo);
            gl::BindFramebuffer(gl::FRAMEBUFFER, fbo);
            gl::FramebufferTexture2D(gl::FRAMEBUFFER, gl::COLOR_ATTACHMENT0, gl::TEXTURE_2D_MULTISAMPLE, t[0], 0);
            gl::FramebufferTexture2D(
                gl::FRAMEBUFFER,
                gl::DEPTH_STENCIL_ATTACHMENT,
                gl::TEXTURE_2D_MULTISAMPLE,
                t[1],
                0,
            );
            let status = gl::CheckFramebufferStatus(gl::FRAMEBUFFER);
            gl::BindFramebuffer(gl::FRAMEBUFFER, con.offFBO);
            let layer = Layer {
                camera,
                fbo,
                color: t[0],
                depth: t[1],
                key: Vec::new(),
                members: Vec::new(),
                last: vec![None; ngeom],
                draws: 0,
            };
            if status != gl::FRAMEBUFFER_COMPLETE || gl::GetError() != gl::NO_ERROR {
                gl::DeleteFramebuffers(1, &layer.fbo);
                gl::DeleteTextures(2, t.as_ptr());
                return Err(format!("layer framebuffer incomplete (0x{status:x})"));
            }
            Ok(layer)
        }
    }
}

/// Lays `layer` over MuJoCo's offscreen buffer where its depth is nearer (greater: MuJoCo
/// draws with reverse Z and `GL_GEQUAL`), then leaves the state MuJoCo's drawing assumes.
unsafe fn composite(program: GLuint, layer: &Layer) {
    unsafe {
        gl::UseProgram(program);
        for (unit, tex) in UNITS.iter().zip([layer.color, layer.depth]) {
            gl::ActiveTexture(gl::TEXTURE0 + unit);
            gl::BindTexture(gl::TEXTURE_2D_MULTISAMPLE, tex);
        }
        gl::Disable(gl::CULL_FACE);
        gl::Disable(gl::BLEND);
        gl::Enable(gl::DEPTH_TEST);
        gl::DepthFunc(gl::GREATER);
        gl::DrawArrays(gl::TRIANGLES, 0, 3);
        gl::DepthFunc(gl::GEQUAL);
        for unit in UNITS {
            gl::ActiveTexture(gl::TEXTURE0 + unit);
            gl::BindTexture(gl::TEXTURE_2D_MULTISAMPLE, 0);
        }
        gl::ActiveTexture(gl::TEXTURE0);
        gl::UseProgram(0);
    }
}

unsafe fn compile() -> Result<GLuint, String> {
    unsafe fn shader(kind: GLenum, source: &str) -> Result<GLuint, String> {
        unsafe {
            let s = gl::CreateShader(kind);
            let src = std::ffi::CString::new(source).expect("no NUL in the shader");
            gl::ShaderSource(s, 1, &src.as_ptr(), std::ptr::null());
            gl::CompileShader(s);
            let mut ok = 0;
            gl::GetShaderiv(s, gl::COMPILE_STATUS, &mut ok);
            if ok == 0 {
                let mut log = vec![0u8; 1024];
                let mut len = 0;
                gl::GetShaderInfoLog(s, log.len() as i32, &mut len, log.as_mut_ptr().cast());
                gl::DeleteShader(s);
                return Err(format!(
                    "the compositing shader does not compile here: {}",
                    String::from_utf8_lossy(&log[..len.max(0) as usize]).trim()
                ));
            }
            Ok(s)
        }
    }
    unsafe {
        if !gl::CreateShader::is_loaded() || !gl::TexImage2DMultisample::is_loaded() {
            return Err("OpenGL lacks shaders or multisample textures".into());
        }
        let (v, f) = (shader(gl::VERTEX_SHADER, VERTEX)?, shader(gl::FRAGMENT_SHADER, FRAGMENT)?);
        let p = gl::CreateProgram();
        gl::AttachShader(p, v);
        gl::AttachShader(p, f);
        gl::LinkProgram(p);
        gl::DeleteShader(v);
        gl::DeleteShader(f);
        let mut ok = 0;
        gl::GetProgramiv(p, gl::LINK_STATUS, &mut ok);
        if ok == 0 {
            gl::DeleteProgram(p);
            return Err("the compositing program does not link".into());
        }
        gl::UseProgram(p);
        for (name, unit) in [(c"color", UNITS[0]), (c"depth", UNITS[1])] {
            gl::Uniform1i(gl::GetUniformLocation(p, name.as_ptr()), unit as GLint);
        }
        gl::UseProgram(0);
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use crate::observe::camera::{Drawing, Renderer, mujoco_camera};
    use crate::sim::{DUMMY_ACTION, edit, fixture};

    /// The fixture as LIBERO's scenes are: geoms in the visual group robosuite draws, no light
    /// casting shadows.
    fn as_libero(env: &mut crate::sim::Env) {
        // SAFETY: the Env's own model copy, nothing else reading it.
        unsafe {
            let m = &mut *env.model_ptr();
            for g in 0..m.ngeom as usize {
                *m.geom_group.add(g) = 1;
            }
            for l in 0..m.nlight as usize {
                *m.light_castshadow.add(l) = 0;
            }
        }
    }

    #[test]
    fn frames_drawn_in_layers_are_the_whole_frames() {
        let mut env = fixture::env(0.0);
        as_libero(&mut env);
        let mut layered = Renderer::new(&env, 64).unwrap();
        let mut whole = Renderer::with(&env, 64, Drawing { whole_frames: true, ..Drawing::default() }).unwrap();
        let mut action = DUMMY_ACTION.to_vec();
        action[0] = 0.5;
        action[2] = -0.5;
        for frame in 0..6 {
            env.step(&action, |_| {}).unwrap();
            let (a, b) = (layered.render(&mut env, "agentview").unwrap(), whole.render(&mut env, "agentview").unwrap());
            assert_eq!(a, b, "frame {frame}");
            assert_eq!(layered.render(&mut env, "wrist").unwrap(), whole.render(&mut env, "wrist").unwrap());
        }
        // Drawn with the welded geoms first, then again once the resting objects had kept still
        // for SETTLED frames, while the arm moved; the wrist camera rides the arm, so never.
        assert_eq!(layered.layer_draws(&env, "agentview"), 2);
        assert_eq!(layered.layer_draws(&env, "wrist"), 0);

        // A camera variation changes the static part: drawn again, and still the whole frame.
        let cam = mujoco_camera(&env, "agentview").unwrap();
        // SAFETY: as above.
        unsafe { edit::set_camera_pose(env.model_ptr(), cam, [1.6, 0.1, 1.4], [0.61, 0.36, 0.36, 0.61]) };
        env.forward();
        let moved = layered.render(&mut env, "agentview").unwrap();
        assert_eq!(moved, whole.render(&mut env, "agentview").unwrap());
        assert_eq!(layered.layer_draws(&env, "agentview"), 3);
        assert!(moved.data.iter().any(|&v| v > 0));

        // With a translucent geom in view (MuJoCo blends those last), frames are drawn whole.
        let plate = (0..env.model().ffi().ngeom as usize)
            .find(|&g| env.model().geom_bodyid()[g] == env.compiled.index.objects[1].body as i32)
            .unwrap();
        // SAFETY: as above.
        unsafe { *(*env.model_ptr()).geom_rgba.add(4 * plate + 3) = 0.5 };
        assert_eq!(layered.render(&mut env, "agentview").unwrap(), whole.render(&mut env, "agentview").unwrap());
        assert_eq!(layered.layer_draws(&env, "agentview"), 3);
    }
}
