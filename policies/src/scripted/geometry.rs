//! Geometry the expert plans with: bounds and boxes of collision geometry, grasps synthesized
//! from them, and the shape of containers (walls, cavities).

use libero_interface::{Part, World, WorldObject, WorldRegion};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::{Cuboid, Segment};

pub(super) type V3 = Vector3<f64>;

pub(super) fn v(a: [f64; 3]) -> V3 {
    V3::from(a)
}

/// Largest opening a parallel gripper of LIBERO's robots grasps reliably.
pub(super) const MAX_GRASP_WIDTH: f64 = 0.075;

/// A box aligned with the world axes.
#[derive(Debug, Clone, Copy)]
pub(super) struct Aabb {
    pub(super) lo: V3,
    pub(super) hi: V3,
}

impl Aabb {
    /// The smallest box around `points`.
    pub(super) fn of<'a>(points: impl IntoIterator<Item = &'a V3>) -> Self {
        points.into_iter().fold(Aabb { lo: V3::repeat(f64::INFINITY), hi: V3::repeat(f64::NEG_INFINITY) }, |a, q| {
            Aabb { lo: a.lo.inf(q), hi: a.hi.sup(q) }
        })
    }

    pub(super) fn center(&self) -> V3 {
        (self.lo + self.hi) / 2.0
    }
}

/// The world-aligned bounds of an object's collision geometry.
pub(super) fn bounds(obj: &WorldObject) -> Aabb {
    let mut lo = V3::repeat(f64::INFINITY);
    let mut hi = V3::repeat(f64::NEG_INFINITY);
    for p in &obj.parts {
        let c = v(p.frame.to_world(p.center));
        let e = V3::from_fn(|r, _| (0..3).map(|k| p.frame.mat[3 * r + k].abs() * p.half[k]).sum());
        lo = lo.inf(&(c - e));
        hi = hi.sup(&(c + e));
    }
    Aabb { lo, hi }
}

/// A collision box's corners in world coordinates.
pub(super) fn corners(p: &Part) -> [V3; 8] {
    std::array::from_fn(|i| {
        let s = [[-1.0, 1.0][i & 1], [-1.0, 1.0][(i >> 1) & 1], [-1.0, 1.0][i >> 2]];
        v(p.frame.to_world(std::array::from_fn(|k| p.center[k] + s[k] * p.half[k])))
    })
}

pub(super) fn interval(points: &[V3], axis: &V3) -> (f64, f64) {
    points.iter().map(|p| p.dot(axis)).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)))
}

pub(super) fn overlaps(a: (f64, f64), lo: f64, hi: f64) -> bool {
    a.0 < hi && a.1 > lo
}

/// Horizontal directions tried for the closing axis, 15° apart (a parallel gripper is symmetric).
pub(super) fn yaw_axes() -> impl Iterator<Item = V3> {
    (0..12).map(|k| {
        let a = k as f64 * std::f64::consts::PI / 12.0;
        V3::new(a.cos(), a.sin(), 0.0)
    })
}

/// The horizontal direction along which the object is narrowest.
pub(super) fn narrow_axis(obj: &WorldObject) -> V3 {
    let points: Vec<V3> = obj.parts.iter().flat_map(corners).collect();
    let width = |u: &V3| {
        let (lo, hi) = interval(&points, u);
        hi - lo
    };
    yaw_axes().min_by(|a, b| width(a).total_cmp(&width(b))).expect("twelve axes")
}

/// Where and how to close the gripper on an object: the grip-site position and the horizontal
/// direction the fingers close along.
#[derive(Debug, Clone, Copy)]
pub(super) struct Grasp {
    pub(super) pos: V3,
    pub(super) axis: V3,
}

/// Objects that are one hollow mesh (bowls, mugs, plates): no narrow dimension, so they are
/// grasped at the rim.
pub(super) fn is_rimmed(obj: &WorldObject) -> bool {
    obj.parts.len() == 1 && (is_cup(obj) || ["bowl", "ramekin", "plate"].iter().any(|k| obj.category.contains(k)))
}

