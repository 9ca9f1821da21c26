use libero_core::calibrate::solve_arm_ik;
use libero_core::run::Start;
use libero_core::sim::Env;

use crate::common::{find_task, load};
use crate::error::Result;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    embodiment: String,
    /// The scene to solve in (the pose relative to the robot base is the same in all).
    #[arg(long, default_value = "libero_goal/put_the_bowl_on_the_plate")]
    task: String,
}

/// The embodiment's environment at its home pose, and its grip-site pose there.
fn home_pose(task: &str, embodiment: &str) -> Result<(Env, [f64; 3], [f64; 9])> {
    let loaded = load(find_task(task, None, Some(embodiment))?, 64)?;
    let mut env = Env::new(loaded.scene.clone());
    libero_core::run::start(&mut env, &loaded.states, &loaded.task, &Start::default())?;
    let home = env.scene().embodiment.arm.home_qpos.clone();
    env.set_arm_joints(&home);
    let (p, m) = env.grip_pose();
    Ok((env, p, m))
}

pub fn exec(args: Args) -> Result<()> {
    let (_, pos, mat) = home_pose(&args.task, "panda")?;
    let (mut env, _, _) = home_pose(&args.task, &args.embodiment)?;
    let start = env.scene().embodiment.arm.home_qpos.clone();
    let s = solve_arm_ik(&mut env, pos, mat, &start);
    println!("home_qpos = [{}]", s.joints.iter().map(|v| format!("{v:.6}")).collect::<Vec<_>>().join(", "));
    eprintln!(
        "grip site {:.2e} m and {:.2e} rad from the Panda's home pose {pos:.4?}",
        s.position_error, s.orientation_error
    );
    Ok(())
}
