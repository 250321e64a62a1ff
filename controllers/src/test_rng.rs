//! A deterministic random source for tests (feature `test-util`, and the crate's own unit
//! tests): xorshift64, no dependency, the same numbers on every machine.

/// xorshift64 from a non-zero seed.
pub struct Rng(pub u64);

impl Rng {
    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 0.5 * (self.uniform() + 1.0) + 1e-300;
        let u2 = 0.5 * (self.uniform() + 1.0);
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}
