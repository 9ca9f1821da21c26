//! The catalog the command line reads `--policy` from: the built-in policies, world models and
//! critics of each crate, and `select:` composing them. A policy crate of one's own is added
//! here, one line.

use std::sync::OnceLock;

use libero_interface::Catalog;

pub fn catalog() -> &'static Catalog {
    static CATALOG: OnceLock<Catalog> = OnceLock::new();
    CATALOG.get_or_init(|| {
        let mut policies = libero_policies::entries();
        policies.push(libero_world_models::select());
        Catalog::new(policies, libero_world_models::world_models(), libero_world_models::critics())
    })
}
