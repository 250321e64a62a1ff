//! Measurement: true signals -> measured signals, with seeded Gaussian noise and a delay of k
//! control samples per channel. The first samples of a delayed channel repeat the first reading.

use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::collections::VecDeque;

/// Per-channel noise and delay.
pub struct Sensors {
    noise: Vec<f64>,
    delay: Vec<usize>,
    history: VecDeque<DVector<f64>>,
    rng: ChaCha8Rng,
}

impl Sensors {
    /// `noise[i]` is the standard deviation of channel i, `delay[i]` its delay in samples.
    pub fn new(noise: Vec<f64>, delay: Vec<usize>, seed: u64) -> Sensors {
        Sensors {
            noise,
            delay,
            history: VecDeque::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The measured signals for this sample, given the true ones.
    pub fn measure(&mut self, truth: &DVector<f64>) -> DVector<f64> {
        let max_delay = self.delay.iter().copied().max().unwrap_or(0);
        if self.history.is_empty() {
            for _ in 0..max_delay {
                self.history.push_back(truth.clone());
            }
        }
        self.history.push_back(truth.clone());
        while self.history.len() > max_delay + 1 {
            self.history.pop_front();
        }
        let newest = self.history.len() - 1;
        let mut y = truth.clone();
        for i in 0..y.len() {
            y[i] = self.history[newest - self.delay[i]][i];
            if self.noise[i] > 0.0 {
                // Normal::new only fails for a negative or non-finite deviation, rejected at load.
                if let Ok(n) = Normal::new(0.0, self.noise[i]) {
                    y[i] += n.sample(&mut self.rng);
                }
            }
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_shifts_by_whole_samples() {
        let mut s = Sensors::new(vec![0.0, 0.0], vec![0, 2], 1);
        let mut out = Vec::new();
        for k in 0..5 {
            out.push(s.measure(&DVector::from_vec(vec![k as f64, k as f64])));
        }
        assert_eq!(
            out.iter().map(|y| y[0]).collect::<Vec<_>>(),
            vec![0.0, 1.0, 2.0, 3.0, 4.0]
        );
        assert_eq!(
            out.iter().map(|y| y[1]).collect::<Vec<_>>(),
            vec![0.0, 0.0, 0.0, 1.0, 2.0]
        );
    }

    #[test]
    fn noise_is_seeded_and_has_its_deviation() {
        let draw = |seed| {
            let mut s = Sensors::new(vec![0.1], vec![0], seed);
            (0..20000)
                .map(|_| s.measure(&DVector::from_element(1, 1.0))[0])
                .collect::<Vec<_>>()
        };
        let a = draw(7);
        assert_eq!(a, draw(7));
        assert_ne!(a, draw(8));
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        let sd = (a.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
        assert!(
            (mean - 1.0).abs() < 3e-3 && (sd - 0.1).abs() < 3e-3,
            "{mean} {sd}"
        );
    }
}
