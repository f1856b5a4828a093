//! Loading a serial chain from a URDF file (parsed by `urdf-rs`), with checks that name the element.

use crate::error::{read_text, InputError};
use crate::math::Pose;
use crate::robot::{Axis, Body, CollisionSpec, Inertial, Joint, JointKind, Robot, ShapeSpec};
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Options for [`load_urdf`].
#[derive(Clone, Debug, Default)]
pub struct UrdfOptions {
    /// Tip link of the chain; default: `tool0` if present, else the unique leaf link.
    pub tip: Option<String>,
    /// Folders searched for `package://NAME/...` mesh paths (each folder holds `NAME/` or is `NAME`).
    /// `ROS_PACKAGE_PATH` is searched after these.
    pub package_paths: Vec<PathBuf>,
}

/// Loads the serial chain from the URDF root to the tip.
pub fn load_urdf(path: &Path, options: &UrdfOptions) -> Result<Robot, InputError> {
    let text = read_text(path, "the URDF")?;
    let parsed = urdf_rs::read_from_string(&text).map_err(|e| {
        InputError::new(
            path,
            "",
            format!("malformed URDF: {e}"),
            "the file must be well-formed URDF XML with <robot>, <link> and <joint> elements",
        )
    })?;
    Builder {
        path,
        urdf: &parsed,
        options,
    }
    .build()
}

struct Builder<'a> {
    path: &'a Path,
    urdf: &'a urdf_rs::Robot,
    options: &'a UrdfOptions,
}

