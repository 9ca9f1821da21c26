use std::path::PathBuf;

use libero_core::observe::camera::{self, Renderer};

use crate::common::{ImageArgs, StartArgs, start_episode};
use crate::error::{Class, CliError, Result};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    start: StartArgs,
    #[command(flatten)]
    image: ImageArgs,
    #[arg(long)]
    out: PathBuf,
}

pub fn exec(args: Args) -> Result<()> {
    let (size, drawing) = args.image.checked()?;
    let (_, mut env, started) = start_episode(&args.start, size, 1)?;
    let mut renderer = Renderer::with(&env, size, drawing)?;
    renderer.set_agentview_noise(started.agentview_noise);
    std::fs::create_dir_all(&args.out)
        .map_err(|e| CliError::new(Class::Infrastructure, format!("cannot create {}: {e}", args.out.display())))?;
    for name in libero_interface::View::ALL.map(libero_interface::View::name) {
        let image = renderer.render(&mut env, name)?;
        let path = args.out.join(format!("{name}.png"));
        camera::write_png(&image, &path)
            .map_err(|e| CliError::new(Class::Infrastructure, format!("cannot write {}: {e}", path.display())))?;
    }
    Ok(())
}
