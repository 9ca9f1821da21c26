//! Shared by the integration tests: a real LIBERO task loaded and reset.

use std::sync::Arc;

use libero_integral::assets::DataRoot;
use libero_integral::env::{CompiledScene, Env};
use libero_integral::init_states::InitStates;
use libero_integral::suite::Registry;
use libero_integral::variation::Variation;
use rand::SeedableRng;

/// Task `id` on `embodiment`, started from init state 0 (or a sampled layout for a Layout
/// variation) with seed 0, `variations` applied.
pub fn env_for(id: &str, embodiment: &str, variations: &[Variation]) -> Env {
    let data = DataRoot::locate().unwrap();
    let task = Registry::builtin().task(id).unwrap();
    let scene = Arc::new(CompiledScene::for_task(&data, &task.bddl, embodiment, 64, variations).unwrap());
    let states = InitStates::load(&data.file(&task.init_states).unwrap()).unwrap();
    let mut env = Env::new(scene);
    let rng = &mut rand_chacha::ChaCha8Rng::seed_from_u64(0);
    if variations.contains(&Variation::Layout) {
        env.reset_sampled(rng).unwrap();
    } else {
        env.reset_to_state(&states, 0, rng).unwrap();
    }
    for v in variations {
        v.apply(&mut env).unwrap();
    }
    env
}
