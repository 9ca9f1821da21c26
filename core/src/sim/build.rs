//! A task's scene built from its files: parse the BDDL, apply the scene variations, assemble the
//! MJCF on the embodiment, compile, resolve names and check that every goal atom can be
//! evaluated, so a defect fails here, before any episode runs.

use std::path::Path;

use crate::data::{AssetError, DataRoot};
use crate::scene::objects::Registry;
use crate::scene::{EmbodimentSpec, SceneError, Styles, liberoplus};
use crate::sim::compiled::CompiledScene;
use crate::task::SceneVariation;

#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Data(#[from] AssetError),
    #[error(transparent)]
    Bddl(#[from] crate::task::bddl::BddlError),
    #[error(transparent)]
    Variation(#[from] crate::task::variation::VariationError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Goal(#[from] crate::sim::predicates::PredicateError),
}

/// Builds the scene of `bddl` (relative to the data root) on `embodiment`; `offscreen` is the
/// largest image size renderers of this scene may use.
pub fn build(
    data: &DataRoot,
    bddl: &Path,
    embodiment: &str,
    offscreen: usize,
    variations: &[SceneVariation],
) -> Result<CompiledScene, BuildError> {
    let file = data.file(bddl)?;
    let mut problem = crate::task::bddl::parse_file(&file)?;
    let mut objects = Registry::builtin();
    // LIBERO-Plus's light, background and layout scenes (only looked up for what LIBERO lacks).
    let unknown = crate::scene::problem_class(&problem.problem_class).is_none()
        || problem.objects.iter().chain(&problem.fixtures).any(|i| objects.get(&i.category).is_none());
    let plus = if unknown {
        liberoplus::resolve(&liberoplus::Catalog::shared(data), &mut problem, &mut objects)
    } else {
        None
    }
    .unwrap_or_default();
    let mut styles = Styles {
        floor: plus.floor_style.as_deref(),
        wall: plus.wall_style.as_deref(),
        scene_xml: plus.scene_xml.as_deref(),
        floor_texture: plus.floor_texture.as_deref(),
        wall_texture: plus.wall_texture.as_deref(),
    };
    for v in variations {
        v.edit_problem(&mut problem)?;
        let (floor, wall) = v.styles();
        styles.floor = floor.or(styles.floor);
        styles.wall = wall.or(styles.wall);
    }
    // A LIBERO-PRO 2.0 instance's own case: its props and geometry are part of the scene.
    let released = problem.perturbation.as_ref().map(|c| crate::task::pro2::release::scene(c, &problem));
    let variations: Vec<SceneVariation> = variations.iter().cloned().chain(released.into_iter().flatten()).collect();
    let spec = EmbodimentSpec::builtin(embodiment).map_err(SceneError::from)?;
    let scene = crate::scene::assemble(data, &file, &problem, &spec, &objects, styles, &variations)?;
    let compiled = CompiledScene::new(scene, offscreen)?;
    crate::sim::predicates::validate(&compiled, &compiled.scene.problem.goal)?;
    Ok(compiled)
}