/// Mugs and cups: light, hollow, with a narrow rim that tips them when pressed.
fn is_cup(obj: &WorldObject) -> bool {
    ["mug", "cup"].iter().any(|k| obj.category.contains(k))
}

/// Half the width of a finger across its closing axis.
pub(super) const FINGER_HALF_WIDTH: f64 = 0.012;

/// How far above the grip site the open fingers reach before the palm.
pub(super) const FINGER_LENGTH: f64 = 0.05;

/// Half the opening of the open gripper, with a margin.
pub(super) const OPEN_HALF: f64 = 0.038;

/// A top-down grasp from the collision boxes: the fingers' band must hold between 1 and 7.5 cm
/// of material along the closing axis, and everything the open fingers sweep past on the way
/// down must fit between them, and a mug's no deeper than the fingers are long. Among the
/// grasps that pass, the one nearest the object's centre (in plan and height) wins: a can at
/// mid-height, a moka pot by its handle, a bottle by its body. With `reach_out` the one
/// farthest out wins (a mug by its handle, so the hand can stay outside the microwave the mug
/// goes into). Of the 50 best, the first that is `clear` (the hand meets nothing on its way
/// down); if none is, the best.
pub(super) fn synthesize_grasp(obj: &WorldObject, reach_out: bool, clear: &dyn Fn(&Grasp) -> bool) -> Option<Grasp> {
    let b = bounds(obj);
    let centre = b.center();
    let cup = is_cup(obj);
    let boxes: Vec<[V3; 8]> = obj.parts.iter().map(corners).collect();
    let z_ranges: Vec<(f64, f64)> = boxes.iter().map(|c| interval(c, &V3::z())).collect();
    let top = b.hi.z - 0.008;
    let bottom = (b.lo.z + 0.012).min(centre.z);
    // 1 cm apart, at most 50 (an object taller than half a metre is not held by its top).
    let heights: Vec<f64> = if bottom >= top {
        vec![centre.z]
    } else {
        (0..50).map(|i| top - 0.01 * i as f64).take_while(|z| *z >= bottom).collect()
    };
    let mut anchors = vec![centre];
    anchors.extend(boxes.iter().map(|c| c.iter().sum::<V3>() / 8.0));
    let mut found: Vec<(f64, Grasp)> = Vec::new();
    for u in yaw_axes() {
        let w = V3::new(-u.y, u.x, 0.0);
        let spans: Vec<((f64, f64), (f64, f64))> = boxes.iter().map(|c| (interval(c, &u), interval(c, &w))).collect();
        for anchor in &anchors {
            let aw = anchor.dot(&w);
            let in_plane: Vec<usize> = (0..boxes.len())
                .filter(|&i| overlaps(spans[i].1, aw - FINGER_HALF_WIDTH, aw + FINGER_HALF_WIDTH))
                .collect();
            for &z in &heights {
                let along = |lo: f64, hi: f64| {
                    in_plane
                        .iter()
                        .filter(|&&i| overlaps(z_ranges[i], lo, hi))
                        .map(|&i| spans[i].0)
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, s| (a.0.min(s.0), a.1.max(s.1)))
                };
                let held = along(z - 0.01, z + 0.01);
                let width = held.1 - held.0;
                if !(0.01..=MAX_GRASP_WIDTH).contains(&width) {
                    continue;
                }
                let mid = (held.0 + held.1) / 2.0;
                let swept = along(z - 0.01, z + FINGER_LENGTH);
                if swept.0 < mid - OPEN_HALF || swept.1 > mid + OPEN_HALF {
                    continue;
                }
                // A mug is held no deeper than the fingers are long: the palm came down on its
                // rim and tipped it over. Books and bottles bear the palm (held as high, books
                // no longer went onto the shelf).
                let above = along(z + FINGER_LENGTH, f64::INFINITY);
                if cup && above.0 < mid + OPEN_HALF && above.1 > mid - OPEN_HALF {
                    continue;
                }
                let pos = u * mid + w * aw + V3::z() * z;
                let off = (pos.xy() - centre.xy()).norm();
                let cost = if reach_out { (z - centre.z).abs() - off * 2.0 } else { off * 2.0 + (z - centre.z).abs() };
                found.push((cost, Grasp { pos, axis: u }));
            }
        }
    }
    found.sort_by(|a, b| a.0.total_cmp(&b.0));
    found.iter().take(50).find(|(_, g)| clear(g)).or(found.first()).map(|(_, g)| *g)
}

