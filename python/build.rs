// The module finds libmujoco where the `mujoco` wheel puts it: site-packages/mujoco/, beside
// site-packages/libero_integral/.
fn main() {
    println!("cargo:rustc-link-arg-cdylib=-Wl,-rpath,$ORIGIN/../mujoco");
}
