//! The crate's error type: one enum wrapping each module's typed errors.

use crate::library::LibraryError;
use crate::motion::ClipError;
use crate::motion::bvh::BvhError;
use crate::motion::retarget::RetargetError;
#[cfg(feature = "pictures")]
use crate::render::RenderError;
use crate::runtime::RuntimeError;

/// Any recoil error. Each variant's message is one readable line naming the file, the line
/// (where there is one) and the cause.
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
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}
