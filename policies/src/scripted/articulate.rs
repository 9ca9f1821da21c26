//! Working a joint: a drawer pulled by its handle or pushed shut, a knob grasped and twisted, a
//! door pushed shut round its hinge or swung open by its handle.

use libero_interface::{Part, PolicyError, World, WorldObject};
use nalgebra::Rotation3;

use super::geometry::*;
use super::hand::*;
use super::{GRIP_STEPS, MOTION_TIMEOUT, Phase, Progress, STALL_STEPS, advance, object, transit};

/// How a joint is worked: a drawer pulled by its handle or pushed shut, a knob grasped and
/// twisted, a door pushed shut round its hinge or swung open by its handle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Motion {
    Pull,
    Push,
    Twist,
    Swing,
}

/// A door opened less than this fraction of its range is swung by its handle; further open, it
/// is pushed from inside.
const SWUNG: f64 = 0.2;

#[allow(clippy::too_many_arguments)]
pub(super) fn articulate_step(
    p: &mut Progress,
    world: &World,
    h: &Hand,
    home: (V3, V3),
    name: &str,
    joint: &str,
    up: bool,
    prerequisite: bool,
) -> Result<[f64; 7], PolicyError> {
    let obj = object(world, name)?;
    let j = obj
        .joints
        .iter()
        .find(|j| j.name == joint)
        .ok_or_else(|| PolicyError::Failed(format!("scripted: '{name}' has no joint '{joint}'")))?;
    let moving: Vec<&Part> = obj.parts.iter().filter(|q| q.body == j.body).collect();
    if moving.is_empty() {
        return Err(PolicyError::Failed(format!("scripted: joint '{joint}' of '{name}' moves no collision geometry")));
    }
    let points: Vec<V3> = moving.iter().flat_map(|q| corners(q)).collect();
    let (axis, anchor) = (v(j.axis), v(j.anchor));
    let goal_q = if up { j.range[1] } else { j.range[0] };
    let sign = (goal_q - j.qpos).signum();
    let timed_out = p.steps > MOTION_TIMEOUT || p.still > STALL_STEPS;
    let done = if prerequisite {
        (goal_q - j.qpos).abs() < 0.15 * (j.range[1] - j.range[0])
    } else {
        world.goal[p.atom].holds
    };
    // Knobs turn on the spot; a part reaching far from its hinge is a door. A closed door is
    // swung open by its handle until the arm can reach no further round the hinge (a third of
    // the microwave's range), then pushed the rest of the way from inside. Chosen once per
    // attempt, with the grasp.
    let reach = points.iter().map(|q| (q - anchor - axis * axis.dot(&(q - anchor))).norm()).fold(0.0, f64::max);
    let closed_q = if up { j.range[0] } else { j.range[1] };
    let opened = (j.qpos - closed_q) / (goal_q - closed_q);
    let motion = *p.motion.get_or_insert(if !j.slide && reach < 0.08 {
        Motion::Twist
    } else if j.slide && !up {
        Motion::Pull
    } else if !j.slide && !up && opened < SWUNG {
        Motion::Swing
    } else {
        Motion::Push
    });
    // The direction the moving part's surface travels where the hand works it.
    let travel = |at: &V3| -> V3 {
        if j.slide {
            axis * sign
        } else {
            let r = at - anchor - axis * axis.dot(&(at - anchor));
            axis.cross(&r).try_normalize(1e-9).unwrap_or(V3::x()) * sign
        }
    };
    // A door's edge, the point of it farthest from the hinge; where a drawer's pull starts.
    let edge = points
        .iter()
        .copied()
        .max_by(|a, c| (a - anchor).xy().norm().total_cmp(&(c - anchor).xy().norm()))
        .expect("points");
    // Out of the face, where the hand pulls: along a slide, or round the hinge at the edge.
    let out = travel(if j.slide { &anchor } else { &edge });
    // The handle: the geoms standing out furthest along the pull.
    let handle = || -> Vec<&Part> {
        let front = points.iter().map(|q| q.dot(&out)).fold(f64::NEG_INFINITY, f64::max);
        moving.iter().copied().filter(|q| interval(&corners(q), &out).1 > front - 0.025).collect()
    };
    if p.grasp.is_none() {
        p.grasp = Some(match motion {
            // A drawer's handle pinched top and bottom by the fingers pointing into the face.
            Motion::Pull => {
                let handle: Vec<V3> = handle().into_iter().flat_map(corners).collect();
                Grasp { pos: Aabb::of(&handle).center() - out * 0.005, axis: V3::z() }
            }
            // A door's handle by its bar, the part of it standing out furthest (a microwave's
            // is a vertical bar on two stand-offs), pinched across its long side.
            Motion::Swing => {
                let bar = handle()
                    .into_iter()
                    .max_by(|a, c| interval(&corners(a), &out).1.total_cmp(&interval(&corners(c), &out).1))
                    .expect("a handle");
                let b = Aabb::of(&corners(bar));
                let long =
                    V3::from_fn(|k, _| if (0..3).all(|i| b.hi[k] - b.lo[k] >= b.hi[i] - b.lo[i]) { 1.0 } else { 0.0 });
                let across = out.cross(&long).try_normalize(1e-9).unwrap_or(V3::z());
                Grasp { pos: b.center(), axis: across }
            }
            Motion::Twist => {
                let knob = WorldObject { parts: moving.iter().map(|q| (*q).clone()).collect(), ..obj.clone() };
                plan_grasp(&knob, false, &|_| true)
            }
            // Behind the face that leads the motion, at the part's middle height, the closed
            // fingers 4 cm off it (for a door, two thirds of the way out from the hinge).
            Motion::Push => {
                let b = Aabb::of(&points);
                let mut at = b.center();
                if !j.slide {
                    at = anchor + (edge - anchor) * 0.7;
                    at.z = b.center().z;
                }
                let t = travel(&at);
                let back = points.iter().map(|q| (q - at).dot(&t)).fold(f64::INFINITY, f64::min);
                let pos = at + t * (back - 0.04);
                Grasp { pos, axis: V3::new(-t.y, t.x, 0.0).try_normalize(1e-9).unwrap_or(V3::x()) }
            }
        });
        p.carry_z = points.iter().map(|q| q.z).fold(f64::NEG_INFINITY, f64::max) + 0.10;
    }
    let g = p.grasp.expect("planned above");
    let grip = if motion == Motion::Push { 1.0 } else { -1.0 };
    // A pull or swing comes in horizontally from 10 cm in front of the handle; the others from
    // above.
    let (approach, pre) = if matches!(motion, Motion::Pull | Motion::Swing) {
        (-out, g.pos + out * 0.10)
    } else {
        (-V3::z(), transit(p, h, V3::new(g.pos.x, g.pos.y, p.carry_z.max(g.pos.z + 0.08))))
    };
    Ok(match p.phase {
        Phase::Approach => {
            if reached_pose(h, pre, approach, g.axis, 0.02) || timed_out {
                advance(p, Phase::Descend);
            }
            steer_pose(h, pre, approach, g.axis, 1.0, grip)
        }
        Phase::Descend => {
            if reached_pose(h, g.pos, approach, g.axis, 0.008) || timed_out {
                advance(p, if motion == Motion::Push { Phase::Carry } else { Phase::Close });
            }
            steer_pose(h, g.pos, approach, g.axis, 0.7, grip)
        }
        Phase::Close => {
            if p.steps >= GRIP_STEPS {
                advance(p, Phase::Carry);
            }
            steer_pose(h, g.pos, approach, g.axis, 0.3, 1.0)
        }
        Phase::Carry => {
            // Fingers shut on nothing: the handle slipped out; let go and take it again where
            // it is now.
            let lost = motion == Motion::Swing && (h.fingertips[0] - h.fingertips[1]).norm() < 0.01;
            if done || lost || p.steps > 2 * MOTION_TIMEOUT || (p.steps > 10 && p.still > STALL_STEPS) {
                advance(p, Phase::Release);
            }
            let remaining = (goal_q - j.qpos).abs();
            match motion {
                Motion::Twist => {
                    // Turn the hand about the joint axis, the fingers round the knob.
                    let turn =
                        Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), sign * remaining.min(0.3));
                    let to = anchor + turn * (h.pos - anchor);
                    steer(h, to, turn * h.closing, 0.5, 1.0)
                }
                Motion::Swing => {
                    // Round the hinge with the handle, the hand turning with the door.
                    let turn =
                        Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), sign * remaining.min(0.05));
                    let to = anchor + turn * (h.pos - anchor);
                    steer_pose(h, to, turn * h.approach, turn * h.closing3, 0.6, 1.0)
                }
                Motion::Pull | Motion::Push => {
                    let step = if j.slide { remaining.min(0.05) } else { (remaining * reach).min(0.05) };
                    let to = h.pos + travel(&h.pos) * (step + 0.01);
                    steer_pose(h, V3::new(to.x, to.y, g.pos.z), approach, g.axis, 0.6, 1.0)
                }
            }
        }
        Phase::Release => {
            if p.steps >= GRIP_STEPS / 2 || motion == Motion::Push {
                advance(p, Phase::Retreat);
            }
            // A hand turned with a door lets go of the handle as it is.
            if motion == Motion::Swing {
                return Ok(steer_pose(h, h.pos, h.approach, h.closing3, 0.0, -1.0));
            }
            steer(h, h.pos, h.closing, 0.0, -1.0)
        }
        Phase::Retreat => {
            let approach = if motion == Motion::Swing { h.approach } else { approach };
            if p.steps == 1 {
                p.retreat_z = (h.pos.z + FINGER_LENGTH + 0.03).max(p.carry_z);
            }
            // Back off first (out of the handle, or against a push so the fingers do not drag
            // the part back), then up, then home.
            let back = match motion {
                Motion::Pull => -approach * 0.08,
                Motion::Swing => -h.approach * 0.08,
                _ => -travel(&h.pos) * 0.03,
            };
            if p.steps < 8 {
                return Ok(steer_pose(h, h.pos + back, approach, h.closing3, 0.8, grip));
            }
            if p.steps < 16 {
                return Ok(steer_pose(h, V3::new(h.pos.x, h.pos.y, p.retreat_z), approach, h.closing3, 0.8, grip));
            }
            if (home.0 - h.pos).norm() < 0.03 || timed_out {
                p.grasp = None;
                p.motion = None;
                advance(p, if done { Phase::Done } else { Phase::Approach });
            }
            steer(h, home.0, home.1, 1.0, grip)
        }
        Phase::Lift | Phase::Lower | Phase::Insert | Phase::Done => {
            advance(p, Phase::Done);
            hold(h)
        }
    })
}
