//! Pick-and-place: grasp, lift, carry, put down on or into the target, back off.

use libero_interface::{Part, PolicyError, World, WorldObject, WorldRegion};
use nalgebra::Rotation3;

use super::clearance::{Clearance, DESCENT};
use super::geometry::*;
use super::hand::*;
use super::{GRIP_STEPS, Held, MOTION_TIMEOUT, Phase, Progress, STALL_STEPS, advance, object, retry, transit};

/// Where the held object's origin should go for `On`/`In` `target`: evenly spread spots when
/// several objects share a region, the spot with most room to a container's walls, else the
/// spot nearest the region's centre that is clear of other movable objects; on an object, its
/// origin. The height puts the object's bottom just above the surface.
pub(super) fn place_target(
    world: &World,
    held: &str,
    held_bottom: f64,
    target: &str,
    inside: bool,
) -> Result<V3, PolicyError> {
    let others: Vec<V3> = world
        .objects
        .iter()
        .filter(|(n, o)| o.movable && n.as_str() != held && n.as_str() != target)
        .map(|(_, o)| v(o.frame.pos))
        .collect();
    // The spot nearest the centre with room for the object, else the roomiest one.
    let free = |mut candidates: Vec<V3>| -> V3 {
        let clearance = |p: &V3| others.iter().map(|o| (o.xy() - p.xy()).norm()).fold(f64::INFINITY, f64::min);
        let centre = candidates[0];
        candidates.sort_by(|a, b| (a - centre).norm().total_cmp(&(b - centre).norm()));
        candidates.iter().find(|c| clearance(c) > 0.08).copied().unwrap_or_else(|| {
            candidates.into_iter().max_by(|a, b| clearance(a).total_cmp(&clearance(b))).expect("at least one candidate")
        })
    };
    if let Some(region) = world.regions.get(target) {
        let f = &region.frame;
        let (sx, sy) = (region.size[0], region.size[1]);
        // Candidates on a 3×3 grid over the region's inner half; the centre wins ties.
        let mut candidates = vec![v(f.pos)];
        for i in [-0.5, 0.0, 0.5] {
            for j in [-0.5, 0.0, 0.5] {
                candidates.push(v(f.to_world([i * sx, j * sy, 0.0])));
            }
        }
        // Several objects going to one region get evenly spread spots, in goal order, along the
        // region axis on which the held object is narrowest (a moka pot's handle then points
        // away from its neighbour); a single one the freest spot.
        let sharing: Vec<&str> = world
            .goal
            .iter()
            .filter(|a| matches!(a.predicate.as_str(), "on" | "in") && a.args.get(1).is_some_and(|t| t == target))
            .map(|a| a.args[0].as_str())
            .collect();
        let mut p = match sharing.iter().position(|o| *o == held) {
            Some(k) if sharing.len() > 1 => {
                let (ax, ay) = (v(f.axis(0)), v(f.axis(1)));
                let narrow = narrow_axis(object(world, held)?);
                let (axis, size) = if ax.dot(&narrow).abs() > ay.dot(&narrow).abs() { (ax, sx) } else { (ay, sy) };
                let t = -0.6 + 1.2 * k as f64 / (sharing.len() - 1) as f64;
                v(f.pos) + axis * (t * size)
            }
            _ if inside => fit_into(world, object(world, held)?, region, target),
            _ => free(candidates),
        };
        // On: the object's bottom just above the site's top face. In: its bottom near the
        // region's floor, its origin then inside; into a cavity, just above the real floor,
        // as the object slides in under the roof.
        if inside && enclosure(world, target).is_some() {
            p.z = cavity(world, region).map_or(f.pos[2] - region.size[2], |c| c.0) + held_bottom + 0.006;
            return Ok(p);
        }
        let surface = if inside { f.pos[2] - region.size[2] } else { f.pos[2] + region.size[2] };
        p.z = surface + held_bottom + if inside { 0.03 } else { 0.012 };
        return Ok(p);
    }
    let base = object(world, target)?;
    let top = bounds(base).hi.z;
    let mut p = v(base.frame.pos);
    p.z = top + held_bottom + 0.015;
    Ok(p)
}

