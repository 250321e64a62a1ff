//! The name checks of a world: every signal, link, joint, output and controller table it names
//! exists, and the numbers of `[plan]`, `[sensors]`, `[failure]`, `[[disturbance]]` and the
//! controller tables are in range. Signal names are those of [`Scenario::signals`].

use super::resolve::{finite_positive, Checker};
use super::schema::{flatten, DisturbanceSpec, PlanTable};
use super::{ControllerKind, ControllerTable, Disturbance, FailureBound, Scenario, WorldError};
use mpc_controllers::control::pid::PidLoop;
use mpc_controllers::names;

impl Checker<'_> {
    /// Resolves the signal names of `[sensors]`, `[failure]`, `[reference]`, the disturbance
    /// links, and checks the model outputs, `[plan]` and the controller tables.
    pub(super) fn check_names(&self, s: &mut Scenario) -> Result<(), WorldError> {
        self.disturbances(s)?;
        let w = &s.world;
        let bounds = flatten(&w.failure.max_abs);
        for (sig, b) in &bounds {
            if b.is_nan() || *b <= 0.0 {
                return Err(self.err(
                    &format!("failure.max_abs.{sig}"),
                    format!("must be a positive bound, got {b}"),
                ));
            }
        }
        let noise = flatten(&w.sensors.noise);
        for (sig, sd) in &noise {
            if !(sd.is_finite() && *sd >= 0.0) {
                return Err(self.err(
                    &format!("sensors.noise.{sig}"),
                    format!("must be a standard deviation >= 0, got {sd}"),
                ));
            }
        }
        for l in &w.sensors.links {
            if s.robot.link_index(l).is_none() {
                return Err(self.err("sensors.links", format!("no link named '{l}'")));
            }
        }
        for (sig, sd) in noise {
            let i = self.signal(s, "sensors.noise", &sig)?;
            s.noise[i] = sd;
        }
        for (sig, d) in flatten(&w.sensors.delay) {
            let i = self.signal(s, "sensors.delay", &sig)?;
            s.delay[i] = d as usize;
        }
        for (sig, b) in bounds {
            let signal = self.signal(s, "failure.max_abs", &sig)?;
            s.failure.push(FailureBound {
                signal,
                name: sig,
                max_abs: b,
            });
        }
        // Reference channels name signals, or `<joint>.u` feed-forward efforts of actuated joints.
        let actuated = s.actuated();
        for (sig, _) in &s.reference {
            let feedforward =
                names::effort_joint(sig).is_some_and(|j| actuated.iter().any(|a| a == j));
            if !feedforward {
                self.signal(s, "reference", sig)?;
            }
        }
        let states = w.root().state_names(&s.model_robot);
        for name in &w.model.outputs {
            self.output(s, "model.outputs", name, &states)?;
        }
        if let Some(p) = &w.plan {
            self.plan(s, p, &states)?;
        }
        self.controllers(s, &w.controller)?;
        if let Some(id) = &w.identify {
            self.identify(s, id)?;
        }
        if let Some(c) = &w.controller.cascade {
            self.cascade(s, &w.controller, c)?;
        }
        for kind in w.paper.keys() {
            kind.parse::<ControllerKind>()
                .map_err(|e| self.err(&format!("paper.{kind}"), e.to_string()))?;
        }
        Ok(())
    }

    /// Index of signal `sig` named under `key`.
    fn signal(&self, s: &Scenario, key: &str, sig: &str) -> Result<usize, WorldError> {
        s.signals.index(sig).ok_or_else(|| {
            self.err(
                &format!("{key}.{sig}"),
                format!(
                    "no signal '{sig}' (signals: {})",
                    s.signals.names().join(", ")
                ),
            )
        })
    }

    /// A model output: a state name or `<frame>.x|y|z|vx|vy|vz` of a link of the robot.
    fn output(
        &self,
        s: &Scenario,
        key: &str,
        name: &str,
        states: &[String],
    ) -> Result<(), WorldError> {
        let frame_ok = names::frame_output(name)
            .is_some_and(|(frame, _)| s.model_robot.link_index(frame).is_some());
        if states.iter().any(|n| n == name) || frame_ok {
            return Ok(());
        }
        Err(self.err(
            key,
            format!(
                "unknown output '{name}': use a state name ({}) or <frame>.x|y|z|vx|vy|vz",
                states.join(", ")
            ),
        ))
    }

    fn disturbances(&self, s: &mut Scenario) -> Result<(), WorldError> {
        for (k, d) in s.world.disturbances.iter().enumerate() {
            let (link, times) = match d {
                DisturbanceSpec::Impulse {
                    link,
                    time,
                    impulse,
                    angular_impulse,
                    point,
                } => {
                    self.finite(
                        &format!("disturbance.{k}"),
                        &[impulse.as_slice(), angular_impulse, point].concat(),
                    )?;
                    (link, vec![*time])
                }
                DisturbanceSpec::Force {
                    link,
                    start,
                    duration,
                    force,
                    torque,
                    point,
                } => {
                    self.finite(
                        &format!("disturbance.{k}"),
                        &[force.as_slice(), torque, point].concat(),
                    )?;
                    if duration.is_nan() || *duration <= 0.0 {
                        return Err(
                            self.err(&format!("disturbance.{k}.duration"), "must be positive")
                        );
                    }
                    (link, vec![*start])
                }
            };
            let Some(li) = s.plant_robot.link_index(link) else {
                return Err(self.err(
                    &format!("disturbance.{k}.link"),
                    format!("no link named '{link}'"),
                ));
            };
            self.finite(&format!("disturbance.{k}"), &times)?;
            s.disturbances.push(Disturbance {
                link: li,
                spec: d.clone(),
            });
        }
        Ok(())
    }

    /// `[plan]`: the planner's numbers and every name it uses. A plan read from `plan.file` is
    /// checked against the file's columns when it is read.
    fn plan(&self, s: &Scenario, p: &PlanTable, states: &[String]) -> Result<(), WorldError> {
        if p.file.is_some() {
            return Ok(());
        }
        if !finite_positive(p.duration) {
            return Err(self.err("plan.duration", "must be a positive time"));
        }
        if p.knots < 2 {
            return Err(self.err("plan.knots", "at least 2 knots"));
        }
        if !(p.tolerance.is_finite() && p.tolerance >= 0.0) {
            return Err(self.err("plan.tolerance", "must be finite and >= 0"));
        }
        if p.max_iterations == 0 || p.shooting_substeps == 0 {
            return Err(self.err(
                "plan.max_iterations",
                "max_iterations and shooting_substeps must be at least 1",
            ));
        }
        let terminal = flatten(&p.terminal);
        if terminal.is_empty() {
            return Err(self.err(
                "plan.terminal",
                "a plan needs at least one terminal condition",
            ));
        }
        for (name, v) in &terminal {
            let key = format!("plan.terminal.{name}");
            self.output(s, &key, name, states)?;
            self.finite(&key, &[*v])?;
        }
        let nu = s.effort_limits.len();
        if !matches!(p.u_max.len(), 0 | 1) && p.u_max.len() != nu {
            return Err(self.err(
                "plan.u_max",
                format!(
                    "{} values for {nu} actuated joints (give one or one per joint)",
                    p.u_max.len()
                ),
            ));
        }
        if p.u_max.iter().any(|v| v.is_nan() || *v <= 0.0) {
            return Err(self.err("plan.u_max", "bounds must be positive"));
        }
        if let Some(c) = p.coast {
            if !(c.is_finite() && c >= 0.0) {
                return Err(self.err("plan.coast", "must be a time >= 0"));
            }
        }
        let covered = p.duration + p.coast.unwrap_or(p.duration);
        super::limits::periods_within(covered, s.period, super::limits::MAX_PLAN_PERIODS)
            .map_err(|m| self.err("plan.duration", format!("with plan.coast: {m}")))?;
        if let Some(list) = &p.reference {
            let mut columns: Vec<String> = states.to_vec();
            columns.extend(s.world.model.outputs.iter().cloned());
            columns.extend(terminal.iter().map(|(n, _)| n.clone()));
            columns.extend(
                s.actuated()
                    .iter()
                    .map(|j| names::joint(j, names::JointQuantity::Effort)),
            );
            for name in list {
                if !columns.contains(name) {
                    return Err(self.err(
                        "plan.reference",
                        format!(
                            "the plan has no column '{name}' (columns: {})",
                            columns.join(", ")
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The names and numbers of the controller tables present (a kind without its table is an
    /// error when it is run: `dynamics --world` reads a world that runs nothing).
    fn controllers(&self, s: &Scenario, c: &ControllerTable) -> Result<(), WorldError> {
        let actuated = s.actuated();
        let known_joint = |key: &str, j: &str| {
            if actuated.iter().any(|a| a == j) {
                Ok(())
            } else {
                Err(self.err(
                    key,
                    format!(
                        "no actuated joint '{j}' (actuated: {})",
                        actuated.join(", ")
                    ),
                ))
            }
        };
        if let Some(table) = &c.open_loop {
            for (joint, spec) in table {
                let key = format!("controller.open_loop.{joint}");
                known_joint(&key, joint)?;
                spec.to_profile(&s.dir())
                    .map_err(|e| self.err(&key, e.to_string()))?;
            }
        }
        if let Some(pid) = &c.pid {
            for (i, l) in pid.loops.iter().enumerate() {
                let key = format!("controller.pid.loop.{i}");
                if s.signals.index(&l.measured).is_none() {
                    return Err(self.err(
                        &format!("{key}.measured"),
                        format!(
                            "no measured signal '{}' (available: {})",
                            l.measured,
                            s.signals.names().join(", ")
                        ),
                    ));
                }
                if l.inner.is_empty() {
                    known_joint(&format!("{key}.joint"), &l.joint)?;
                }
            }
            if let Some(t) = &pid.tune {
                self.tune(t, &pid.loops)?;
                super::limits::periods_within(
                    t.duration,
                    s.period,
                    super::limits::MAX_CONTROL_STEPS,
                )
                .map_err(|m| self.err("controller.pid.tune.duration", m))?;
            }
        }
        Ok(())
    }

    /// `[controller.cascade]`: the inner loop has a table and is not an outer one, every outer
    /// kind has a table, the set channels are signals, `every >= 1`.
    fn cascade(
        &self,
        s: &Scenario,
        table: &ControllerTable,
        c: &super::CascadeTable,
    ) -> Result<(), WorldError> {
        let key = "controller.cascade";
        if table.spec(c.inner).is_none() {
            return Err(self.err(
                &format!("{key}.inner"),
                format!("the world has no [controller.{}] table", c.inner),
            ));
        }
        if c.outer.contains(&c.inner) {
            return Err(self.err(
                &format!("{key}.outer"),
                format!(
                    "{} is the inner loop; it cannot also run over itself",
                    c.inner
                ),
            ));
        }
        if let Some(k) = c.outer.iter().find(|k| table.spec(**k).is_none()) {
            return Err(self.err(
                &format!("{key}.outer"),
                format!("the world has no [controller.{k}] table"),
            ));
        }
        if c.sets.is_empty() {
            return Err(self.err(
                &format!("{key}.sets"),
                "name at least one inner reference channel",
            ));
        }
        for name in &c.sets {
            self.signal(s, &format!("{key}.sets"), name)?;
        }
        if c.every == 0 {
            return Err(self.err(&format!("{key}.every"), "must be >= 1"));
        }
        Ok(())
    }

    /// `[identify]`: its input is actuated, its output a signal, its numbers in range.
    fn identify(&self, s: &Scenario, id: &super::identify::IdentifySpec) -> Result<(), WorldError> {
        use super::identify::Experiment;
        let actuated = s.actuated();
        let set = s.world.controller.cascade.as_ref();
        if !actuated.contains(&id.input) && !set.is_some_and(|c| c.sets.contains(&id.input)) {
            return Err(self.err(
                "identify.input",
                format!(
                    "no actuated joint '{}' (actuated: {}) nor a channel [controller.cascade] sets",
                    id.input,
                    actuated.join(", ")
                ),
            ));
        }
        self.signal(s, "identify.output", &id.output)?;
        let size = id.experiment.size();
        if !(size.is_finite() && size != 0.0) {
            return Err(self.err(
                "identify.experiment.size",
                format!("must be finite and non-zero, got {size}"),
            ));
        }
        if !finite_positive(id.duration) || id.duration < 10.0 * s.period {
            return Err(self.err(
                "identify.duration",
                format!(
                    "must be at least 10 control periods ({} s), got {}",
                    10.0 * s.period,
                    id.duration
                ),
            ));
        }
        super::limits::periods_within(id.duration, s.period, super::limits::MAX_CONTROL_STEPS)
            .map_err(|m| self.err("identify.duration", m))?;
        if !(id.hold.is_finite() && id.hold >= 0.0 && id.u0.is_finite()) {
            return Err(self.err("identify.hold", "hold must be >= 0 and u0 finite"));
        }
        if id.repeats == 0 {
            return Err(self.err("identify.repeats", "must be at least 1"));
        }
        if !finite_positive(id.settle_tolerance) {
            return Err(self.err("identify.settle_tolerance", "must be > 0"));
        }
        if let Experiment::Arx {
            nb, delay, dwell, ..
        } = &id.experiment
        {
            if *nb == 0 || *delay == 0 || *dwell == 0 {
                return Err(self.err(
                    "identify.experiment",
                    "arx needs nb >= 1, delay >= 1 and dwell >= 1",
                ));
            }
        }
        Ok(())
    }

    fn tune(&self, t: &super::TuneSpec, loops: &[PidLoop]) -> Result<(), WorldError> {
        t.check(loops).map_err(|e| {
            self.err(
                "controller.pid.tune",
                format!("Ziegler-Nichols tuning: {e}"),
            )
        })
    }
}