pub(super) fn plan_grasp(obj: &WorldObject, reach_out: bool, clear: &dyn Fn(&Grasp) -> bool) -> Grasp {
    let b = bounds(obj);
    if let Some(g) = synthesize_grasp(obj, reach_out, clear).filter(|_| !is_rimmed(obj)) {
        return g;
    }
    // The rim: first on the side facing the robot (-x), along the narrower axis so a mug's
    // handle (which widens the other axis) stays out of the way, then round the object 15° at a
    // time, nearest that side first, until the hand's way down is clear (a cabinet beside the
    // plate); the fingers close radially.
    let narrow = narrow_axis(obj);
    let facing = if narrow.x > 0.0 { -narrow } else { narrow };
    let points: Vec<V3> = obj.parts.iter().flat_map(corners).collect();
    let centre = V3::new(b.center().x, b.center().y, 0.0);
    // A flat object (a plate) is pinched at its raised edge, the outer finger down at the
    // table; a deep one 1.5 cm below its rim.
    let (inset, z) = if b.hi.z - b.lo.z < 0.03 { (0.008, b.lo.z + 0.004) } else { (0.012, b.hi.z - 0.015) };
    let rim = |k: usize| {
        let turn = (k.div_ceil(2) as f64) * std::f64::consts::PI / 12.0 * if k % 2 == 1 { 1.0 } else { -1.0 };
        let dir = Rotation3::from_axis_angle(&V3::z_axis(), turn) * facing;
        let edge = centre + dir * (interval(&points, &dir).1 - centre.dot(&dir) - inset);
        Grasp { pos: V3::new(edge.x, edge.y, z), axis: dir }
    };
    (0..24).map(rim).find(|g| clear(g)).unwrap_or_else(|| rim(0))
}

/// A collision box as parry's shape and its pose in the world.
pub(super) fn cuboid(part: &Part) -> (Cuboid, Isometry3<f64>) {
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(&part.frame.mat));
    let pose = Isometry3::from_parts(
        Translation3::from(v(part.frame.to_world(part.center))),
        UnitQuaternion::from_rotation_matrix(&rotation),
    );
    (Cuboid::new(v(part.half)), pose)
}

