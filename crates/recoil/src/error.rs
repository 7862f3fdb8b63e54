//! The crate's error type: one enum wrapping each module's typed errors.

use crate::library::LibraryError;
use crate::motion::ClipError;
use crate::motion::bvh::BvhError;
#[cfg(feature = "gltf")]
use crate::motion::gltf::GltfError;
use crate::motion::retarget::RetargetError;
use crate::physics::impact::ScenarioError;
#[cfg(feature = "pictures")]
use crate::render::RenderError;
use crate::response::align::AlignError;
use crate::response::classify::ClassifyError;
use crate::response::features::FeatureError;
use crate::runtime::RuntimeError;
use crate::training::respond::ResponseError;

/// Any recoil error. Each variant's message is one readable line naming the file, the line
/// (where there is one) and the cause. (A dataset's errors, which carry an I/O error, are
/// [`crate::training::dataset::DatasetError`]: not `Clone`, so not in here.)
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Bvh(#[from] BvhError),
    #[error(transparent)]
    Retarget(#[from] RetargetError),
    #[error(transparent)]
    Clip(#[from] ClipError),
    #[error(transparent)]
    Library(#[from] LibraryError),
    #[cfg(feature = "pictures")]
    #[error(transparent)]
    Render(#[from] RenderError),
    #[cfg(feature = "gltf")]
    #[error(transparent)]
    Gltf(#[from] GltfError),
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Align(#[from] AlignError),
    #[error(transparent)]
    Features(#[from] FeatureError),
    #[error(transparent)]
    Classify(#[from] ClassifyError),
    #[error(transparent)]
    Response(#[from] ResponseError),
}
