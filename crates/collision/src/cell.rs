//! The cell around the robot: a floor and fixed obstacles, from a TOML file in the robot base
//! frame.
//!
//! ```toml
//! name = "example cell"
//! floor = true          # default true: a floor plane at floor_z_m (default 0) of the base frame
//! [[obstacle]]
//! name = "table"
//! shape = "box"         # box | cylinder | sphere | capsule | mesh
//! size_m = [0.8, 1.2, 0.05]
//! xyz_m = [1.0, 0.0, 0.40]
//! rpy_deg = [0.0, 0.0, 0.0]
//! ```

use ps_model::error::{parse_toml, read_text};
use ps_model::{CollisionSpec, InputError, ShapeToml};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One obstacle, placed in the robot base frame.
#[derive(Clone, Debug)]
pub struct CellObstacle {
    pub name: String,
    pub spec: CollisionSpec,
}

/// Floor and obstacles.
#[derive(Clone, Debug)]
pub struct Cell {
    pub name: String,
    pub source: PathBuf,
    /// Floor height (m, base frame), or None for no floor.
    pub floor_z: Option<f64>,
    pub obstacles: Vec<CellObstacle>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CellToml {
    name: String,
    #[serde(default = "yes")]
    floor: bool,
    #[serde(default)]
    floor_z_m: f64,
    #[serde(default)]
    obstacle: Vec<ShapeToml>,
}

fn yes() -> bool {
    true
}

impl Cell {
    /// The default cell: the floor at z = 0, nothing else.
    pub fn floor_only() -> Cell {
        Cell {
            name: "floor at z = 0".into(),
            source: PathBuf::from("(default cell)"),
            floor_z: Some(0.0),
            obstacles: Vec::new(),
        }
    }

    /// No floor, no obstacles (self-collision only).
    pub fn empty() -> Cell {
        Cell {
            name: "empty".into(),
            source: PathBuf::from("(empty cell)"),
            floor_z: None,
            obstacles: Vec::new(),
        }
    }

    pub fn load(path: &Path) -> Result<Cell, InputError> {
        let text = read_text(path, "the cell file")?;
        let t: CellToml = parse_toml(path, &text, "cell file")?;
        if !t.floor_z_m.is_finite() {
            return Err(InputError::new(
                path,
                "floor_z_m",
                "not finite",
                "write the floor height in metres",
            ));
        }
        let mut obstacles = Vec::new();
        for (k, o) in t.obstacle.iter().enumerate() {
            let loc = format!("obstacle[{k}]");
            let name = o.name.clone().unwrap_or_else(|| format!("obstacle_{k}"));
            if obstacles.iter().any(|x: &CellObstacle| x.name == name) || name == "floor" {
                return Err(InputError::new(
                    path,
                    format!("{loc}.name"),
                    format!("name '{name}' is used twice (or is 'floor')"),
                    "give every obstacle a unique name",
                ));
            }
            obstacles.push(CellObstacle {
                name,
                spec: o.to_spec(path, &loc)?,
            });
        }
        Ok(Cell {
            name: t.name,
            source: path.to_path_buf(),
            floor_z: t.floor.then_some(t.floor_z_m),
            obstacles,
        })
    }
}
