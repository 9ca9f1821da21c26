use std::path::PathBuf;

use libero_core::observe::camera::{self, Renderer};

use crate::common::{StartArgs, mesh_error_m, start_episode};
use crate::error::{CliError, Class, Result};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    start: StartArgs,
    /// Image width and height in pixels.
    #[arg(long, default_value_t = 256)]
    size: usize,
    #[arg(long)]
    out: PathBuf,
    /// Simplify render meshes to this error in millimetres (default 0: LIBERO's exact meshes,
    /// what policies see), to measure the speed–fidelity trade.
    #[arg(long, default_value_t = 0.0)]
    mesh_error: f32,
}

pub fn exec(args: Args) -> Result<()> {
    crate::common::check_size(args.size)?;
    let error_m = mesh_error_m(args.mesh_error)?;
    let (_, mut env, started) = start_episode(&args.start, args.size, 1)?;
    let mut renderer = Renderer::with_mesh_error(&env, args.size, error_m)?;
    renderer.set_agentview_noise(started.agentview_noise);
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::new(Class::Infrastructure, format!("cannot create {}: {e}", args.out.display())))?;
    for name in camera::CAMERAS {
        let image = renderer.render(&mut env, name)?;
        let path = args.out.join(format!("{name}.png"));
        camera::write_png(&image, &path).map_err(|e| CliError::new(Class::Infrastructure, format!("cannot write {}: {e}", path.display())))?;
    }
    Ok(())
}
