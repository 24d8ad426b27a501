//! One check per firmware application: build its image, run it in QEMU, make the same run on
//! the host, compare every record, print its lines and hold it to its budgets.

pub mod cartpole;
pub mod explore;
pub mod layers;
#[cfg(feature = "lunarlander")]
pub mod lunarlander;
pub mod triage;

/// Without LunarLander (Box2D) in this build, the LunarLander application cannot be fed.
#[cfg(not(feature = "lunarlander"))]
pub mod lunarlander {
    use crate::firmware::Check;
    use embex_io::error::{Error, Result};
    use std::path::Path;

    /// Fails: the host cannot play the episodes the application explains.
    pub fn check(_args: &Check, _work: &Path) -> Result<()> {
        Err(Error::usage(
            "the LunarLander application needs LunarLander-v3's physics: build embex with its default features (lunarlander)",
        ))
    }
}
