//! Serde defaults shared by settings of several layers (controllers and input-output models).

/// Serde default of a count that is one unless given (a delay, a horizon start, free moves).
pub(crate) fn one() -> usize {
    1
}
