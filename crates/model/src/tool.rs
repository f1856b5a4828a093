//! End effectors (tools) and the shape entries shared by tool and cell files.

use crate::error::{parse_toml, read_text, InputError};
use crate::math::Pose;
use crate::robot::{CollisionSpec, Inertial, ShapeSpec};
use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A frame written as position (m) and roll-pitch-yaw (degrees, URDF order).
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FrameToml {
    #[serde(default)]
    pub xyz_m: [f64; 3],
    #[serde(default)]
    pub rpy_deg: [f64; 3],
}

impl FrameToml {
    pub fn pose(&self) -> Pose {
        Pose::from_xyz_rpy(self.xyz_m, self.rpy_deg.map(f64::to_radians))
    }
    fn finite(&self) -> bool {
        self.xyz_m.iter().chain(&self.rpy_deg).all(|v| v.is_finite())
    }
}

/// A collision shape in a tool or cell file:
/// `shape = "box" | "cylinder" | "sphere" | "capsule" | "mesh"` with its dimensions in metres.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ShapeToml {
    #[serde(default)]
    pub name: Option<String>,
    pub shape: String,
    /// Box side lengths.
    pub size_m: Option<[f64; 3]>,
    pub radius_m: Option<f64>,
    /// Cylinder/capsule length along the shape's z axis.
    pub length_m: Option<f64>,
    /// Mesh file (STL), relative to the file that names it.
    pub mesh: Option<String>,
    pub scale: Option<[f64; 3]>,
    #[serde(default)]
    pub xyz_m: [f64; 3],
    #[serde(default)]
    pub rpy_deg: [f64; 3],
}

