//! What the engine should conserve or account for: momentum, centre of mass, energy.

use super::convert::*;
use super::Plant;
use nalgebra::{Matrix3, Vector3};

impl Plant {
    /// Per body: world centre of mass, velocity of the centre of mass, angular velocity,
    /// world inertia about the centre of mass, mass.
    fn body_states(
        &self,
    ) -> impl Iterator<Item = (Vector3<f64>, Vector3<f64>, Vector3<f64>, Matrix3<f64>, f64)> + '_
    {
        self.bodies.iter().filter(|b| b.mass > 0.0).map(|b| {
            let rb = &self.world.bodies[b.handle];
            let t = pose_na(rb.position());
            let com = (t * nalgebra::Point3::from(b.local_com)).coords;
            let r = t.rotation.to_rotation_matrix();
            let i_world = r.matrix() * b.inertia * r.matrix().transpose();
            let v = vec_na(rb.linvel());
            (com, v, vec_na(rb.angvel()), i_world, b.mass)
        })
    }

    /// Total linear momentum and angular momentum about the world origin.
    pub fn momentum(&self) -> (Vector3<f64>, Vector3<f64>) {
        let mut p = Vector3::zeros();
        let mut l = Vector3::zeros();
        for (c, v, w, i, m) in self.body_states() {
            p += m * v;
            l += i * w + c.cross(&(m * v));
        }
        (p, l)
    }

    /// Centre of mass of the whole robot.
    pub fn center_of_mass(&self) -> Vector3<f64> {
        let (mut s, mut m) = (Vector3::zeros(), 0.0);
        for (c, _, _, _, mi) in self.body_states() {
            s += mi * c;
            m += mi;
        }
        s / m
    }

    /// Kinetic energy plus gravitational potential energy (zero at z = 0).
    pub fn energy(&self) -> f64 {
        let g = vec_na(self.world.gravity);
        self.body_states()
            .map(|(c, v, w, i, m)| {
                0.5 * m * v.norm_squared() + 0.5 * w.dot(&(i * w)) - m * g.dot(&c)
            })
            .sum()
    }
}