pub(super) fn place_step(
    p: &mut Progress,
    world: &World,
    h: &Hand,
    name: &str,
    target: &str,
    inside: bool,
) -> Result<[f64; 7], PolicyError> {
    let obj = object(world, name)?;
    let origin = v(obj.frame.pos);
    if p.grasp.is_none() {
        p.tilt = V3::zeros();
        p.entry = if inside { enclosure(world, target) } else { None };
        let clearance = Clearance::new(world, h, name);
        let g = plan_grasp(obj, p.entry.is_some(), &|g| clearance.clear(g));
        p.carry_z = carry_height(world, obj, target, &g);
        // Onto a surface, the carry also clears what lies on the way (into a container or a
        // cavity the staging point, not the spot, is where the carry ends).
        if !inside {
            let to = place_target(world, name, origin.z - bounds(obj).lo.z, target, false)?;
            p.carry_z = clearance.carry_height(obj, &g, g.pos + (to - origin), p.carry_z);
        }
        p.grasp = Some(g);
    }
    let carry_z = p.carry_z;
    let timed_out = p.steps > MOTION_TIMEOUT || p.still > STALL_STEPS;
    Ok(match p.phase {
        Phase::Approach => {
            let g = p.grasp.expect("planned above");
            let above = transit(p, h, V3::new(g.pos.x, g.pos.y, g.pos.z + DESCENT));
            let down = lean(p, world, h, above);
            if reached_pose(h, above, down, g.axis, 0.02) || timed_out {
                advance(p, Phase::Descend);
            }
            steer_pose(h, above, down, g.axis, 1.0, -1.0)
        }
        Phase::Descend => {
            let g = p.grasp.expect("planned in Approach");
            let down = lean(p, world, h, g.pos);
            if reached_pose(h, g.pos, down, g.axis, 0.008) || timed_out {
                advance(p, Phase::Close);
            }
            // Not further down while the hand is short of a grasp near the base: the fingers
            // would come down on the object's top and tip it over.
            let short = near_base(world, h, g.pos) && (g.pos.xy() - h.pos.xy()).norm() > 0.015;
            let to = if short { V3::new(g.pos.x, g.pos.y, g.pos.z.max(h.pos.z)) } else { g.pos };
            steer_pose(h, to, down, g.axis, 0.7, -1.0)
        }
        Phase::Close => {
            let g = p.grasp.expect("planned in Approach");
            if p.steps >= GRIP_STEPS {
                let lowest = bounds(obj).lo.z;
                p.held =
                    Some(Held { origin: origin - h.pos, bottom: origin.z - lowest, hang: h.pos.z - lowest, carry_z });
                advance(p, Phase::Lift);
            }
            steer_pose(h, g.pos, leaning(p.tilt), g.axis, 0.3, 1.0)
        }
        Phase::Lift => {
            let g = p.grasp.expect("planned in Approach");
            let held = p.held.expect("captured in Close");
            // An object hanging lower than it was grasped (a plate pinched at its rim swings
            // down on the way up) is carried higher by as much.
            let sag = h.pos.z - bounds(obj).lo.z - held.hang;
            p.carry_z = held.carry_z + sag.max(0.0);
            let up = V3::new(g.pos.x, g.pos.y, p.carry_z);
            if !in_hand(obj, h, &held, 0.05, true) {
                retry(p);
            } else if reached_pose(h, up, leaning(p.tilt), h.closing, 0.02) || timed_out {
                let held = Held { origin: origin - h.pos, bottom: origin.z - bounds(obj).lo.z, ..held };
                p.held = Some(held);
                p.place = Some(place_target(world, name, held.bottom, target, inside)?);
                advance(p, Phase::Carry);
            }
            // Slowly off the support: a jerk swings a heavy object out of a rim pinch.
            let speed = if h.pos.z - g.pos.z < 0.04 { 0.25 } else { 0.8 };
            steer_pose(h, up, leaning(p.tilt), g.axis, speed, 1.0)
        }
        Phase::Carry | Phase::Lower | Phase::Insert => {
            let to = p.place.expect("planned in Lift");
            // A lean taken to reach the grasp is straightened out over a few steps once the
            // object is up: at once it would swing the object in the fingers.
            p.tilt *= 0.8;
            let down = leaning(p.tilt);
            if !in_hand(obj, h, &p.held.expect("captured in Close"), 0.06, false) {
                retry(p);
                return Ok(steer(h, h.pos, h.closing, 0.0, 1.0));
            }
            // Closed on the object, not the hand: where the object sits in the fingers now.
            let mut grip_goal = to - (origin - h.pos);
            // Into a cavity the object, as it hangs now, goes midway between floor and roof.
            if let Some((floor, roof)) = p.entry.and_then(|_| cavity(world, &world.regions[target])) {
                let b = bounds(obj);
                grip_goal.z = h.pos.z + (floor + roof) / 2.0 - (b.lo.z + b.hi.z) / 2.0;
            }
            // Into a cavity: while carrying, turn the object slowly until the hand, on its
            // handle, faces out of the opening; then come in through it from 15 cm out at the
            // final height without turning.
            let turn = p.entry.map_or(0.0, |out| {
                let hold_dir = h.pos - origin;
                signed_angle(&V3::new(hold_dir.x, hold_dir.y, 0.0), &out)
            });
            let axis = match p.entry {
                Some(_) if p.phase == Phase::Carry => {
                    Rotation3::from_axis_angle(&V3::z_axis(), turn.clamp(-0.15, 0.15)) * h.closing
                }
                Some(_) => h.closing,
                // Turned towards the placing yaw at most 0.15 rad a step: a quick turn swings a
                // heavy object (a frying pan held by its handle) out of the fingers.
                None => place_axis(world, target, inside, obj, h).map_or(p.grasp.expect("planned").axis, |a| {
                    Rotation3::from_axis_angle(&V3::z_axis(), yaw_between(&h.closing, &a).clamp(-0.15, 0.15))
                        * h.closing
                }),
            };
            // The staging point puts the object's leading side 3 cm outside the region's face.
            let staging = p.entry.map_or(grip_goal, |out| {
                let region = &world.regions[target];
                let face = (0..2).map(|k| (v(region.frame.axis(k)).dot(&out)).abs() * region.size[k]).sum::<f64>()
                    - (to - v(region.frame.pos)).dot(&out);
                let leading =
                    obj.parts.iter().flat_map(corners).map(|c| (c - origin).dot(&out)).fold(f64::INFINITY, f64::min);
                grip_goal + out * (face - leading + 0.03) + V3::z() * 0.005
            });
            match p.phase {
                Phase::Carry => {
                    let above = V3::new(staging.x, staging.y, carry_z);
                    if (reached(h, above, axis, 0.015) && turn.abs() < 0.15) || timed_out {
                        advance(p, Phase::Lower);
                    }
                    steer_pose(h, above, down, axis, 1.0, 1.0)
                }
                Phase::Lower if p.entry.is_some() => {
                    if reached(h, staging, axis, 0.01) || timed_out {
                        advance(p, Phase::Insert);
                    }
                    steer_pose(h, staging, down, axis, 0.6, 1.0)
                }
                _ => {
                    // Let go as soon as the atom holds (inside the region, resting on the target).
                    if world.goal[p.atom].holds || reached(h, grip_goal, axis, 0.008) || timed_out {
                        advance(p, Phase::Release);
                    }
                    steer_pose(h, grip_goal, down, axis, 0.6, 1.0)
                }
            }
        }
        Phase::Release => {
            if p.steps >= GRIP_STEPS {
                advance(p, Phase::Retreat);
            }
            steer(h, h.pos, h.closing, 0.0, -1.0)
        }
        Phase::Retreat => {
            // Straight up until the fingers are clear of whatever they let go of.
            if p.steps == 1 {
                p.retreat_z = (h.pos.z + FINGER_LENGTH + 0.03).max(carry_z);
            }
            // Out of a cavity the way the hand came in, first.
            if let Some(out) = p.entry.filter(|_| p.steps < 12) {
                return Ok(steer(h, h.pos + out * 0.05, h.closing, 0.5, -1.0));
            }
            let up = V3::new(h.pos.x, h.pos.y, p.retreat_z);
            if (up - h.pos).norm() < 0.02 || timed_out {
                if world.goal[p.atom].holds {
                    advance(p, Phase::Done);
                } else {
                    p.grasp = None;
                    advance(p, Phase::Approach);
                }
            }
            steer(h, up, h.closing, 0.8, -1.0)
        }
        Phase::Done => hold(h),
    })
}

