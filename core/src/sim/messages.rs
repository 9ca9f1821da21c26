//! MuJoCo's warnings and errors on stderr. By default MuJoCo prints both to stdout (which
//! corrupts `tasks --json` and traces written there) and, on an error, waits for Enter before it
//! exits; the command line routes them here instead.

use std::ffi::{CStr, c_char};

unsafe extern "C" fn warning(msg: *const c_char) {
    // SAFETY: MuJoCo passes a NUL-terminated message.
    let text = unsafe { CStr::from_ptr(msg) }.to_string_lossy();
    eprintln!("warning: MuJoCo: {}", text.trim_end());
}

unsafe extern "C" fn error(msg: *const c_char) {
    // SAFETY: as above.
    let text = unsafe { CStr::from_ptr(msg) }.to_string_lossy();
    eprintln!("error: MuJoCo: {}", text.trim_end());
    // MuJoCo's error handler must not return; 4 is the command line's infrastructure exit code.
    std::process::exit(4);
}

/// Installs the handlers; call once, before any MuJoCo call, from a program's `main`.
pub fn route_mujoco_messages_to_stderr() {
    // SAFETY: MuJoCo reads these two globals when it reports; they are set before any thread
    // makes a MuJoCo call.
    unsafe {
        mujoco_rs::mujoco_c::mju_user_warning = Some(warning);
        mujoco_rs::mujoco_c::mju_user_error = Some(error);
    }
}