/// How far the segment from `a` to `b` (the span between two fingertips) is from an object's
/// collision geometry (0 where they meet).
pub(super) fn distance(obj: &WorldObject, a: &V3, b: &V3) -> f64 {
    let span = Segment::new(Point3::from(*a), Point3::from(*b));
    obj.parts
        .iter()
        .map(|part| {
            let (shape, pose) = cuboid(part);
            parry3d_f64::query::distance(&Isometry3::identity(), &span, &pose, &shape).unwrap_or(f64::INFINITY)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Whether a world point lies inside a collision box.
pub(super) fn contains(part: &Part, p: &V3) -> bool {
    let q = part.frame.to_local((*p).into());
    (0..3).all(|k| (q[k] - part.center[k]).abs() <= part.half[k])
}

/// Sample points of an object's collision boxes (5 × 5 × 5 per box), world frame.
pub(super) fn box_points(obj: &WorldObject) -> impl Iterator<Item = V3> + '_ {
    obj.parts.iter().flat_map(|part| {
        (0..125).map(move |i| {
            let t = |k: usize| -1.0 + 0.5 * ((i / 5usize.pow(k as u32)) % 5) as f64;
            v(part.frame.to_world(std::array::from_fn(|k| part.center[k] + t(k) * part.half[k])))
        })
    })
}

/// The world with every region as an upright box: the site's axis nearest the vertical made its
/// third axis (pointing up), its size permuted with it. A wooden tray's site is turned a quarter
/// about y, its "height" lying along the world's x; LIBERO's `In` (`SiteObject.in_box`) tests the
/// world-aligned box |R·size|, which the upright box is. The expert reads a region's third axis
/// as its height.
pub(super) fn upright(world: &World) -> std::borrow::Cow<'_, World> {
    let vertical = |r: &WorldRegion| {
        (0..3).max_by(|&a, &b| r.frame.axis(a)[2].abs().total_cmp(&r.frame.axis(b)[2].abs())).expect("three axes")
    };
    if world.regions.values().all(|r| vertical(r) == 2 && r.frame.axis(2)[2] > 0.0) {
        return std::borrow::Cow::Borrowed(world);
    }
    let mut world = world.clone();
    for r in world.regions.values_mut() {
        let k = vertical(r);
        let up = v(r.frame.axis(k)) * r.frame.axis(k)[2].signum();
        let (i, j) = ((k + 1) % 3, (k + 2) % 3);
        // (axis i, axis j, up) right-handed: flip axis j where it is not.
        let (a, mut b) = (v(r.frame.axis(i)), v(r.frame.axis(j)));
        if a.cross(&b).dot(&up) < 0.0 {
            b = -b;
        }
        let m = Matrix3::from_columns(&[a, b, up]);
        r.frame.mat = std::array::from_fn(|e| m[(e / 3, e % 3)]);
        r.size = [r.size[i], r.size[j], r.size[k]];
    }
    std::borrow::Cow::Owned(world)
}

/// For a region under a roof of its parent (the microwave's cavity), the horizontal direction
/// out through its open side: the region face with no wall behind it.
pub(super) fn enclosure(world: &World, target: &str) -> Option<V3> {
    let region = world.regions.get(target)?;
    let parent = world.objects.get(region.parent.as_ref()?)?;
    let f = &region.frame;
    let local: Vec<V3> = box_points(parent).map(|p| v(f.to_local(p.into()))).collect();
    let size = v(region.size);
    // A roof covers most of a 4 × 4 grid over the region: some geometry of the parent meets the
    // vertical from 1 cm under the region's top to 4 cm over it (a shelf's board is 5 mm thick).
    let at = |a: f64, b: f64, dz: f64| v(f.to_world([a * size.x, b * size.y, size.z + dz]));
    let cells = (0..16)
        .filter(|i| {
            let (a, b) = (-0.75 + 0.5 * (i % 4) as f64, -0.75 + 0.5 * (i / 4) as f64);
            distance(parent, &at(a, b, -0.01), &at(a, b, 0.04)) < 1e-9
        })
        .count();
    if cells < 12 {
        return None;
    }
    let sides = [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)];
    let walls = |(k, sign): (usize, f64)| {
        let other = 1 - k;
        local
            .iter()
            .filter(|q| {
                (q[k] * sign - size[k]).abs() < 0.03 && q[other].abs() < size[other] * 0.6 && q.z.abs() < size.z * 0.6
            })
            .count()
    };
    let (k, sign) = sides.into_iter().min_by_key(|s| walls(*s))?;
    let d = v(f.axis(k)) * sign;
    V3::new(d.x, d.y, 0.0).try_normalize(1e-6)
}

/// A cavity's real floor and roof: the top of the parent's geometry under the middle of the
/// region and the bottom of what is over it.
pub(super) fn cavity(world: &World, region: &WorldRegion) -> Option<(f64, f64)> {
    let parent = world.objects.get(region.parent.as_ref()?)?;
    let f = &region.frame;
    let middle: Vec<(f64, f64)> = box_points(parent)
        .filter_map(|p| {
            let q = v(f.to_local(p.into()));
            (q.x.abs() < region.size[0] * 0.5 && q.y.abs() < region.size[1] * 0.5).then_some((q.z, p.z))
        })
        .collect();
    let floor = middle.iter().filter(|(q, _)| *q < 0.0).map(|(_, z)| *z).reduce(f64::max)?;
    let roof = middle.iter().filter(|(q, _)| *q > 0.0).map(|(_, z)| *z).reduce(f64::min)?;
    Some((floor, roof))
}

/// Also the small objects other modules' tests build.
#[cfg(test)]
pub(super) mod tests {
    use libero_interface::Frame;

    use super::*;

    pub(in crate::scripted) const IDENTITY: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