/// The steepest lean (its tangent, about 30°) the fingers take towards a grasp.
const MAX_LEAN: f64 = 0.58;

/// The fingers' direction for a grasp at `target`, leaning further towards it while the hand
/// stands more than 1 cm short of it near the base and no longer gets closer: there the elbow
/// is folded to its limit (the Panda's joint 4 at -3.07) before a hand pointing straight down
/// gets to the grasp, and leaning the fingers towards the base moves the wrist away from it.
fn lean(p: &mut Progress, world: &World, h: &Hand, target: V3) -> V3 {
    let short = (target - h.pos).xy();
    if near_base(world, h, target) && short.norm() > 0.01 && p.shift.norm() < 0.001 && p.tilt.norm() < MAX_LEAN {
        let short = short.normalize() * 0.03;
        p.tilt += V3::new(short.x, short.y, 0.0);
        // Leaning turns the hand about the grip site, which stays put: not a stall.
        p.still = 0;
    }
    leaning(p.tilt)
}

/// Whether the hand falls short of `target` because it is near the robot's base: within 35 cm of
/// it (horizontally) and short on the base's side. Short elsewhere it is held by contact (a
/// finger on a book's edge), where leaning would only push it off the grasp.
fn near_base(world: &World, h: &Hand, target: V3) -> bool {
    let to_base = (v(world.base) - h.pos).xy();
    let short = (target - h.pos).xy();
    to_base.norm() < 0.35 && short.dot(&to_base) > 0.7 * short.norm() * to_base.norm()
}

