//! The scripted expert: plans from privileged simulator state ([`World`]) with motion primitives
//! and acts only through the 7-D OSC_POSE actions any policy sends (no teleporting, no writes to
//! the simulator).
//!
//! The BDDL goal is a conjunction; each atom that does not hold yet becomes a skill, in file
//! order except that closing comes last. `On`/`In` is a pick-and-place ([`place`]): a grasp
//! synthesized from the object's collision boxes (or its rim, for a one-mesh bowl), a carry above
//! the target, a put-down on the freest spot or, for a container, the spot with most room to its
//! walls; a cavity under a roof (the microwave, a shelf) is entered sideways through its open
//! face; a grasp the hand cannot reach pointing straight down (near the robot's base) is reached with
//! the fingers leaning towards it. Regions are read as the upright boxes LIBERO's `In` tests
//! ([`geometry::upright`]).
//! `Open`/`Close`/`TurnOn`/`TurnOff` work a joint ([`articulate`]): pull a drawer by its handle,
//! push a drawer or door shut, swing a door open by its handle, grasp and twist a knob. A closed drawer that something must go
//! into is opened first. Every skill is a closed loop on the current state, re-checked each
//! step, and started over when its atom does not hold at the end.

use libero_interface::{
    ActionChunk, GoalAtom, Needs, Observation, Policy, PolicyError, SampleRequest, Simulator, TaskInfo, TrackSeries,
    World, WorldObject,
};

use crate::SplitMix;

mod articulate;
mod clearance;
mod geometry;
mod hand;
mod place;

use articulate::{Motion, articulate_step};
use geometry::{Grasp, V3};
use hand::{Hand, hand, hold};
use place::place_step;

/// Steps the gripper command is held to close or open (LIBERO's gripper travels its range in 8).
const GRIP_STEPS: u32 = 12;

/// Steps a single motion may take before the skill gives up on it.
const MOTION_TIMEOUT: u32 = 80;

/// Steps without motion after which a motion blocked by contact counts as done.
const STALL_STEPS: u32 = 6;

/// One goal atom being worked on.
#[derive(Debug, Clone, PartialEq)]
enum Skill {
    /// Pick `object` and put it on or in `target` (an object or a region).
    Place { object: String, target: String, inside: bool },
    /// Drive `joint` of `object` towards the top of its range (`up`: LIBERO's Close and TurnOn)
    /// or the bottom (Open, TurnOff), until the atom holds or, for a drawer opened so something
    /// can go in (`prerequisite`), until it is mostly open.
    Articulate { object: String, joint: String, up: bool, prerequisite: bool },
}

fn skill_of(world: &World, atom: &GoalAtom) -> Option<Skill> {
    let arg = |i: usize| atom.args.get(i).cloned();
    let up = match atom.predicate.as_str() {
        "on" | "in" => return Some(Skill::Place { object: arg(0)?, target: arg(1)?, inside: atom.predicate == "in" }),
        "close" | "turnon" => true,
        "open" | "turnoff" => false,
        _ => return None,
    };
    // The argument is an articulated object, or a region whose body a joint moves (a drawer).
    let name = arg(0)?;
    let (object, joint) = match world.regions.get(&name) {
        Some(r) => (r.parent.clone()?, r.joints.first()?.clone()),
        None => (name.clone(), world.objects.get(&name)?.joints.first()?.name.clone()),
    };
    Some(Skill::Articulate { object, joint, up, prerequisite: false })
}

/// A closed drawer that must open before something can go into its region.
fn prerequisite(world: &World, skill: &Skill) -> Option<Skill> {
    let Skill::Place { target, inside: true, .. } = skill else { return None };
    let region = world.regions.get(target)?;
    let object = region.parent.clone()?;
    let joint = world.objects.get(&object)?.joints.iter().find(|j| region.joints.contains(&j.name))?;
    let open_fraction = (joint.range[1] - joint.qpos) / (joint.range[1] - joint.range[0]);
    (open_fraction < 0.7).then(|| Skill::Articulate {
        object,
        joint: joint.name.clone(),
        up: false,
        prerequisite: true,
    })
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Approach,
    Descend,
    Close,
    Lift,
    Carry,
    Lower,
    /// Horizontally into a cavity (the microwave), after lowering in front of its opening.
    Insert,
    Release,
    Retreat,
    Done,
}

/// The held object as it hangs in the fingers, captured when the grasp closed and again when
/// the lift ends (a plate pinched at its rim swings down as it leaves the table).
#[derive(Debug, Clone, Copy)]
struct Held {
    /// Object origin minus grip site, in the world frame (the gripper keeps its orientation).
    origin: V3,
    /// Lowest point of the object below its origin.
    bottom: f64,
    /// Grip site above the object's lowest point, when the grasp closed.
    hang: f64,
    /// The carry height planned for the object as it was grasped.
    carry_z: f64,
}