impl ShapeToml {
    /// Converts to a placed shape; `loc` names the entry in errors, `file` resolves mesh paths.
    pub fn to_spec(&self, file: &Path, loc: &str) -> Result<CollisionSpec, InputError> {
        let need = |v: Option<f64>, field: &str| -> Result<f64, InputError> {
            match v {
                Some(x) if x.is_finite() && x > 0.0 => Ok(x),
                Some(x) => Err(InputError::new(
                    file,
                    format!("{loc}.{field}"),
                    format!("{x} is not a positive finite number"),
                    "write the dimension in metres",
                )),
                None => Err(InputError::new(
                    file,
                    format!("{loc}.{field}"),
                    format!("missing for shape '{}'", self.shape),
                    format!("add {field} (m)"),
                )),
            }
        };
        if !self.xyz_m.iter().chain(&self.rpy_deg).all(|v| v.is_finite()) {
            return Err(InputError::new(
                file,
                format!("{loc}.xyz_m/rpy_deg"),
                "not finite",
                "write finite numbers (m, degrees)",
            ));
        }
        let shape = match self.shape.as_str() {
            "box" => {
                let s = self.size_m.ok_or_else(|| {
                    InputError::new(
                        file,
                        format!("{loc}.size_m"),
                        "missing for shape 'box'",
                        "add size_m = [x, y, z] (m)",
                    )
                })?;
                for v in s {
                    need(Some(v), "size_m")?;
                }
                ShapeSpec::Box { size: Vector3::from(s) }
            }
            "cylinder" => ShapeSpec::Cylinder {
                radius: need(self.radius_m, "radius_m")?,
                length: need(self.length_m, "length_m")?,
            },
            "capsule" => ShapeSpec::Capsule {
                radius: need(self.radius_m, "radius_m")?,
                length: need(self.length_m, "length_m")?,
            },
            "sphere" => ShapeSpec::Sphere {
                radius: need(self.radius_m, "radius_m")?,
            },
            "mesh" => {
                let m = self.mesh.as_ref().ok_or_else(|| {
                    InputError::new(
                        file,
                        format!("{loc}.mesh"),
                        "missing for shape 'mesh'",
                        "add mesh = \"path/to/file.stl\"",
                    )
                })?;
                let p = file.parent().unwrap_or(Path::new(".")).join(m);
                if !p.is_file() {
                    return Err(InputError::new(
                        file,
                        format!("{loc}.mesh"),
                        format!("mesh file {} not found", p.display()),
                        "fix the path (relative to this file)",
                    ));
                }
                let scale = self.scale.unwrap_or([1.0; 3]);
                for v in scale {
                    need(Some(v), "scale")?;
                }
                ShapeSpec::Mesh {
                    path: p,
                    scale: Vector3::from(scale),
                }
            }
            other => {
                return Err(InputError::new(
                    file,
                    format!("{loc}.shape"),
                    format!("unknown shape '{other}'"),
                    "use one of: box, cylinder, sphere, capsule, mesh",
                ))
            }
        };
        Ok(CollisionSpec {
            shape,
            shape_in_body: Pose::from_xyz_rpy(self.xyz_m, self.rpy_deg.map(f64::to_radians)),
        })
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct InertiaToml {
    ixx: f64,
    iyy: f64,
    izz: f64,
    #[serde(default)]
    ixy: f64,
    #[serde(default)]
    ixz: f64,
    #[serde(default)]
    iyz: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ToolToml {
    name: String,
    mass_kg: f64,
    com_m: [f64; 3],
    inertia_kg_m2: InertiaToml,
    tcp: FrameToml,
    #[serde(default)]
    collision: Vec<ShapeToml>,
}

/// The text of `robots/tools/gripper_2_8kg.toml`, compiled in so the default works anywhere.
pub const BUNDLED_TOOL_TOML: &str = include_str!("../../../robots/tools/gripper_2_8kg.toml");
/// How the bundled tool is named in outputs.
pub const BUNDLED_TOOL_NAME: &str = "robots/tools/gripper_2_8kg.toml (bundled)";

/// A tool mounted on the flange (tip) frame.
#[derive(Clone, Debug)]
pub struct Tool {
    pub name: String,
    pub source: PathBuf,
    /// Mass properties in the flange frame.
    pub inertial: Inertial,
    /// Tool centre point in the flange frame.
    pub tcp_in_flange: Pose,
    /// Collision shapes in the flange frame.
    pub collision: Vec<CollisionSpec>,
}

impl Tool {
    pub fn load(path: &Path) -> Result<Tool, InputError> {
        let text = read_text(path, "the tool file")?;
        Self::from_toml(path, &text)
    }

    /// The bundled default tool (2.8 kg, as in the published study), built into the program.
    pub fn bundled_default() -> Tool {
        Self::from_toml(Path::new(BUNDLED_TOOL_NAME), BUNDLED_TOOL_TOML).expect("the bundled tool file is valid")
    }

    /// Parses a tool file's text; `path` names it in errors and resolves mesh paths.
    pub fn from_toml(path: &Path, text: &str) -> Result<Tool, InputError> {
        let t: ToolToml = parse_toml(path, text, "tool file")?;
        let i = &t.inertia_kg_m2;
        let iv = [i.ixx, i.iyy, i.izz, i.ixy, i.ixz, i.iyz];
        if !(t.mass_kg.is_finite() && t.mass_kg >= 0.0) {
            return Err(InputError::new(
                path,
                "mass_kg",
                format!("{} is not a finite number >= 0", t.mass_kg),
                "write the tool's mass in kg",
            ));
        }
        if !t.com_m.iter().chain(&iv).all(|v| v.is_finite()) || !t.tcp.finite() {
            return Err(InputError::new(
                path,
                "com_m / inertia_kg_m2 / tcp",
                "a value is NaN or infinite",
                "write finite SI numbers",
            ));
        }
        let inertia = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
        if t.mass_kg > 0.0 {
            let e = nalgebra::SymmetricEigen::new(inertia).eigenvalues;
            if e.iter().any(|&v| v <= 0.0)
                || e[0] + e[1] < e[2] * (1.0 - 1e-9)
                || e[0] + e[2] < e[1] * (1.0 - 1e-9)
                || e[1] + e[2] < e[0] * (1.0 - 1e-9)
            {
                return Err(InputError::new(
                    path,
                    "inertia_kg_m2",
                    "not a physical inertia (positive principal moments satisfying the triangle inequality)",
                    "check ixx..iyz (about the centre of mass, flange axes)",
                ));
            }
        }
        let collision = t
            .collision
            .iter()
            .enumerate()
            .map(|(k, s)| s.to_spec(path, &format!("collision[{k}]")))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Tool {
            name: t.name,
            source: path.to_path_buf(),
            inertial: Inertial {
                mass: t.mass_kg,
                com: Vector3::from(t.com_m),
                inertia_com: inertia,
            },
            tcp_in_flange: t.tcp.pose(),
            collision,
        })
    }
}
