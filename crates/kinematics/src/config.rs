//! Arm configurations of a 6-axis OPW arm, in the spirit of ABB's confdata.

use std::fmt;
use std::str::FromStr;

/// Wrist centre in front of axis 1 (the arm reaches forward) or behind it (over the shoulder).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Shoulder {
    Front,
    Back,
}

/// Elbow above (up) or below (down) the line from axis 2 to the wrist centre.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Elbow {
    Up,
    Down,
}

/// OPW t5 >= 0 (no flip) or < 0 (flip).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Wrist {
    NoFlip,
    Flip,
}

/// One of the (up to) eight arm configurations, written `front-up-noflip` and so on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Config {
    pub shoulder: Shoulder,
    pub elbow: Elbow,
    pub wrist: Wrist,
}

impl Config {
    /// The usual working configuration of a floor-mounted arm.
    pub const DEFAULT: Config = Config {
        shoulder: Shoulder::Front,
        elbow: Elbow::Up,
        wrist: Wrist::NoFlip,
    };

    /// 0..8: shoulder * 4 + elbow * 2 + wrist (front, up, noflip = 0).
    pub fn index(&self) -> usize {
        (self.shoulder as usize) * 4 + (self.elbow as usize) * 2 + self.wrist as usize
    }

    pub fn from_index(i: usize) -> Config {
        Config {
            shoulder: if i & 4 == 0 { Shoulder::Front } else { Shoulder::Back },
            elbow: if i & 2 == 0 { Elbow::Up } else { Elbow::Down },
            wrist: if i & 1 == 0 { Wrist::NoFlip } else { Wrist::Flip },
        }
    }

    pub fn all() -> impl Iterator<Item = Config> {
        (0..8).map(Config::from_index)
    }
}

impl fmt::Display for Config {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self.shoulder {
            Shoulder::Front => "front",
            Shoulder::Back => "back",
        };
        let e = match self.elbow {
            Elbow::Up => "up",
            Elbow::Down => "down",
        };
        let w = match self.wrist {
            Wrist::NoFlip => "noflip",
            Wrist::Flip => "flip",
        };
        write!(f, "{s}-{e}-{w}")
    }
}

impl FromStr for Config {
    type Err = String;
    fn from_str(s: &str) -> Result<Config, String> {
        Config::all()
            .find(|c| c.to_string() == s)
            .ok_or_else(|| format!("unknown configuration '{s}': use shoulder-elbow-wrist, e.g. front-up-noflip (front|back, up|down, noflip|flip)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn index_and_label_round_trip() {
        for i in 0..8 {
            let c = Config::from_index(i);
            assert_eq!(c.index(), i);
            assert_eq!(c.to_string().parse::<Config>().unwrap(), c);
        }
        assert_eq!(Config::DEFAULT.to_string(), "front-up-noflip");
        assert!("front-sideways-noflip".parse::<Config>().is_err());
    }
}
