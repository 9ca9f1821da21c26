//! LIBERO's initial placement samplers (`envs/regions`), seeded: fixtures on the workspace, and,
//! for scenes without a stored init state, movable objects and articulated joints from the BDDL
//! `(:init ...)` atoms.

use rand::Rng;

use crate::scene::{Arena, Scene};

#[derive(Debug, thiserror::Error)]
pub enum PlacementError {
    #[error("{bddl}: cannot place {object} without overlap after 5000 tries (LIBERO's RandomizationError)")]
    Exhausted { bddl: String, object: String },
    #[error(
        "{bddl}: init atom {atom} is not sampled yet (only On/In targets on the workspace and joint states are); use a stored init state"
    )]
    Unsupported { bddl: String, atom: String },
}

/// A body pose drawn by a sampler. `quat` is stored the way LIBERO stores it: fixtures get a true
/// `[w, x, y, z]` quaternion, movable objects the `[x, y, z, w]` vector LIBERO's table samplers
/// return and write unchanged into the free joint (a LIBERO quirk the stored init states carry).
#[derive(Debug, Clone)]
pub struct Placement {
    pub object: usize,
    pub pos: [f64; 3],
    pub quat: [f64; 4],
}

/// A joint value drawn for `(:init (Open x))` and the like, for each of the named joints.
#[derive(Debug, Clone)]
pub struct JointSetting {
    pub joints: Vec<String>,
    pub value: f64,
}

#[derive(Debug, Clone, Default)]
pub struct Layout {
    pub fixtures: Vec<Placement>,
    pub objects: Vec<Placement>,
    pub joints: Vec<JointSetting>,
}

/// numpy's `uniform(low, high)`, which also accepts `low > high`.
pub fn uniform(rng: &mut impl Rng, low: f64, high: f64) -> f64 {
    low + (high - low) * rng.r#gen::<f64>()
}

/// robosuite's `quat_multiply` on `[x, y, z, w]` quaternions.
fn quat_multiply_xyzw(q1: [f64; 4], q0: [f64; 4]) -> [f64; 4] {
    let [x0, y0, z0, w0] = q0;
    let [x1, y1, z1, w1] = q1;
    [
        x1 * w0 + y1 * z0 - z1 * y0 + w1 * x0,
        -x1 * z0 + y1 * w0 + z1 * x0 + w1 * y0,
        x1 * y0 - y1 * x0 + z1 * w0 + w1 * z0,
        -x1 * x0 - y1 * y0 - z1 * z0 + w1 * w0,
    ]
}

struct Placed {
    pos: [f64; 3],
    radius: f64,
    top: f64,
}

/// Fixtures on workspace regions (`MultiRegionRandomSampler`: no overlap check, yaw about z).
pub fn sample_fixtures(scene: &Scene, rng: &mut impl Rng) -> Vec<Placement> {
    let class = scene.class;
    let mut out = Vec::new();
    for atom in &scene.problem.init {
        let (Some(k), Some(r)) = (on_workspace(scene, atom), atom.args.get(1).and_then(|r| scene.problem.region(r)))
        else {
            continue;
        };
        if !scene.objects[k].is_fixture {
            continue;
        }
        let rect = r.ranges[rng.gen_range(0..r.ranges.len())];
        let o = class.workspace_offset;
        let x = uniform(rng, rect[0], rect[2]) + o[0];
        let y = uniform(rng, rect[1], rect[3]) + o[1];
        let z = class.fixture_z_offset + o[2] - scene.objects[k].bottom_offset[2];
        let yaw = uniform(rng, r.yaw_rotation[0].min(r.yaw_rotation[1]), r.yaw_rotation[0].max(r.yaw_rotation[1]));
        out.push(Placement { object: k, pos: [x, y, z], quat: [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()] });
    }
    out
}

/// The object index of `(On obj region)` where the region lies on the workspace.
fn on_workspace(scene: &Scene, atom: &crate::task::bddl::Atom) -> Option<usize> {
    let [obj, region] = &atom.args[..] else { return None };
    if atom.predicate != "on" {
        return None;
    }
    let r = scene.problem.region(region)?;
    if r.target != scene.class.workspace || r.ranges.is_empty() {
        return None;
    }
    scene.objects.iter().position(|o| &o.name == obj)
}

