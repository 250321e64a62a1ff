//! Input delay: the command of control period k reaches the plant in period k + n; the plant
//! gets zero efforts before the first command arrives.

use std::collections::VecDeque;

/// A delay line of `n` control periods on the command vector.
pub struct InputDelay {
    queue: VecDeque<Vec<f64>>,
    n: usize,
}

impl InputDelay {
    pub fn new(n: usize) -> Self {
        InputDelay {
            queue: VecDeque::with_capacity(n + 1),
            n,
        }
    }

    /// Takes this period's command and gives the one the plant applies now.
    pub fn apply(&mut self, u: &[f64]) -> Vec<f64> {
        if self.n == 0 {
            return u.to_vec();
        }
        if self.queue.is_empty() {
            for _ in 0..self.n {
                self.queue.push_back(vec![0.0; u.len()]);
            }
        }
        self.queue.push_back(u.to_vec());
        self.queue.pop_front().unwrap_or_else(|| vec![0.0; u.len()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shifts_by_whole_periods_with_zeros_first() {
        let mut d = InputDelay::new(4);
        let out: Vec<f64> = (1..=7).map(|k| d.apply(&[k as f64])[0]).collect();
        assert_eq!(out, vec![0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
        let mut none = InputDelay::new(0);
        assert_eq!(none.apply(&[5.0]), vec![5.0]);
    }
}