    /// A box at `pos`, axis-aligned.
    pub(in crate::scripted) fn part(pos: [f64; 3], half: [f64; 3]) -> Part {
        Part { body: "b".into(), frame: Frame { pos, mat: IDENTITY }, center: [0.0; 3], half }
    }

    /// A movable object of these boxes, its origin at the world's.
    pub(in crate::scripted) fn object(parts: Vec<Part>) -> WorldObject {
        WorldObject {
            category: "thing".into(),
            movable: true,
            frame: Frame { pos: [0.0; 3], mat: IDENTITY },
            bottom_offset: [0.0; 3],
            top_offset: [0.0; 3],
            horizontal_radius: 0.0,
            parts,
            joints: vec![],
        }
    }

    #[test]
    fn a_box_is_grasped_across_its_narrow_side_near_mid_height() {
        let g = synthesize_grasp(&object(vec![part([0.1, 0.2, 0.06], [0.02, 0.05, 0.06])]), false, &|_| true).unwrap();
        assert!((g.pos - V3::new(0.1, 0.2, 0.06)).norm() < 0.011, "{:?}", g.pos);
        assert!(g.axis.x.abs() > 0.99, "closes along x, the 4 cm side: {:?}", g.axis);
    }

    #[test]
    fn nothing_wider_than_the_gripper_is_grasped() {
        assert!(
            synthesize_grasp(&object(vec![part([0.0, 0.0, 0.05], [0.06, 0.06, 0.05])]), false, &|_| true).is_none()
        );
    }

    #[test]
    fn a_wide_pot_is_grasped_by_its_handle() {
        let pot =
            object(vec![part([0.0, 0.0, 0.07], [0.045, 0.045, 0.07]), part([0.075, 0.0, 0.08], [0.01, 0.006, 0.04])]);
        let g = synthesize_grasp(&pot, false, &|_| true).unwrap();
        assert!((g.pos.x - 0.075).abs() < 0.01 && g.pos.y.abs() < 0.01, "{:?}", g.pos);
        assert!(g.axis.y.abs() > 0.99, "pinches the handle across its 1.2 cm: {:?}", g.axis);
    }

    #[test]
    fn a_rim_is_pinched_facing_the_robot_or_else_on_the_nearest_clear_side() {
        let mut plate = object(vec![part([0.0, 0.0, 0.01], [0.1, 0.1, 0.01])]);
        plate.category = "plate".into();
        let g = plan_grasp(&plate, false, &|_| true);
        assert!((g.pos - V3::new(-0.092, 0.0, 0.004)).norm() < 1e-9 && g.axis.x.abs() > 0.99, "{g:?}");
        // With the robot's side blocked, the first rim point clear of x < 0 is a quarter turn round.
        let g = plan_grasp(&plate, false, &|g| g.pos.x > -1e-9);
        assert!(g.pos.x.abs() < 1e-9 && (g.pos.y.abs() - 0.092).abs() < 1e-9, "{g:?}");
        // Nowhere clear: the robot's side after all.
        assert!(plan_grasp(&plate, false, &|_| false).pos.x < -0.09);
    }

    #[test]
    fn distances_are_from_a_span_to_the_nearest_rotated_box() {
        // A quarter turn about z: the 10 cm side along world y.
        let turned = Part {
            body: "b".into(),
            frame: Frame { pos: [1.0, 0.0, 0.0], mat: [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0] },
            center: [0.0; 3],
            half: [0.05, 0.01, 0.01],
        };
        let obj = object(vec![turned, part([0.0, 0.0, 0.0], [0.01, 0.01, 0.01])]);
        let at = |x: f64, y: f64, z: f64| V3::new(x, y, z);
        assert!(distance(&obj, &at(1.0, 0.04, 0.0), &at(1.0, 0.04, 0.0)) == 0.0, "inside the turned box");
        assert!((distance(&obj, &at(1.0, 0.08, 0.0), &at(1.0, 0.08, 0.0)) - 0.03).abs() < 1e-9);
        assert!((distance(&obj, &at(1.03, 0.0, 0.0), &at(1.03, 0.0, 0.0)) - 0.02).abs() < 1e-9);
        assert!((distance(&obj, &at(0.0, 0.0, 0.05), &at(0.0, 0.0, 0.05)) - 0.04).abs() < 1e-9, "the nearer box");
        // Fingertips either side of the box, 4 cm over it: the span's nearest point counts.
        assert!((distance(&obj, &at(-0.03, 0.0, 0.05), &at(0.03, 0.0, 0.05)) - 0.04).abs() < 1e-9);
        assert!(distance(&obj, &at(-0.03, 0.0, 0.0), &at(0.03, 0.0, 0.0)) < 1e-9, "across it");
    }

