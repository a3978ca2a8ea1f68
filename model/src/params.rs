//! Vehicle parameters (paper, Table I; footprint from the authors' code) and the actuator box U2.

use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, check};

/// Physical parameters of the vehicle shared by the controller model and the plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Mass m, kg. Default 1500.
    pub mass: f64,
    /// Yaw moment of inertia Iz, kg m^2. Default 2250.
    pub yaw_inertia: f64,
    /// Distance from the centre of mass to the front axle lf, m. Default 1.04.
    pub lf: f64,
    /// Distance from the centre of mass to the rear axle lr, m. Default 1.42.
    pub lr: f64,
    /// Front axle cornering stiffness C_af, N/rad. Default 160 000.
    pub cornering_stiffness_front: f64,
    /// Rear axle cornering stiffness C_ar, N/rad. Default 180 000.
    pub cornering_stiffness_rear: f64,
    /// Length of the rectangular footprint, m. Default 4.0.
    pub length: f64,
    /// Width of the rectangular footprint, m. Default 1.84.
    pub width: f64,
    /// Gravitational acceleration g, m/s^2. Default 9.81.
    pub gravity: f64,
    /// Steering angle limit |delta| <= max_steer, rad. Default 0.35.
    pub max_steer: f64,
    /// Every slip angle divides by max(vx, v_min), m/s. Default 1.0.
    pub v_min: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            mass: 1500.0,
            yaw_inertia: 2250.0,
            lf: 1.04,
            lr: 1.42,
            cornering_stiffness_front: 160_000.0,
            cornering_stiffness_rear: 180_000.0,
            length: 4.0,
            width: 1.84,
            gravity: 9.81,
            max_steer: 0.35,
            v_min: 1.0,
        }
    }
}

impl VehicleParams {
    /// Wheelbase L = lf + lr, m.
    pub fn wheelbase(&self) -> f64 {
        self.lf + self.lr
    }

    /// Static front axle load Fzf = m g lr / L, N.
    pub fn fz_front(&self) -> f64 {
        self.mass * self.gravity * self.lr / self.wheelbase()
    }

    /// Static rear axle load Fzr = m g lf / L, N.
    pub fn fz_rear(&self) -> f64 {
        self.mass * self.gravity * self.lf / self.wheelbase()
    }

    /// Weight m g, N.
    pub fn weight(&self) -> f64 {
        self.mass * self.gravity
    }

    /// Offset along the vehicle's x axis from the centre of mass to the centre of the footprint, m.
    /// The footprint is centred between the axles, so the centre lies (lf - lr)/2 ahead of the CoM.
    pub fn footprint_center_offset(&self) -> f64 {
        0.5 * (self.lf - self.lr)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        check::positive("mass", self.mass)?;
        check::positive("yaw_inertia", self.yaw_inertia)?;
        check::positive("lf", self.lf)?;
        check::positive("lr", self.lr)?;
        check::positive("cornering_stiffness_front", self.cornering_stiffness_front)?;
        check::positive("cornering_stiffness_rear", self.cornering_stiffness_rear)?;
        check::positive("length", self.length)?;
        check::positive("width", self.width)?;
        check::positive("gravity", self.gravity)?;
        check::in_range("max_steer", self.max_steer, 1e-3, 1.2)?;
        check::positive("v_min", self.v_min)?;
        if self.length < self.wheelbase() {
            return Err(ConfigError::new(
                "length",
                format!(
                    "footprint length {} m is shorter than the wheelbase {} m",
                    self.length,
                    self.wheelbase()
                ),
            ));
        }
        Ok(())
    }
}

/// The actuator box U2 of DESIGN section 3: limits of brakes, motor and steering.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorLimits {
    /// Largest braking force (Fx >= -max_brake_force), N. Default 15 000.
    pub max_brake_force: f64,
    /// Largest drive force (Fx <= max_drive_force), N. Default 4 000.
    pub max_drive_force: f64,
    /// Largest front lateral force magnitude (|Fyf| <= max_front_lateral_force), N. Default 10 000.
    pub max_front_lateral_force: f64,
}

impl Default for ActuatorLimits {
    fn default() -> Self {
        Self {
            max_brake_force: 15_000.0,
            max_drive_force: 4_000.0,
            max_front_lateral_force: 10_000.0,
        }
    }
}

impl ActuatorLimits {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::positive("max_brake_force", self.max_brake_force)?;
        check::positive("max_drive_force", self.max_drive_force)?;
        check::positive("max_front_lateral_force", self.max_front_lateral_force)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Discretization;
    use crate::polytope::PolytopeConfig;

    #[test]
    fn the_defaults_are_valid() {
        assert!(VehicleParams::default().validate().is_ok());
        assert!(ActuatorLimits::default().validate().is_ok());
        assert!(Discretization::default().validate().is_ok());
        assert!(PolytopeConfig::default().validate().is_ok());
    }

    #[test]
    fn non_physical_or_non_finite_values_are_refused_with_the_field_named() {
        let bad = |f: fn(&mut VehicleParams)| {
            let mut p = VehicleParams::default();
            f(&mut p);
            p.validate().unwrap_err().field
        };
        assert_eq!(bad(|p| p.mass = 0.0), "mass");
        assert_eq!(bad(|p| p.mass = -1500.0), "mass");
        assert_eq!(bad(|p| p.yaw_inertia = f64::NAN), "yaw_inertia");
        assert_eq!(bad(|p| p.lf = f64::INFINITY), "lf");
        assert_eq!(bad(|p| p.width = -1.84), "width");
        assert_eq!(
            bad(|p| p.cornering_stiffness_rear = 0.0),
            "cornering_stiffness_rear"
        );
        assert_eq!(bad(|p| p.max_steer = 3.0), "max_steer");
        assert_eq!(bad(|p| p.length = 2.0), "length", "shorter than the wheelbase");
        let limits = ActuatorLimits {
            max_brake_force: -1.0,
            ..ActuatorLimits::default()
        };
        assert_eq!(limits.validate().unwrap_err().field, "max_brake_force");
        let d = Discretization {
            horizon: 0,
            ..Discretization::default()
        };
        assert_eq!(d.validate().unwrap_err().field, "horizon");
        let d = Discretization {
            horizon: 65,
            ..Discretization::default()
        };
        assert_eq!(d.validate().unwrap_err().field, "horizon");
        let d = Discretization {
            ts: f64::NAN,
            ..Discretization::default()
        };
        assert_eq!(d.validate().unwrap_err().field, "ts");
        let p = PolytopeConfig { n_facets: 2 };
        assert_eq!(p.validate().unwrap_err().field, "n_facets");
        // friction coefficients are accepted in (0, 2]
        for mu in [0.0, -0.5, 2.01, f64::NAN] {
            assert!(crate::error::check::friction("mu", mu).is_err(), "{mu}");
        }
        assert!(crate::error::check::friction("mu", 2.0).is_ok());
        let err = crate::error::check::friction("mu_act", 3.0).unwrap_err();
        assert!(
            err.to_string().contains("mu_act") && err.to_string().contains("(0, 2]"),
            "{err}"
        );
    }
}