fn finite_all(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn pose_of(p: &urdf_rs::Pose) -> Pose {
    Pose::from_xyz_rpy(p.xyz.0, p.rpy.0)
}

impl Builder<'_> {
    fn err(&self, location: impl Into<String>, problem: impl Into<String>, fix: &str) -> InputError {
        InputError::new(self.path, location, problem, fix)
    }

    fn build(&self) -> Result<Robot, InputError> {
        let urdf = self.urdf;
        if urdf.links.is_empty() {
            return Err(self.err("<robot>", "the URDF has no <link>", "add the robot's links"));
        }
        let mut links: HashMap<&str, &urdf_rs::Link> = HashMap::new();
        for l in &urdf.links {
            if links.insert(l.name.as_str(), l).is_some() {
                return Err(self.err(
                    format!("link '{}'", l.name),
                    "the link name appears twice",
                    "give every <link> a unique name",
                ));
            }
        }
        let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
        let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for j in &urdf.joints {
            for (role, name) in [("parent", &j.parent.link), ("child", &j.child.link)] {
                if !links.contains_key(name.as_str()) {
                    return Err(self.err(
                        format!("joint '{}' <{role}>", j.name),
                        format!("link '{name}' does not exist"),
                        "name an existing <link>",
                    ));
                }
            }
            if parent_joint.insert(j.child.link.as_str(), j).is_some() {
                return Err(self.err(
                    format!("joint '{}'", j.name),
                    format!("link '{}' is the child of two joints (a closed loop)", j.child.link),
                    "a URDF must be a tree: every link has at most one parent joint",
                ));
            }
            children.entry(j.parent.link.as_str()).or_default().push(j);
        }
        let roots: Vec<&str> = urdf
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !parent_joint.contains_key(n))
            .collect();
        if roots.len() != 1 {
            return Err(self.err(
                "<robot>",
                format!("expected one root link, found {}: {}", roots.len(), roots.join(", ")),
                "connect every link to the base with a joint",
            ));
        }
        let root = roots[0];

        let tip = match &self.options.tip {
            Some(t) => {
                if !links.contains_key(t.as_str()) {
                    let mut names: Vec<&str> = links.keys().copied().collect();
                    names.sort();
                    return Err(self.err(
                        "--tip",
                        format!("unknown tip link '{t}'"),
                        &format!("choose one of the URDF's links: {}", names.join(", ")),
                    ));
                }
                t.as_str()
            }
            None if links.contains_key("tool0") => "tool0",
            None => {
                let leaves: Vec<&str> = urdf
                    .links
                    .iter()
                    .map(|l| l.name.as_str())
                    .filter(|n| !children.contains_key(n))
                    .collect();
                if leaves.len() != 1 {
                    return Err(self.err(
                        "<robot>",
                        format!(
                            "no link 'tool0' and {} leaf links ({}), so the tip is ambiguous",
                            leaves.len(),
                            leaves.join(", ")
                        ),
                        "pass --tip NAME to choose the flange link",
                    ));
                }
                leaves[0]
            }
        };

        // Joints from the root to the tip.
        let mut chain: Vec<&urdf_rs::Joint> = Vec::new();
        let mut at = tip;
        while let Some(j) = parent_joint.get(at) {
            chain.push(j);
            at = j.parent.link.as_str();
        }
        chain.reverse();

        for j in &urdf.joints {
            let on_chain = chain.iter().any(|c| c.name == j.name);
            let moving = !matches!(j.joint_type, urdf_rs::JointType::Fixed);
            if moving && !on_chain {
                return Err(self.err(
                    format!("joint '{}'", j.name),
                    format!("moving joint off the chain from '{root}' to '{tip}': the robot is not a serial chain"),
                    "placement-scan handles serial arms; remove the branch, make it fixed, or choose another --tip",
                ));
            }
        }

        let mut joints = Vec::new();
        let mut bodies = vec![self.new_body(root)?];
        self.fold_fixed_subtree(
            root,
            &Pose::IDENTITY,
            &chain,
            &children,
            &links,
            bodies.last_mut().unwrap(),
        )?;
        // Pose of the current URDF link frame in the current body frame.
        let mut link_in_body = Pose::IDENTITY;
        for j in &chain {
            let origin = self.joint_origin(j)?;
            let child = j.child.link.as_str();
            match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    link_in_body = link_in_body.compose(&origin);
                    let body = bodies.last_mut().unwrap();
                    self.add_link(links[child], &link_in_body, body)?;
                    self.fold_fixed_subtree(child, &link_in_body, &chain, &children, &links, body)?;
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous | urdf_rs::JointType::Prismatic => {
                    joints.push(self.joint(j, link_in_body.compose(&origin))?);
                    link_in_body = Pose::IDENTITY;
                    let mut body = self.new_body(child)?;
                    self.fold_fixed_subtree(child, &Pose::IDENTITY, &chain, &children, &links, &mut body)?;
                    if body.inertial.mass <= 0.0 {
                        return Err(self.err(
                            format!("link '{child}'"),
                            format!("the link moved by joint '{}' has no <inertial> (or mass 0)", j.name),
                            "add <inertial> with <origin>, <mass value> > 0 and <inertia> to the link: inverse dynamics needs mass properties",
                        ));
                    }
                    bodies.push(body);
                }
                _ => {
                    return Err(self.err(
                        format!("joint '{}'", j.name),
                        format!("joint type {:?} is not supported", j.joint_type),
                        "use revolute, continuous, prismatic or fixed joints",
                    ))
                }
            }
        }
        if joints.is_empty() {
            return Err(self.err(
                "<robot>",
                format!("no moving joint between '{root}' and '{tip}'"),
                "check the URDF's joints or choose another --tip",
            ));
        }
        Ok(Robot {
            name: urdf.name.clone(),
            source: self.path.to_path_buf(),
            joints,
            bodies,
            tip_name: tip.to_string(),
            tip_in_last_body: link_in_body,
        })
    }

    fn joint_origin(&self, j: &urdf_rs::Joint) -> Result<Pose, InputError> {
        if !finite_all(&j.origin.xyz.0) || !finite_all(&j.origin.rpy.0) {
            return Err(self.err(
                format!("joint '{}' <origin>", j.name),
                "xyz or rpy is not a finite number",
                "write finite numbers (m, rad)",
            ));
        }
        Ok(pose_of(&j.origin))
    }

    fn joint(&self, j: &urdf_rs::Joint, origin_in_parent: Pose) -> Result<Joint, InputError> {
        let loc_axis = format!("joint '{}' <axis>", j.name);
        let loc_limit = format!("joint '{}' <limit>", j.name);
        let a = Vector3::from(j.axis.xyz.0);
        if !finite_all(&j.axis.xyz.0) || a.norm() < 1e-9 {
            return Err(self.err(
                loc_axis,
                "axis is zero or not finite",
                "write a unit vector, e.g. xyz=\"0 0 1\"",
            ));
        }
        if j.mimic.is_some() {
            return Err(self.err(
                format!("joint '{}' <mimic>", j.name),
                "mimic joints are not supported",
                "remove <mimic>; placement-scan needs independent joints",
            ));
        }
        let l = &j.limit;
        let (kind, mut lower, mut upper) = match j.joint_type {
            urdf_rs::JointType::Prismatic => (JointKind::Prismatic, l.lower, l.upper),
            urdf_rs::JointType::Continuous => (JointKind::Revolute, f64::NEG_INFINITY, f64::INFINITY),
            _ => (JointKind::Revolute, l.lower, l.upper),
        };
        if j.joint_type != urdf_rs::JointType::Continuous {
            if lower.is_nan() || upper.is_nan() {
                return Err(self.err(loc_limit, "lower or upper is NaN", "write finite limits (rad or m)"));
            }
            if lower > upper {
                return Err(self.err(
                    loc_limit,
                    format!("lower limit {lower} is above upper limit {upper}"),
                    "swap or correct lower and upper",
                ));
            }
            if lower == 0.0 && upper == 0.0 {
                return Err(self.err(
                    loc_limit,
                    "the joint has no range (lower = upper = 0, or <limit> is missing)",
                    "give <limit lower=.. upper=.. velocity=.. effort=..> from the datasheet",
                ));
            }
            if !lower.is_finite() {
                lower = f64::NEG_INFINITY;
            }
            if !upper.is_finite() {
                upper = f64::INFINITY;
            }
        }
        if !(l.velocity.is_finite() && l.velocity > 0.0) {
            return Err(self.err(
                format!("joint '{}' <limit velocity>", j.name),
                format!("speed limit {} is not a positive finite number", l.velocity),
                "write the datasheet's maximum axis speed in rad/s (or m/s)",
            ));
        }
        if !(l.effort.is_finite() && l.effort >= 0.0) {
            return Err(self.err(
                format!("joint '{}' <limit effort>", j.name),
                format!("effort {} is not a finite number >= 0", l.effort),
                "write the axis's maximum torque in N·m (or force in N)",
            ));
        }
        Ok(Joint {
            name: j.name.clone(),
            kind,
            origin_in_parent,
            axis: Axis::from_unit(a.normalize()),
            lower,
            upper,
            speed_limit: l.velocity,
            effort_limit: l.effort,
        })
    }

    fn new_body(&self, link: &str) -> Result<Body, InputError> {
        let mut body = Body {
            link_names: Vec::new(),
            inertial: Inertial::ZERO,
            collision: Vec::new(),
        };
        let l = self.urdf.links.iter().find(|l| l.name == link).unwrap();
        self.add_link(l, &Pose::IDENTITY, &mut body)?;
        Ok(body)
    }

    /// Merges every link attached by fixed joints off the chain below `link` into `body`.
    fn fold_fixed_subtree(
        &self,
        link: &str,
        link_in_body: &Pose,
        chain: &[&urdf_rs::Joint],
        children: &HashMap<&str, Vec<&urdf_rs::Joint>>,
        links: &HashMap<&str, &urdf_rs::Link>,
        body: &mut Body,
    ) -> Result<(), InputError> {
        for j in children.get(link).map(|v| v.as_slice()).unwrap_or(&[]) {
            if chain.iter().any(|c| c.name == j.name) {
                continue;
            }
            // Off-chain joints are fixed here (moving ones were rejected before).
            let child_in_body = link_in_body.compose(&self.joint_origin(j)?);
            self.add_link(links[j.child.link.as_str()], &child_in_body, body)?;
            self.fold_fixed_subtree(&j.child.link, &child_in_body, chain, children, links, body)?;
        }
        Ok(())
    }

    fn add_link(&self, l: &urdf_rs::Link, link_in_body: &Pose, body: &mut Body) -> Result<(), InputError> {
        body.link_names.push(l.name.clone());
        let inertial = self.inertial(l)?;
        if inertial.mass > 0.0 {
            body.inertial = body.inertial.combined(&inertial.transformed(link_in_body));
        }
        for (i, c) in l.collision.iter().enumerate() {
            let loc = format!("link '{}' <collision> #{}", l.name, i + 1);
            if !finite_all(&c.origin.xyz.0) || !finite_all(&c.origin.rpy.0) {
                return Err(self.err(loc, "<origin> is not finite", "write finite numbers (m, rad)"));
            }
            let shape = self.shape(&c.geometry, &loc)?;
            body.collision.push(CollisionSpec {
                shape,
                shape_in_body: link_in_body.compose(&pose_of(&c.origin)),
            });
        }
        Ok(())
    }

    fn inertial(&self, l: &urdf_rs::Link) -> Result<Inertial, InputError> {
        let i = &l.inertial;
        let loc = format!("link '{}' <inertial>", l.name);
        let iv = [
            i.inertia.ixx,
            i.inertia.ixy,
            i.inertia.ixz,
            i.inertia.iyy,
            i.inertia.iyz,
            i.inertia.izz,
        ];
        if !finite_all(&iv) || !i.mass.value.is_finite() || !finite_all(&i.origin.xyz.0) || !finite_all(&i.origin.rpy.0)
        {
            return Err(self.err(
                loc,
                "a mass, origin or inertia value is NaN or infinite",
                "write finite numbers (kg, m, kg·m²)",
            ));
        }
        if i.mass.value < 0.0 {
            return Err(self.err(
                loc,
                format!("mass {} kg is negative", i.mass.value),
                "write the link's mass in kg (> 0)",
            ));
        }
        if i.mass.value == 0.0 {
            return Ok(Inertial::ZERO);
        }
        let tensor = Matrix3::new(iv[0], iv[1], iv[2], iv[1], iv[3], iv[4], iv[2], iv[4], iv[5]);
        let eig = nalgebra::SymmetricEigen::new(tensor).eigenvalues;
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        let tol = 1e-9 * (a.abs() + b.abs() + c.abs()).max(1e-12);
        if a <= 0.0 || b <= 0.0 || c <= 0.0 || a + b < c - tol || a + c < b - tol || b + c < a - tol {
            return Err(self.err(
                loc,
                format!(
                    "the inertia tensor is not physical: principal moments {a:.6e}, {b:.6e}, {c:.6e} kg·m² must be positive and satisfy the triangle inequality"
                ),
                "check ixx..izz (about the centre of mass, in the <inertial> <origin> frame)",
            ));
        }
        let frame = pose_of(&i.origin);
        Ok(Inertial {
            mass: i.mass.value,
            com: frame.translation,
            inertia_com: frame.rotation * tensor * frame.rotation.transpose(),
        })
    }

    fn shape(&self, g: &urdf_rs::Geometry, loc: &str) -> Result<ShapeSpec, InputError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let bad = |what: &str| {
            Err(self.err(
                loc,
                format!("{what} must be positive finite numbers (m)"),
                "fix the geometry's dimensions",
            ))
        };
        Ok(match g {
            urdf_rs::Geometry::Box { size } => {
                if !size.0.iter().all(|&v| positive(v)) {
                    return bad("<box size>");
                }
                ShapeSpec::Box {
                    size: Vector3::from(size.0),
                }
            }
            urdf_rs::Geometry::Cylinder { radius, length } => {
                if !positive(*radius) || !positive(*length) {
                    return bad("<cylinder radius, length>");
                }
                ShapeSpec::Cylinder {
                    radius: *radius,
                    length: *length,
                }
            }
            urdf_rs::Geometry::Capsule { radius, length } => {
                if !(positive(*radius) && length.is_finite() && *length >= 0.0) {
                    return bad("<capsule radius, length>");
                }
                ShapeSpec::Capsule {
                    radius: *radius,
                    length: *length,
                }
            }
            urdf_rs::Geometry::Sphere { radius } => {
                if !positive(*radius) {
                    return bad("<sphere radius>");
                }
                ShapeSpec::Sphere { radius: *radius }
            }
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let scale = scale.as_ref().map(|s| s.0).unwrap_or([1.0; 3]);
                if !scale.iter().all(|&v| positive(v)) {
                    return bad("<mesh scale>");
                }
                ShapeSpec::Mesh {
                    path: self.resolve_mesh(filename, loc)?,
                    scale: Vector3::from(scale),
                }
            }
        })
    }

    fn resolve_mesh(&self, filename: &str, loc: &str) -> Result<PathBuf, InputError> {
        let base = self.path.parent().unwrap_or(Path::new("."));
        let candidates: Vec<PathBuf> = if let Some(rest) = filename.strip_prefix("package://") {
            let (pkg, sub) = rest.split_once('/').unwrap_or((rest, ""));
            let mut dirs = self.options.package_paths.clone();
            if let Some(env) = std::env::var_os("ROS_PACKAGE_PATH") {
                dirs.extend(std::env::split_paths(&env));
            }
            let mut c = Vec::new();
            for d in dirs {
                c.push(d.join(pkg).join(sub));
                if d.file_name().map(|n| n == pkg).unwrap_or(false) {
                    c.push(d.join(sub));
                }
            }
            c
        } else {
            let p = Path::new(filename.strip_prefix("file://").unwrap_or(filename));
            vec![if p.is_absolute() { p.to_path_buf() } else { base.join(p) }]
        };
        candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| {
            let tried: Vec<String> = candidates.iter().map(|p| p.display().to_string()).collect();
            self.err(
                format!("{loc} <mesh filename=\"{filename}\">"),
                if tried.is_empty() {
                    "mesh file not found (no package search path given)".to_string()
                } else {
                    format!("mesh file not found (tried {})", tried.join(", "))
                },
                "fix the path (relative paths are relative to the URDF) or pass --package-path DIR for package:// paths",
            )
        })
    }
}