#[derive(Debug, Clone)]
struct Progress {
    atom: usize,
    skill: Skill,
    phase: Phase,
    steps: u32,
    grasp: Option<Grasp>,
    /// Grip-site height for moving between pick and place, set with the grasp.
    carry_z: f64,
    /// The height the hand backs off to (Retreat) or crosses at (Approach).
    retreat_z: f64,
    held: Option<Held>,
    /// Consecutive steps the hand has not moved: a motion blocked by contact counts as done.
    still: u32,
    last: V3,
    /// The grip site's horizontal motion over the last step.
    shift: V3,
    /// How far the fingers lean off straight down while grasping (horizontal, the tangent of
    /// the lean): towards an object the hand cannot reach from above ([`place`]).
    tilt: V3,
    /// Where the held object's origin goes.
    place: Option<V3>,
    /// For a target under a roof, the direction out of its opening.
    entry: Option<V3>,
    /// How a joint is being worked, chosen with the grasp.
    motion: Option<Motion>,
}

pub struct Scripted {
    temperature: f64,
    base_seed: u64,
    rng: SplitMix,
    progress: Option<Progress>,
    /// The hand's pose at the first step, where it returns after working a joint: pulling a
    /// drawer can leave the arm stretched far from its home posture.
    home: Option<(V3, V3)>,
    /// The skill state after the executed part of each candidate of the last [`Policy::sample`].
    plans: Vec<Plan>,
    /// Actions of a chunk the episode executes (`TaskInfo::replan`).
    replan: usize,
}

/// What the expert remembers between steps.
type Plan = (Option<Progress>, Option<(V3, V3)>);

impl Scripted {
    /// `temperature` is the standard deviation of Gaussian noise added to every action
    /// dimension (in action units) before clipping: 0 is the deterministic expert.
    pub fn new(temperature: f64, base_seed: u64) -> Self {
        Scripted {
            temperature,
            base_seed,
            rng: SplitMix::new(base_seed),
            progress: None,
            home: None,
            plans: vec![],
            replan: 1,
        }
    }
}

fn object<'a>(world: &'a World, name: &str) -> Result<&'a WorldObject, PolicyError> {
    world
        .objects
        .get(name)
        .ok_or_else(|| PolicyError::Failed(format!("scripted: the goal names '{name}', which is not in the scene")))
}

impl Scripted {
    /// The first atom that does not hold, in file order except that closing comes last ("put
    /// the bowl in the drawer and close it" lists Close first).
    fn next_skill(world: &World) -> Option<(usize, Skill)> {
        let pending = || world.goal.iter().enumerate().filter(|(_, a)| !a.holds);
        let (atom, skill) = pending()
            .filter(|(_, a)| a.predicate != "close")
            .chain(pending().filter(|(_, a)| a.predicate == "close"))
            .find_map(|(i, a)| skill_of(world, a).map(|s| (i, s)))?;
        Some((atom, prerequisite(world, &skill).unwrap_or(skill)))
    }

    fn act_in(&mut self, world: &World) -> Result<[f64; 7], PolicyError> {
        let world = &*geometry::upright(world);
        let h = hand(world)?;
        let home = *self.home.get_or_insert((h.pos, h.closing));
        let need_new = match &self.progress {
            None => true,
            Some(p) => p.phase == Phase::Done,
        };
        if need_new {
            self.progress = Self::next_skill(world).map(|(atom, skill)| Progress {
                atom,
                skill,
                phase: Phase::Approach,
                steps: 0,
                grasp: None,
                carry_z: 0.0,
                retreat_z: 0.0,
                held: None,
                still: 0,
                last: V3::zeros(),
                shift: V3::zeros(),
                tilt: V3::zeros(),
                place: None,
                entry: None,
                motion: None,
            });
        }
        let Some(p) = self.progress.as_mut() else {
            return Ok(hold(&h));
        };
        p.steps += 1;
        p.still = if (h.pos - p.last).norm() < 0.001 { p.still + 1 } else { 0 };
        p.shift = V3::new(h.pos.x - p.last.x, h.pos.y - p.last.y, 0.0);
        p.last = h.pos;
        let skill = p.skill.clone();
        match skill {
            Skill::Place { object: name, target, inside } => place_step(p, world, &h, &name, &target, inside),
            Skill::Articulate { object: name, joint, up, prerequisite } => {
                articulate_step(p, world, &h, home, &name, &joint, up, prerequisite)
            }
        }
    }
}