    #[test]
    fn a_region_on_its_side_is_read_as_the_upright_box_libero_tests() {
        // The wooden tray's site: local x along world -z, local z along world -x.
        let turned = Frame { pos: [0.0, 0.3, 0.48], mat: [0.0, 0.0, -1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 0.0] };
        let flat = Frame { pos: [0.5, 0.0, 0.9], mat: [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0] };
        let region = |frame: Frame, size: [f64; 3]| WorldRegion { frame, size, parent: None, joints: vec![] };
        let world = World {
            regions: [
                ("tray".to_string(), region(turned, [0.04, 0.078, 0.135])),
                ("table".to_string(), region(flat, [0.1, 0.2, 0.01])),
            ]
            .into(),
            ..World::default()
        };
        let up = upright(&world);
        let tray = &up.regions["tray"];
        assert_eq!(tray.frame.axis(2), [0.0, 0.0, 1.0]);
        let m = Matrix3::from_row_slice(&tray.frame.mat);
        assert!((m.determinant() - 1.0).abs() < 1e-12, "a rotation");
        // The same world-aligned box as in_box's |R·size|: 13.5 cm along x, 7.8 along y, 4 high.
        let h = (m * v(tray.size)).abs();
        assert!((h - V3::new(0.135, 0.078, 0.04)).norm() < 1e-12, "{h:?}");
        assert_eq!(up.regions["table"], world.regions["table"], "an upright region is left as it is");
        assert!(matches!(
            upright(&World {
                regions: [("table".to_string(), region(flat, [0.1, 0.2, 0.01]))].into(),
                ..World::default()
            }),
            std::borrow::Cow::Borrowed(_)
        ));
    }

    #[test]
    fn a_thin_board_over_a_region_is_a_roof_with_the_open_side_out() {
        // A shelf 30 × 20 cm: base, back wall at -y, sides, and a 5 mm board 1.5 cm over the
        // region's top, open towards +y.
        let board = part([0.0, 0.0, 0.1575], [0.15, 0.1, 0.0025]);
        let shelf = vec![
            part([0.0, 0.0, -0.005], [0.15, 0.1, 0.005]),
            part([0.0, -0.1, 0.08], [0.15, 0.005, 0.08]),
            part([0.15, 0.0, 0.08], [0.005, 0.1, 0.08]),
            part([-0.15, 0.0, 0.08], [0.005, 0.1, 0.08]),
        ];
        let region = WorldRegion {
            frame: Frame { pos: [0.0, 0.0, 0.07], mat: IDENTITY },
            size: [0.14, 0.09, 0.07],
            parent: Some("shelf".into()),
            joints: vec![],
        };
        let world = |parts: Vec<Part>| World {
            objects: [("shelf".to_string(), object(parts))].into(),
            regions: [("r".to_string(), region.clone())].into(),
            ..World::default()
        };
        let out = enclosure(&world([shelf.clone(), vec![board]].concat()), "r").expect("a roof");
        assert!((out - V3::y()).norm() < 1e-9, "{out:?}");
        assert!(enclosure(&world(shelf), "r").is_none(), "no board, no roof");
    }

    #[test]
    fn a_point_is_in_a_rotated_box_only_inside_it() {
        // Rotated a quarter turn about z: the 10 cm side lies along world y.
        let p = Part {
            body: "b".into(),
            frame: Frame { pos: [1.0, 0.0, 0.0], mat: [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0] },
            center: [0.0; 3],
            half: [0.05, 0.01, 0.01],
        };
        assert!(contains(&p, &V3::new(1.0, 0.04, 0.0)));
        assert!(!contains(&p, &V3::new(1.04, 0.0, 0.0)));
    }
}