/// Straight down, leaning by horizontal `tilt` (its tangent).
fn leaning(tilt: V3) -> V3 {
    (tilt - V3::z()).normalize()
}

/// Whether the object still sits in the hand as it did when the grasp closed (or when the lift
/// ended): its origin within `slack` of that offset from the grip site. While lifting, also
/// while its geometry stays within 1 cm of the span between the fingertips: a plate pinched at
/// its slanted rim swings down as it leaves the table and stays held.
fn in_hand(obj: &WorldObject, h: &Hand, held: &Held, slack: f64, lifting: bool) -> bool {
    (v(obj.frame.pos) - h.pos - held.origin).norm() < slack
        || (lifting && distance(obj, &h.fingertips[0], &h.fingertips[1]) < 0.01)
}

/// Where the held object's origin fits best into a container region: the spot on a 15 × 15 grid
/// over the region whose footprint (the object turned as [`place_axis`] will turn it) keeps the
/// most room to the container's own walls and dividers, sampled as points of its collision
/// boxes.
pub(super) fn fit_into(world: &World, obj: &WorldObject, region: &WorldRegion, target: &str) -> V3 {
    let f = &region.frame;
    // Walls only: above the floor, and under the roof of a cavity (or 5 cm over an open top).
    let above_top = if enclosure(world, target).is_some() { -0.02 } else { 0.05 };
    let (lo_z, hi_z) = (f.pos[2] - region.size[2] + 0.02, f.pos[2] + region.size[2] + above_top);
    // A box around the region's centre is the container's hull (a basket that is one mesh), not
    // a wall.
    let encloses = |part: &Part| contains(part, &v(f.pos));
    let walls: Vec<V3> = region
        .parent
        .as_ref()
        .and_then(|p| world.objects.get(p))
        .map(|parent| {
            let parent = WorldObject {
                parts: parent.parts.iter().filter(|q| !encloses(q)).cloned().collect(),
                ..parent.clone()
            };
            box_points(&parent).filter(|p| p.z > lo_z && p.z < hi_z).collect()
        })
        .unwrap_or_default();
    let narrow_obj = narrow_axis(obj);
    let (n, turn) = match place_axis_turn(region, obj) {
        Some((n, turn)) => (n, turn),
        None => (narrow_obj, 0.0),
    };
    let l = V3::new(-n.y, n.x, 0.0);
    let rot = Rotation3::from_axis_angle(&V3::z_axis(), turn);
    let points: Vec<V3> = obj.parts.iter().flat_map(corners).collect();
    let origin = v(obj.frame.pos);
    let turned: Vec<V3> = points.iter().map(|p| rot * (p - origin)).collect();
    let (n_lo, n_hi) = interval(&turned, &n);
    let (l_lo, l_hi) = interval(&turned, &l);
    let room = |q: &V3| {
        walls
            .iter()
            .map(|p| {
                ((p - q).dot(&n) - n_hi)
                    .max(n_lo - (p - q).dot(&n))
                    .max(((p - q).dot(&l) - l_hi).max(l_lo - (p - q).dot(&l)))
            })
            .fold(f64::INFINITY, f64::min)
    };
    let centre = v(f.pos);
    let mut best = (f64::NEG_INFINITY, centre);
    for i in 0..15 {
        for j in 0..15 {
            let (a, b) = (-0.9 + 1.8 * i as f64 / 14.0, -0.9 + 1.8 * j as f64 / 14.0);
            let q = v(f.to_world([a * region.size[0], b * region.size[1], 0.0]));
            // Room counts up to 2 cm; beyond that the spot nearer the centre wins.
            let score = room(&q).min(0.02) - 0.01 * (q - centre).norm();
            if score > best.0 {
                best = (score, q);
            }
        }
    }
    best.1
}