fn advance(p: &mut Progress, phase: Phase) {
    // Each skill's phases on stderr, for working out why a task fails.
    if std::env::var_os("LIBERO_INTEGRAL_EXPERT_TRACE").is_some() {
        eprintln!("{:?} {:?} -> {:?} after {} steps", p.skill, p.phase, phase, p.steps);
    }
    p.phase = phase;
    p.steps = 0;
    p.still = 0;
}

/// The way to a point above a grasp: across at the height the hand started the approach at (or
/// the point's, if higher), down only once above it; a diagonal descent drags whatever lies in
/// between.
fn transit(p: &mut Progress, h: &Hand, above: V3) -> V3 {
    if p.steps == 1 {
        p.retreat_z = h.pos.z;
    }
    if (above.xy() - h.pos.xy()).norm() > 0.03 { V3::new(above.x, above.y, above.z.max(p.retreat_z)) } else { above }
}

/// Back off and start the skill over (a missed grasp, a dropped object).
fn retry(p: &mut Progress) {
    p.held = None;
    p.place = None;
    advance(p, Phase::Retreat);
}

impl Policy for Scripted {
    fn needs(&self) -> Needs {
        Needs { privileged: true, ..Needs::default() }
    }

    fn reset(&mut self, task: &TaskInfo, seed: u64) -> Result<(), PolicyError> {
        self.rng = SplitMix::new(self.base_seed ^ seed.wrapping_mul(0xA24B_AED4_963E_E407));
        self.replan = task.replan.max(1);
        self.progress = None;
        self.home = None;
        self.plans.clear();
        Ok(())
    }

    fn act(&mut self, obs: &Observation) -> Result<ActionChunk, PolicyError> {
        let a = self.noisy_action(world_of(obs)?, 1.0)?;
        Ok(ActionChunk { actions: vec![a], ..Default::default() })
    }

    /// The proposer of a selection loop: each candidate is the expert's own closed-loop plan
    /// over `horizon` steps, with fresh noise, worked out in the episode's simulator (its
    /// internal model, so its planned tracks are exactly where its actions take the gripper).
    fn sample(
        &mut self,
        obs: &Observation,
        request: &SampleRequest,
        sim: Option<&mut dyn Simulator>,
    ) -> Result<Vec<ActionChunk>, PolicyError> {
        let sim = sim.ok_or_else(|| {
            PolicyError::Failed("the scripted proposer plans in the simulator; use it inside a selection policy".into())
        })?;
        let start: Plan = (self.progress.clone(), self.home);
        let needs = Needs { tracks: true, privileged: true, ..Needs::default() };
        self.plans.clear();
        let mut candidates = Vec::with_capacity(request.k);
        for _ in 0..request.k {
            sim.rewind()?;
            (self.progress, self.home) = start.clone();
            let mut world = world_of(obs)?.clone();
            let mut chunk = ActionChunk::default();
            let mut tracks = TrackSeries::new();
            let mut executed = None;
            for h in 0..request.horizon.max(1) {
                // The episode executes the first `replan` actions: the expert goes on from there.
                if h == self.replan {
                    executed = Some((self.progress.clone(), self.home));
                }
                let a = self.noisy_action(&world, request.noise_scale)?;
                let seen = sim.step(&a, &needs)?;
                chunk.actions.push(a);
                if let Some(t) = &seen.tracks {
                    t.append_to(&mut tracks);
                }
                world =
                    seen.world.ok_or_else(|| PolicyError::Failed("the simulator returned no world state".into()))?;
            }
            chunk.tracks = Some(tracks);
            candidates.push(chunk);
            self.plans.push(executed.unwrap_or_else(|| (self.progress.take(), self.home)));
        }
        (self.progress, self.home) = start;
        sim.rewind()?;
        Ok(candidates)
    }

    fn executed(&mut self, candidate: usize) {
        if let Some(plan) = self.plans.get(candidate) {
            (self.progress, self.home) = plan.clone();
        }
    }
}

fn world_of(obs: &Observation) -> Result<&World, PolicyError> {
    obs.world
        .as_ref()
        .ok_or_else(|| PolicyError::Failed("the scripted expert needs privileged state (Needs::privileged)".into()))
}

impl Scripted {
    /// The expert's action with its temperature's noise (times `scale`), clipped to [-1, 1].
    fn noisy_action(&mut self, world: &World, scale: f64) -> Result<[f64; 7], PolicyError> {
        let mut a = self.act_in(world)?;
        if self.temperature > 0.0 {
            for x in a.iter_mut().take(6) {
                *x += scale * self.temperature * self.rng.gaussian();
            }
        }
        for x in a.iter_mut() {
            *x = x.clamp(-1.0, 1.0);
        }
        Ok(a)
    }
}
