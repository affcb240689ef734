//! The converged reference: a small f64 mass-spring system over the same springs,
//! stepped by classical RK4 at a tiny time step.

use glam::DVec3;
use incise_core::dynamics::spring_energy;
use incise_core::mesh::{DeformableObject, SpringLaw};

/// An f64 copy of an object's springs and nodes.
#[derive(Clone, Debug)]
pub(crate) struct ReferenceSystem {
    /// Node positions.
    pub(crate) x: Vec<DVec3>,
    /// Node velocities.
    pub(crate) v: Vec<DVec3>,
    mass: Vec<f64>,
    mobile: Vec<bool>,
    springs: Vec<(usize, usize, f64, f64, f64, SpringLaw)>,
    gravity: DVec3,
    drag: f64,
}

impl ReferenceSystem {
    /// Copies `object`'s state, masses, fixed set and springs.
    pub(crate) fn new(object: &DeformableObject, gravity: DVec3, drag: f64) -> Self {
        let n = object.nodes();
        let s = object.springs();
        let springs = (0..s.len())
            .map(|i| {
                let [a, b] = s.endpoints()[i];
                (
                    a as usize,
                    b as usize,
                    s.rest_lengths()[i] as f64,
                    s.stiffnesses()[i] as f64,
                    s.dampings()[i] as f64,
                    s.laws()[i],
                )
            })
            .collect();
        Self {
            x: n.positions().iter().map(|p| p.as_dvec3()).collect(),
            v: n.velocities().iter().map(|p| p.as_dvec3()).collect(),
            mass: n.masses().iter().map(|&m| m as f64).collect(),
            mobile: n.inv_masses().iter().map(|&w| w > 0.0).collect(),
            springs,
            gravity,
            drag,
        }
    }

    fn acceleration(&self, x: &[DVec3], v: &[DVec3], a: &mut [DVec3]) {
        for i in 0..x.len() {
            a[i] = (self.gravity - v[i] * self.drag) * self.mass[i];
        }
        for &(i, j, l0, k, c, law) in &self.springs {
            let d = x[j] - x[i];
            let l = d.length();
            if l > 0.0 {
                let n = d / l;
                let t = tension(law, k, l0, l - l0) + c * (v[j] - v[i]).dot(n);
                a[i] += n * t;
                a[j] -= n * t;
            }
        }
        for i in 0..x.len() {
            a[i] = if self.mobile[i] {
                a[i] / self.mass[i]
            } else {
                DVec3::ZERO
            };
        }
    }

    /// Advances by `steps` RK4 steps of `dt`.
    pub(crate) fn run(&mut self, dt: f64, steps: u64) {
        let n = self.x.len();
        let z = vec![DVec3::ZERO; n];
        let (mut a1, mut a2, mut a3, mut a4) = (z.clone(), z.clone(), z.clone(), z.clone());
        let (mut xt, mut vt) = (z.clone(), z.clone());
        let mob: Vec<f64> = self.mobile.iter().map(|&m| if m { 1.0 } else { 0.0 }).collect();
        for _ in 0..steps {
            self.acceleration(&self.x, &self.v, &mut a1);
            let (v1, x0, v0) = (self.v.clone(), &self.x, &self.v);
            for i in 0..n {
                xt[i] = x0[i] + v0[i] * (0.5 * dt * mob[i]);
                vt[i] = v0[i] + a1[i] * (0.5 * dt);
            }
            let v2 = vt.clone();
            self.acceleration(&xt, &vt, &mut a2);
            for i in 0..n {
                xt[i] = x0[i] + v2[i] * (0.5 * dt * mob[i]);
                vt[i] = v0[i] + a2[i] * (0.5 * dt);
            }
            let v3 = vt.clone();
            self.acceleration(&xt, &vt, &mut a3);
            for i in 0..n {
                xt[i] = x0[i] + v3[i] * (dt * mob[i]);
                vt[i] = v0[i] + a3[i] * dt;
            }
            let v4 = vt.clone();
            self.acceleration(&xt, &vt, &mut a4);
            for i in 0..n {
                self.x[i] += (v1[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]) * (dt / 6.0 * mob[i]);
                self.v[i] += (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]) * (dt / 6.0);
            }
        }
    }

    /// Total mechanical energy (kinetic + springs − work of gravity).
    pub(crate) fn energy(&self) -> f64 {
        energy_of(self, &self.x, &self.v)
    }

    /// Total energy of another state `(x, v)` of the same system.
    pub(crate) fn energy_at(&self, x: &[DVec3], v: &[DVec3]) -> f64 {
        energy_of(self, x, v)
    }
}

fn energy_of(s: &ReferenceSystem, x: &[DVec3], v: &[DVec3]) -> f64 {
    let mut e = 0.0;
    for i in 0..x.len() {
        e += 0.5 * s.mass[i] * v[i].length_squared() - s.mass[i] * s.gravity.dot(x[i]);
    }
    for &(i, j, l0, k, _, law) in &s.springs {
        e += spring_energy(law, k, l0, (x[j] - x[i]).length() - l0);
    }
    e
}

fn tension(law: SpringLaw, k: f64, l0: f64, d: f64) -> f64 {
    match law {
        SpringLaw::Linear => k * d,
        // The reference problems use linear springs; other laws follow the f32 law.
        other => other.tension(k as f32, l0 as f32, d as f32) as f64,
    }
}
