//! Drive data per axis (gearbox, motor, friction), loaded from a `*.drives.toml` file.
//!
//! All values are SI. Motor-side quantities (rotor inertia, friction, torque constant, rated and
//! peak torque) are on the motor shaft, i.e. before the gear.

use crate::error::{parse_toml, read_text, InputError};
use crate::robot::Robot;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One axis's drive train.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AxisDrive {
    /// URDF joint name this drive moves.
    pub joint: String,
    /// Motor speed / joint speed (> 0; a negative sign convention is not used).
    pub gear_ratio: f64,
    /// Gear efficiency in (0, 1]; motor torque = joint torque / (ratio * efficiency) when driving,
    /// joint torque * efficiency / ratio when the load drives the motor (braking).
    #[serde(default = "one")]
    pub gear_efficiency: f64,
    /// Motor rotor plus gear input inertia (kg·m², motor side).
    pub rotor_inertia_kg_m2: f64,
    /// Coulomb friction (N·m, motor side).
    pub coulomb_friction_nm: f64,
    /// Viscous friction (N·m per rad/s of motor speed, motor side).
    pub viscous_friction_nm_s_per_rad: f64,
    /// Torque constant (N·m/A, amplitude-invariant q-axis current; see the dynamics crate).
    pub torque_constant_nm_per_a: f64,
    /// Winding resistance phase-to-neutral (Ω).
    pub winding_resistance_ohm: f64,
    /// Continuous (rated) motor torque (N·m).
    pub rated_torque_nm: f64,
    /// Peak motor torque (N·m).
    pub peak_torque_nm: f64,
    /// Joint acceleration limit (rad/s² or m/s²), used by motion timing.
    pub acceleration_limit_rad_s2: f64,
    /// Constant loss of this axis's drive electronics while powered (W).
    #[serde(default)]
    pub drive_loss_w: f64,
}

fn one() -> f64 {
    1.0
}

fn default_smoothing() -> f64 {
    0.5
}

/// The drives file: one `[[axis]]` per moving joint, in chain order.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Drives {
    /// Controller, fans and released brakes (W), reported apart from motor energy.
    #[serde(default)]
    pub standby_power_w: f64,
    /// Motor speed (rad/s) over which Coulomb friction ramps up (tanh), so it is continuous at 0.
    #[serde(default = "default_smoothing")]
    pub friction_smoothing_rad_s: f64,
    pub axis: Vec<AxisDrive>,
    /// The file it came from.
    #[serde(skip)]
    pub source: PathBuf,
}

impl Drives {
    /// Loads and checks a drives file against the robot's joints.
    pub fn load(path: &Path, robot: &Robot) -> Result<Drives, InputError> {
        let text = read_text(path, "the drives file")?;
        let mut d: Drives = parse_toml(path, &text, "drives file")?;
        d.source = path.to_path_buf();
        d.check(path, robot)?;
        Ok(d)
    }

    /// The drives file beside the URDF (`<stem>.drives.toml`), if present.
    pub fn default_path_for(urdf: &Path) -> Option<PathBuf> {
        let stem = urdf.file_stem()?.to_str()?;
        let p = urdf.with_file_name(format!("{stem}.drives.toml"));
        p.is_file().then_some(p)
    }

    fn check(&self, path: &Path, robot: &Robot) -> Result<(), InputError> {
        let names = robot.joint_names();
        if self.axis.len() != names.len() {
            return Err(InputError::new(
                path,
                "[[axis]]",
                format!(
                    "{} axes given, the robot has {} moving joints ({})",
                    self.axis.len(),
                    names.len(),
                    names.join(", ")
                ),
                "write one [[axis]] per moving joint, in chain order",
            ));
        }
        for (i, (a, name)) in self.axis.iter().zip(&names).enumerate() {
            let loc = |f: &str| format!("axis[{i}].{f}");
            if a.joint != *name {
                return Err(InputError::new(
                    path,
                    loc("joint"),
                    format!("'{}' does not match the robot's joint {} '{}'", a.joint, i + 1, name),
                    "list the axes in chain order with the URDF joint names",
                ));
            }
            let fields = [
                ("gear_ratio", a.gear_ratio, true),
                ("gear_efficiency", a.gear_efficiency, true),
                ("rotor_inertia_kg_m2", a.rotor_inertia_kg_m2, false),
                ("coulomb_friction_nm", a.coulomb_friction_nm, false),
                ("viscous_friction_nm_s_per_rad", a.viscous_friction_nm_s_per_rad, false),
                ("torque_constant_nm_per_a", a.torque_constant_nm_per_a, true),
                ("winding_resistance_ohm", a.winding_resistance_ohm, false),
                ("rated_torque_nm", a.rated_torque_nm, true),
                ("peak_torque_nm", a.peak_torque_nm, true),
                ("acceleration_limit_rad_s2", a.acceleration_limit_rad_s2, true),
                ("drive_loss_w", a.drive_loss_w, false),
            ];
            for (field, v, strictly_positive) in fields {
                let ok = v.is_finite() && if strictly_positive { v > 0.0 } else { v >= 0.0 };
                if !ok {
                    return Err(InputError::new(
                        path,
                        loc(field),
                        format!(
                            "{v} is not a finite number {}",
                            if strictly_positive { "> 0" } else { ">= 0" }
                        ),
                        "write the value in SI units (see robots/irb1600/README.md for the meaning of each field)",
                    ));
                }
            }
            if a.gear_efficiency > 1.0 {
                return Err(InputError::new(
                    path,
                    loc("gear_efficiency"),
                    format!("{} is above 1", a.gear_efficiency),
                    "write an efficiency in (0, 1]",
                ));
            }
        }
        for (field, v) in [
            ("standby_power_w", self.standby_power_w),
            ("friction_smoothing_rad_s", self.friction_smoothing_rad_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(InputError::new(
                    path,
                    field,
                    format!("{v} is not a finite number >= 0"),
                    "write the value in SI units",
                ));
            }
        }
        Ok(())
    }
}
