use libero_core::observe::gl::{self, GPUS_VAR, MUJOCO_VAR};

use crate::error::{Class, CliError, Result};

#[derive(clap::Args)]
pub struct Args {
    /// Also show which device each of this many workers renders on.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
}

/// One line per EGL device, in the order `LIBERO_INTEGRAL_GPUS` and `MUJOCO_EGL_DEVICE_ID`
/// index, then each worker's device as those variables choose it.
pub fn exec(args: Args) -> Result<()> {
    let devices = gl::devices().map_err(|e| {
        CliError::new(Class::Infrastructure, format!("EGL: {e}; install libegl1 libegl-mesa0 libgl1-mesa-dri"))
    })?;
    for d in &devices {
        println!("{}\t{}{}", d.index, d.name, if d.software { "\t(software)" } else { "" });
    }
    let (gpus, mujoco) = (std::env::var(GPUS_VAR).ok(), std::env::var(MUJOCO_VAR).ok());
    for w in 0..args.jobs {
        let chosen = gl::device_for(w, gpus.as_deref(), mujoco.as_deref()).map_err(CliError::usage)?;
        match chosen {
            Some(i) if i >= devices.len() => {
                return Err(CliError::usage(format!(
                    "worker {w}: EGL device {i} asked for, but there are {}",
                    devices.len()
                )));
            }
            Some(i) => println!("worker {w}: device {i}"),
            None => println!("worker {w}: the first device that makes a context ({GPUS_VAR} and {MUJOCO_VAR} unset)"),
        }
    }
    Ok(())
}
