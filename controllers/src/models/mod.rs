//! Small analytic models for tests, benchmarks and worlds that state a model directly
//! (docs/references.md says which paper each comes from).

mod cart_pendulum;
mod unicycle;

pub use cart_pendulum::{cart_pendulum_linear, cart_pendulum_linear_continuous, CartPendulum};
pub use unicycle::{Unicycle, UnicycleMethod};