/// The closing axis that fits the held object into a target region narrower than the object's
/// long side: the object's narrow axis turned onto the region's. `None` where any yaw fits.
pub(super) fn place_axis(world: &World, target: &str, inside: bool, obj: &WorldObject, h: &Hand) -> Option<V3> {
    let region = world.regions.get(target).filter(|_| inside)?;
    let (_, turn) = place_axis_turn(region, obj)?;
    Some(Rotation3::from_axis_angle(&V3::z_axis(), turn) * h.closing)
}

/// The region's narrow horizontal axis and the yaw that turns the object's narrow axis onto it;
/// `None` where turning does not help: the object fits across the region's narrow side at any
/// yaw (a bowl in a drawer), or at none (a frying pan on a shelf).
pub(super) fn place_axis_turn(region: &WorldRegion, obj: &WorldObject) -> Option<(V3, f64)> {
    let (sx, sy) = (region.size[0], region.size[1]);
    let points: Vec<V3> = obj.parts.iter().flat_map(corners).collect();
    let widths: Vec<f64> = yaw_axes().map(|u| interval(&points, &u)).map(|(lo, hi)| hi - lo).collect();
    let (narrowest, widest) = widths.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), w| (lo.min(*w), hi.max(*w)));
    let across = 2.0 * sx.min(sy) - 0.01;
    if (sx - sy).abs() < 0.01 || widest < across || narrowest > across {
        return None;
    }
    let narrow = v(region.frame.axis(if sx <= sy { 0 } else { 1 }));
    let narrow = V3::new(narrow.x, narrow.y, 0.0).try_normalize(1e-6)?;
    Some((narrow, yaw_between(&narrow_axis(obj), &narrow)))
}

/// Grip-site height for moving between the pick and the place: the object's bottom 8 cm above
/// the whole target (a region's parent: the stove, not just its burner) and above where it
/// stands now.
pub(super) fn carry_height(world: &World, held: &WorldObject, target: &str, grasp: &Grasp) -> f64 {
    let b = bounds(held);
    let target_object = world.regions.get(target).and_then(|r| r.parent.as_deref()).unwrap_or(target);
    let target_top = match (world.objects.get(target_object), world.regions.get(target)) {
        (Some(o), _) => bounds(o).hi.z,
        (None, Some(r)) => r.frame.pos[2] + r.size[2],
        (None, None) => b.lo.z,
    };
    target_top.max(b.lo.z) + 0.08 + (grasp.pos.z - b.lo.z)
}

#[cfg(test)]
mod tests {
    use libero_interface::Frame;

    use super::super::geometry::tests::{IDENTITY, object, part};
    use super::*;

    #[test]
    fn the_placing_yaw_is_turned_only_where_turning_makes_the_object_fit() {
        // A region 7 cm by 20 cm.
        let slot = WorldRegion {
            frame: Frame { pos: [0.0; 3], mat: IDENTITY },
            size: [0.035, 0.1, 0.05],
            parent: None,
            joints: vec![],
        };
        // A book 2.4 × 9.8 cm, its narrow side along y: turned a quarter onto x.
        let book = object(vec![part([0.0; 3], [0.049, 0.012, 0.06])]);
        let (narrow, turn) = place_axis_turn(&slot, &book).expect("the book fits only turned");
        assert!(narrow.x.abs() > 0.99 && (turn.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{narrow:?} {turn}");
        // A 4 cm box fits at any yaw (5.7 cm across its diagonal), a 25 cm pan at none.
        assert!(place_axis_turn(&slot, &object(vec![part([0.0; 3], [0.02, 0.02, 0.02])])).is_none());
        assert!(place_axis_turn(&slot, &object(vec![part([0.0; 3], [0.125, 0.125, 0.02])])).is_none());
    }
}
