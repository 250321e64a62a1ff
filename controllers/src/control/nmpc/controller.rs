//! `nmpc` behind the [`Controller`] seam: measure, estimate the disturbance, solve, fall back.

use super::sqp::SqpOutcome;
use super::*;

impl Controller for Nmpc {
    fn name(&self) -> &str {
        "nmpc"
    }

    fn preview_len(&self) -> usize {
        self.np + 1
    }

    fn reset(&mut self, _obs: &Observation) {
        self.guess = None;
        self.plan.clear();
        self.plan_age = 0;
        self.u_prev = None;
        self.d.fill(0.0);
        self.last = None;
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let t0 = Instant::now();
        reference.check_not_empty()?;
        if obs.x.is_empty() {
            return Err(ControlError::Config(
                "nmpc needs the model state (Observation::x is empty)".into(),
            ));
        }
        if obs.x.len() != self.nx {
            return Err(ControlError::Dimension(format!(
                "Observation::x has {} entries, the model {}",
                obs.x.len(),
                self.nx
            )));
        }
        if !finite_v(&obs.x) {
            return Err(ControlError::Failed("measured state is not finite".into()));
        }
        let x0 = obs.x.clone();
        let refs = self.refs(reference)?;
        self.set_offsets(&refs);
        self.estimate_disturbance(&x0);
        self.steps += 1;
        let u_prev = self.u_prev_or(&refs);
        self.timing = [0.0; 3];
        let cold = self.guess.is_none();
        let guess = match self.guess.take() {
            Some(prev) => Ok(self.shifted(&prev, &x0, &refs)),
            None => self.cold_start(&x0, &refs),
        };
        let outcome = match guess {
            Ok(guess) => self.sqp(guess, &refs, &u_prev, cold),
            Err(e) => Err(Fault::Model(e)),
        };
        let mut diag = Diagnostics::default();
        let (u, kkt, qp_iters, cost, slack) = match outcome {
            Ok(SqpOutcome {
                iterate: it,
                status,
                iterations: iters,
                qp_iterations: qp_iters,
                kkt,
                cost,
                slack_max: slack,
            }) => {
                let mut pred = DMatrix::zeros(self.nx, self.np + 1);
                for (k, x) in it.x.iter().enumerate() {
                    pred.set_column(k, x);
                }
                diag.predicted = Some(pred);
                diag.iterations = iters;
                diag.status = status;
                self.plan = (0..self.np)
                    .map(|k| self.clamp(&self.input(&it.u, k)))
                    .collect();
                diag.planned_inputs = Some(DMatrix::from_columns(&self.plan));
                self.plan_age = 0;
                let u = self.plan[0].clone();
                self.guess = Some(it);
                (u, kkt, qp_iters, cost, slack)
            }
            Err(failure) => {
                self.fallbacks += 1;
                self.plan_age += 1;
                let (u, how) = if self.plan_age < self.plan.len() {
                    (
                        self.plan[self.plan_age].clone(),
                        format!("previous plan shifted by {}", self.plan_age),
                    )
                } else {
                    (self.clamp(&refs.u[0]), "u_ref clamped".to_string())
                };
                diag.status = failure.status(&how);
                self.guess = None;
                (u, f64::NAN, 0, f64::NAN, f64::NAN)
            }
        };
        self.u_prev = Some(u.clone());
        self.last = Some((x0, u.clone()));
        diag.extra = vec![
            ("kkt", kkt),
            ("qp_iterations", qp_iters as f64),
            ("cost", cost),
            ("slack_max", slack),
            ("fallbacks", self.fallbacks as f64),
            ("disturbance", inf_norm(&self.d)),
        ];
        diag.timings = vec![
            ("linearize", self.timing[0]),
            ("qp", self.timing[1]),
            ("line_search", self.timing[2]),
        ];
        diag.solve_time = t0.elapsed();
        Ok(Command { u, diag })
    }

    fn report(&self) -> Vec<(String, f64)> {
        vec![
            ("np".into(), self.np as f64),
            ("nc".into(), self.nc as f64),
            (
                "mode_converged".into(),
                if self.mode == NmpcMode::Converged {
                    1.0
                } else {
                    0.0
                },
            ),
            ("steps".into(), self.steps as f64),
            ("fallback_steps".into(), self.fallbacks as f64),
            ("polished_qps".into(), self.polished as f64),
            ("dense_fallbacks".into(), self.dense_fallbacks as f64),
        ]
    }
}