/// A full layout for a scene without stored init states.
pub fn sample_layout(scene: &Scene, rng: &mut impl Rng) -> Result<Layout, PlacementError> {
    let bddl = scene.bddl.display().to_string();
    let mut layout = Layout::default();
    let unsupported =
        |atom: &crate::task::bddl::Atom| PlacementError::Unsupported { bddl: bddl.clone(), atom: atom.to_string() };

    // Joint states first, as `_reset_internal` runs the property samplers before placement.
    for atom in &scene.problem.init {
        let Some(state) = ["open", "close", "turnon", "turnoff"].iter().find(|s| **s == atom.predicate) else {
            continue;
        };
        let target = &atom.args[0];
        let (owner, joints) = if let Some(o) = scene.object(target) {
            (o, o.joints.iter().filter(|j| Some(*j) != o.free_joint.as_ref()).cloned().collect::<Vec<_>>())
        } else if let Some(r) = scene.region(target) {
            let Some(o) = r.parent.as_deref().and_then(|p| scene.object(p)) else { return Err(unsupported(atom)) };
            (o, r.joints.clone())
        } else {
            return Err(unsupported(atom));
        };
        let info = &owner.info;
        let t = match *state {
            "open" => &info.open,
            "close" => &info.close,
            "turnon" => &info.turnon,
            _ => &info.turnoff,
        };
        if let Some(t) = t {
            layout.joints.push(JointSetting { joints, value: uniform(rng, t.ranges[0], t.ranges[1]) });
        }
    }

    layout.fixtures = sample_fixtures(scene, rng);
    let mut placed: Vec<Placed> = layout
        .fixtures
        .iter()
        .map(|p| {
            let o = &scene.objects[p.object];
            Placed { pos: p.pos, radius: o.horizontal_radius, top: o.top_offset[2] }
        })
        .collect();

    // TableRegionSampler (main table, floor) keeps objects inside the region;
    // Libero100TableRegionSampler (kitchen, living room, study) only checks overlaps.
    let keep_inside = matches!(scene.class.arena, Arena::Table | Arena::Floor);
    let o = scene.class.workspace_offset;
    for atom in &scene.problem.init {
        if matches!(atom.predicate.as_str(), "open" | "close" | "turnon" | "turnoff") {
            continue;
        }
        let Some(k) = on_workspace(scene, atom) else {
            if scene.object(&atom.args[0]).is_some_and(|obj| !obj.is_fixture) {
                return Err(unsupported(atom));
            }
            continue;
        };
        let obj = &scene.objects[k];
        if obj.is_fixture {
            continue;
        }
        let r = scene.problem.region(&atom.args[1]).expect("on_workspace found the region");
        let (radius, bottom) = (obj.horizontal_radius, obj.bottom_offset[2]);
        let mut chosen = None;
        for _ in 0..5000 {
            let rect = r.ranges[rng.gen_range(0..r.ranges.len())];
            let margin = if keep_inside { radius } else { 0.0 };
            let x = uniform(rng, rect[0] + margin, rect[2] - margin) + o[0];
            let y = uniform(rng, rect[1] + margin, rect[3] - margin) + o[1];
            let z = 0.01 + o[2] - bottom;
            let clash = placed.iter().any(|p| {
                ((x - p.pos[0]).powi(2) + (y - p.pos[1]).powi(2)).sqrt() <= p.radius + radius
                    && z - p.pos[2] <= p.top - bottom
            });
            if !clash {
                chosen = Some([x, y, z]);
                break;
            }
        }
        let pos = chosen.ok_or_else(|| PlacementError::Exhausted { bddl: bddl.clone(), object: obj.name.clone() })?;
        let mut quat = [0.0, 0.0, 0.0, 1.0];
        for axis in &obj.info.rotation {
            let a = uniform(rng, axis.range[0].min(axis.range[1]), axis.range[0].max(axis.range[1]));
            let (s, c) = ((a / 2.0).sin(), (a / 2.0).cos());
            let q = match axis.axis.as_str() {
                "x" => [s, 0.0, 0.0, c],
                "y" => [0.0, s, 0.0, c],
                _ => [0.0, 0.0, s, c],
            };
            quat = quat_multiply_xyzw(q, quat);
        }
        if let Some(init) = obj.info.init_quat {
            quat = quat_multiply_xyzw(quat, init);
        }
        placed.push(Placed { pos, radius, top: obj.top_offset[2] });
        layout.objects.push(Placement { object: k, pos, quat });
    }
    Ok(layout)
}
