//! The set-up the collision crate's tests share: the repository, the bundled IRB 1600 with its
//! allowed pairs and the bundled tool, and a table in its reach.
// Each test file uses its own part of these.
#![allow(dead_code)]

use ps_collision::cell::CellObstacle;
use ps_collision::{allowed_pairs_path, load_allowed_pairs, Cell, CollisionModel};
use ps_model::{load_urdf, Robot, ShapeToml, Tool, UrdfOptions};
use std::path::{Path, PathBuf};

/// The clearance (m) of the models below and of their allowed-pair files.
pub const CLEARANCE_M: f64 = 0.005;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn bundled_urdf() -> PathBuf {
    repo().join("robots/irb1600/irb1600_10_12.urdf")
}

/// The bundled IRB 1600.
pub fn robot() -> Robot {
    load_urdf(&bundled_urdf(), &UrdfOptions::default()).unwrap()
}

/// The bundled robot's collision model with the bundled tool in `cell`.
pub fn model(robot: &Robot, cell: &Cell) -> CollisionModel {
    let acm = load_allowed_pairs(&allowed_pairs_path(&bundled_urdf()), robot, CLEARANCE_M).unwrap();
    CollisionModel::new(robot, Some(&Tool::bundled_default()), cell, &acm, CLEARANCE_M).unwrap()
}

/// A table-top box in the arm's reach (base frame), its top 0.96..1.0 m high.
pub fn table() -> CellObstacle {
    let shape = ShapeToml {
        name: Some("table".into()),
        shape: "box".into(),
        size_m: Some([0.5, 0.6, 0.04]),
        radius_m: None,
        length_m: None,
        mesh: None,
        scale: None,
        xyz_m: [0.7, 0.0, 0.98],
        rpy_deg: [0.0; 3],
    };
    CellObstacle {
        name: "table".into(),
        spec: shape.to_spec(Path::new("cell.toml"), "obstacle[0]").unwrap(),
    }
}
