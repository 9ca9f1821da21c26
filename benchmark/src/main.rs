use libero_integral::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let data = assets::DataRoot::locate().unwrap();
    let reg = suite::Registry::builtin();
    let task = reg.task(&args[1]).unwrap();
    let bddl = data.file(&task.bddl).unwrap();
    let p = bddl::parse_file(&bddl).unwrap();
    let emb = embodiment::EmbodimentSpec::builtin("panda").unwrap();
    let scene = scene::assemble(&data, &bddl, &p, &emb, &objects::Registry::builtin()).unwrap();
    std::fs::write(&args[2], &scene.mjcf).unwrap();
    let t = std::time::Instant::now();
    let m = scene.compile(256).unwrap();
    let f = m.ffi();
    eprintln!("compiled in {:?}: nq {} nv {} nbody {} ngeom {} nu {}", t.elapsed(), f.nq, f.nv, f.nbody, f.ngeom, f.nu);
}
