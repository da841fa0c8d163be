//! Boundary data: the paper's eqs. (7)-(9).
//!
//! * Inlet (`x = 0`): the parabolic profile `u = 3 V(t)/2 [1 - (2y/H)^2]`, `v = 0`, with `V(t)` the mean
//!   velocity scaled by the ramp. When walls move we add the Couette profile between the two wall speeds, so
//!   that the inlet carries the fully developed flow of a straight channel with those walls.
//! * Walls: no slip, `u = U_wall t` with `t` the unit tangent pointing downstream (zero for fixed walls).
//! * Outlet (`x = L`): the "do-nothing" condition `mu du/dn - p n = 0` of the gradient form of the viscous term,
//!   which is eq. (8) with the reference pressure zero. It is natural: nothing is imposed. (The symmetric form
//!   `2 mu D(u)` would impose zero traction instead and spoil the Poiseuille outflow.)
//!
//! Verification problems replace all of this with a closure giving the exact velocity on the boundary.

use crate::geometry::ChannelGeometry;
use crate::mesh::Boundary;
use crate::scene::RampSpec;

/// A velocity field given as a function of position (m) and time (s), in m/s.
pub type VectorField = Box<dyn Fn([f64; 2], f64) -> [f64; 2] + Send + Sync>;

/// The Dirichlet data of the problem.
pub enum BoundaryData {
    /// The channel's inflow and walls.
    Channel(ChannelFlow),
    /// A prescribed velocity on the inlet and the walls (manufactured solutions).
    Exact(VectorField),
}

/// The channel's inflow and wall motion, in SI units.
#[derive(Clone, Debug)]
pub struct ChannelFlow {
    /// Steady mean inflow velocity `V` (m/s).
    pub mean_velocity_m_per_s: f64,
    /// The inflow ramp `V(t) = V r(t)`.
    pub ramp: RampSpec,
    /// Tangential speed of the upper wall (m/s, positive downstream).
    pub top_wall_m_per_s: f64,
    /// Tangential speed of the lower wall (m/s, positive downstream).
    pub bottom_wall_m_per_s: f64,
}

impl ChannelFlow {
    /// The mean inflow velocity `V(t)` at time `t_s` (m/s), without the wall contribution.
    pub fn mean_velocity_at(&self, t_s: f64) -> f64 {
        self.mean_velocity_m_per_s * self.ramp.factor(t_s)
    }

    /// The inlet velocity at height `y_m` and time `t_s` for a channel of height `height_m`.
    pub fn inlet_velocity(&self, height_m: f64, y_m: f64, t_s: f64) -> [f64; 2] {
        let s = 2.0 * y_m / height_m;
        let poiseuille = 1.5 * self.mean_velocity_at(t_s) * (1.0 - s * s);
        let couette = self.bottom_wall_m_per_s + (self.top_wall_m_per_s - self.bottom_wall_m_per_s) * 0.5 * (s + 1.0);
        [poiseuille + couette, 0.0]
    }

    /// The velocity of a wall point at `x_m`.
    pub fn wall_velocity(&self, geometry: &ChannelGeometry, wall: Boundary, x_m: f64) -> [f64; 2] {
        let slope = geometry.half_height_slope(x_m);
        let (speed, dy) = match wall {
            Boundary::TopWall => (self.top_wall_m_per_s, slope),
            _ => (self.bottom_wall_m_per_s, -slope),
        };
        let norm = (1.0 + dy * dy).sqrt();
        [speed / norm, speed * dy / norm]
    }
}

impl BoundaryData {
    /// The prescribed velocity at a boundary node at `x` on the boundaries `on`, at time `t_s`.
    pub fn velocity(&self, geometry: &ChannelGeometry, x: [f64; 2], on: &[Boundary], t_s: f64) -> [f64; 2] {
        match self {
            BoundaryData::Exact(f) => f(x, t_s),
            BoundaryData::Channel(flow) => {
                // A corner belongs to a wall: the wall condition wins, and the inlet profile agrees there.
                if let Some(&wall) = on.iter().find(|b| matches!(b, Boundary::TopWall | Boundary::BottomWall)) {
                    flow.wall_velocity(geometry, wall, x[0])
                } else {
                    flow.inlet_velocity(geometry.height_m, x[1], t_s)
                }
            }
        }
    }

    /// True when the data change with time.
    pub fn is_time_dependent(&self) -> bool {
        match self {
            BoundaryData::Exact(_) => true,
            BoundaryData::Channel(flow) => flow.ramp.is_time_dependent(),
        }
    }
}
