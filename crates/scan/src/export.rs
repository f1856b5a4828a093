//! The CSV layouts of the scan's outputs (`placements.csv`, `heatmap.csv`, traces) and the
//! streaming trace writer. Numbers are written in Rust's shortest round-trip form, so they read
//! back exactly.

use crate::run::ScanRow;
use crate::scenario::{Rejection, Scenario, Verdict};
use ps_dynamics::export::{energy_columns, write_energy_fields};
use ps_dynamics::EnergySummary;
use ps_kinematics::Config;
use ps_model::io::write_atomically;
use ps_model::{InputError, Pose};
use std::io::Write;
use std::path::Path;

/// The name of the energy columns: `energy` with the drive model, `energy_mech` when the
/// energies are rigid-body mechanical work only, so that no one reads one as the other.
pub fn energy_prefix(has_drives: bool) -> &'static str {
    if has_drives {
        "energy"
    } else {
        "energy_mech"
    }
}

/// Header of `placements.csv`.
pub fn placements_header(dof: usize, has_drives: bool) -> Vec<String> {
    let e = energy_prefix(has_drives);
    let mut h: Vec<String> = ["index", "x", "y", "z", "yaw_deg", "speed", "status", "detail", "config"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    h.push(format!("{e}_j"));
    h.extend((1..=dof).map(|i| format!("{e}_axis{i}_j")));
    h.extend(PLACEMENT_TAIL.iter().map(|s| s.to_string()));
    h
}

/// The columns of `placements.csv` after the per-axis energies.
const PLACEMENT_TAIL: [&str; 8] = [
    "peak_power_w",
    "mean_power_w",
    "cycle_time_s",
    "standby_energy_j",
    "wall_energy_j",
    "min_abs_q5_deg",
    "joint_speed_util",
    "torque_util",
];

/// The fields of one `placements.csv` row (`speed_label` of the row's scenario).
pub fn placement_fields(r: &ScanRow, speed_label: &str, dof: usize) -> Vec<String> {
    let mut fields = Vec::new();
    placement_fields_into(&mut fields, r, speed_label, dof);
    fields
}

/// [`placement_fields`] written into `fields`, reusing its strings: a scan writes a row per
/// candidate, and a row re-written in place costs no allocation once the first rows have sized
/// the strings.
pub fn placement_fields_into(fields: &mut Vec<String>, r: &ScanRow, speed_label: &str, dof: usize) {
    let c = &r.candidate;
    let mut f = ReusedFields::new(fields);
    f.push(c.index);
    f.push(c.position.x);
    f.push(c.position.y);
    f.push(c.position.z);
    f.push(c.yaw_rad.to_degrees());
    f.push_text(&[speed_label]);
    match &r.verdict {
        Verdict::Feasible(v) => {
            f.push_text(&["feasible"]);
            f.push_text(&[]);
            f.push(v.config);
            f.push(v.energy_j);
            for e in &v.energy_axis_j {
                f.push(e);
            }
            f.push(v.peak_power_w);
            f.push(v.mean_power_w);
            f.push(v.cycle_time_s);
            f.push(v.standby_energy_j);
            f.push(v.wall_energy_j());
            f.push_optional(v.utilisation.min_abs_q5_deg);
            f.push(v.utilisation.joint_speed);
            f.push_optional(v.utilisation.torque);
        }
        Verdict::Rejected(rj) => {
            f.push_text(&[rj.code]);
            f.push_text(&[rj.stage.name(), " check: ", &rj.detail]);
            for _ in 0..2 + dof + PLACEMENT_TAIL.len() {
                f.push_text(&[]);
            }
        }
    }
    f.finish();
}

/// The fields of a CSV row written in place: field `k` of the row overwrites the `k`-th string
/// of the vector (cleared, its capacity kept); [`ReusedFields::finish`] drops the strings of a
/// longer previous row.
struct ReusedFields<'a> {
    fields: &'a mut Vec<String>,
    used: usize,
}

impl<'a> ReusedFields<'a> {
    fn new(fields: &'a mut Vec<String>) -> Self {
        ReusedFields { fields, used: 0 }
    }

    /// The next field's string, cleared.
    fn next_field(&mut self) -> &mut String {
        if self.used == self.fields.len() {
            self.fields.push(String::new());
        }
        let field = &mut self.fields[self.used];
        field.clear();
        self.used += 1;
        field
    }

    /// The next field: `value` as `format!("{value}")` writes it.
    fn push(&mut self, value: impl std::fmt::Display) {
        use std::fmt::Write as _;
        // Writing into a String cannot fail.
        let _ = write!(self.next_field(), "{value}");
    }

    /// The next field: the concatenated `parts` (text copied as is, without the formatting
    /// machinery: a scan writes hundreds of thousands of rejected rows, most fields empty).
    fn push_text(&mut self, parts: &[&str]) {
        let field = self.next_field();
        for part in parts {
            field.push_str(part);
        }
    }

    /// The value, or an empty field for `None`.
    fn push_optional(&mut self, value: Option<f64>) {
        match value {
            Some(v) => self.push(v),
            None => self.push_text(&[]),
        }
    }

    fn finish(self) {
        self.fields.truncate(self.used);
    }
}

/// Header of `heatmap.csv`.
pub fn heatmap_header(has_drives: bool) -> Vec<String> {
    let e = energy_prefix(has_drives);
    ["x", "y", "z", "yaw_deg", "speed"]
        .iter()
        .map(|s| s.to_string())
        .chain([format!("{e}_j"), format!("{e}_rel")])
        .collect()
}

/// What the uncertainty study says of one placement of the heat map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HeatmapRobustness {
    /// No study ran: no columns.
    NoStudy,
    /// Re-evaluated: mean energy (J) and share of the parameter sets in which it is near the best.
    Evaluated { energy_mean_j: f64, p_near_best: f64 },
    /// Not re-evaluated, and the stopping rule held: counted never near the best (`p_near_best` 0).
    CertifiedFar,
    /// Not re-evaluated, and the stopping rule did not hold: unknown.
    Unknown,
}

/// The fields of one `heatmap.csv` row (header [`heatmap_header`], plus `energy_mean_j,
/// p_near_best` after a study): a feasible placement and the best energy of its speed.
pub fn heatmap_fields(
    fields: &mut Vec<String>,
    position: [f64; 3],
    yaw_rad: f64,
    speed_label: &str,
    energy_j: f64,
    best_energy_j: f64,
    robustness: HeatmapRobustness,
) {
    let mut f = ReusedFields::new(fields);
    f.push(position[0]);
    f.push(position[1]);
    f.push(position[2]);
    f.push(yaw_rad.to_degrees());
    f.push_text(&[speed_label]);
    f.push(energy_j);
    f.push(energy_j / best_energy_j);
    match robustness {
        HeatmapRobustness::NoStudy => {}
        HeatmapRobustness::Evaluated {
            energy_mean_j,
            p_near_best,
        } => {
            f.push(energy_mean_j);
            f.push(p_near_best);
        }
        HeatmapRobustness::CertifiedFar => {
            f.push_text(&[]);
            f.push_text(&["0"]);
        }
        HeatmapRobustness::Unknown => {
            f.push_text(&[]);
            f.push_text(&[]);
        }
    }
    f.finish();
}

/// The csv crate's default writer (`,` between fields, `"` around a field that needs it, quotes
/// doubled inside, `\n` after the record): asked which fields need quotes, so that the rule is
/// csv_core's, not restated here.
static CSV_DEFAULT_WRITER: std::sync::LazyLock<csv_core::Writer> = std::sync::LazyLock::new(csv_core::Writer::new);

/// Writes `fields` to `w` as one CSV record: the bytes of the `csv` crate's default writer (fields
/// quoted where csv_core says they must be, `""` for a record with no bytes, `\n` at the end).
/// A `csv::Writer` per record allocated an 8 KiB buffer and flushed `w` every time, a system call
/// per row of a scan, and csv_core's state machine per field cost more than the row's numbers; a
/// plain field goes to `w` as it is. `w` should buffer (every caller writes into a `BufWriter` or
/// memory, and flushes it when done): a record is several small writes.
pub fn write_record(w: &mut impl Write, fields: &[String]) -> std::io::Result<()> {
    let mut record_bytes = 0;
    for (k, field) in fields.iter().enumerate() {
        if k > 0 {
            w.write_all(b",")?;
        }
        let bytes = field.as_bytes();
        record_bytes += bytes.len();
        if CSV_DEFAULT_WRITER.should_quote(bytes) {
            w.write_all(b"\"")?;
            for (j, piece) in bytes.split(|&b| b == b'"').enumerate() {
                if j > 0 {
                    w.write_all(b"\"\"")?;
                }
                w.write_all(piece)?;
            }
            w.write_all(b"\"")?;
        } else {
            w.write_all(bytes)?;
        }
    }
    // A record of no bytes (no field, or one empty field) would read back as no record at all.
    if fields.len() <= 1 && record_bytes == 0 {
        w.write_all(b"\"\"")?;
    }
    w.write_all(b"\n")
}

/// Header of trace files: `t, x, y, z` (TCP in base, m), `v_tcp` (m/s), then the energy columns.
pub fn trace_columns(dof: usize, power: &ps_dynamics::PowerModel) -> Vec<String> {
    let mut h: Vec<String> = ["t", "x", "y", "z", "v_tcp"].iter().map(|s| s.to_string()).collect();
    h.extend(energy_columns(dof, false, power));
    h
}

/// Why a trace could not be written.
#[derive(Debug)]
pub enum TraceError {
    /// The placement is infeasible.
    Infeasible(Rejection),
    /// The output could not be written.
    Output(InputError),
    /// The motion options do not fit (changed since the scenario was built).
    Motion(ps_motion::MotionError),
}

/// Checks and simulates one placement in `config` and streams its time series to `path` (written
/// atomically: the file appears whole or not at all), row by row as it is computed.
pub fn write_trace(scenario: &Scenario, config: Config, wobj: &Pose, path: &Path) -> Result<EnergySummary, TraceError> {
    let planner = scenario.planner(config).map_err(TraceError::Motion)?;
    let mut ws = scenario.workspace();
    scenario
        .check(&planner, wobj, &mut ws)
        .map_err(TraceError::Infeasible)?;
    // The final timing (within the motors' torque) before the rows are streamed.
    scenario.settle(config, wobj, &mut ws).map_err(TraceError::Infeasible)?;
    let mut summary = None;
    let mut failure = None;
    let written = write_atomically(path, |w| {
        let mut c = csv::Writer::from_writer(w);
        c.write_record(trace_columns(scenario.setup.robot.dof(), &scenario.power))?;
        let mut failed: Option<std::io::Error> = None;
        let s = scenario.energy(&mut ws, |k, m, out| {
            if failed.is_some() {
                return;
            }
            let (q, qd, qdd) = m.sample(k);
            let tcp = match scenario.chain.tip_pose(q) {
                Ok(flange) => flange.compose(&scenario.tcp_in_flange).translation,
                Err(e) => {
                    failed = Some(std::io::Error::other(e.to_string()));
                    return;
                }
            };
            let row = [m.t[k], tcp.x, tcp.y, tcp.z, m.sd[k]]
                .iter()
                .try_for_each(|v| c.write_field(format!("{v}")))
                .and_then(|()| write_energy_fields(&mut c, q, qd, qdd, out))
                .and_then(|()| c.write_record(None::<&[u8]>));
            if let Err(e) = row {
                failed = Some(e.into());
            }
        });
        if let Some(e) = failed {
            return Err(e);
        }
        // A non-finite result is never written as one: the file is not put in place.
        match s.map_err(|e| Rejection::energy_failure(&e)) {
            Ok(s) => summary = Some(s),
            Err(r) => {
                failure = Some(r);
                return Err(std::io::Error::other("the placement is infeasible"));
            }
        }
        c.flush()?;
        Ok(())
    });
    if let Some(r) = failure {
        return Err(TraceError::Infeasible(r));
    }
    written.map_err(TraceError::Output)?;
    summary.ok_or_else(|| TraceError::Output(InputError::new(path, "", "nothing was simulated", "")))
}

/// Writes a header and rows atomically.
pub fn write_csv(path: &Path, header: &[String], rows: &[Vec<String>]) -> Result<(), InputError> {
    write_atomically(path, |w| {
        let mut c = csv::Writer::from_writer(w);
        c.write_record(header)?;
        for r in rows {
            c.write_record(r)?;
        }
        c.flush()
    })
}

#[cfg(test)]
mod tests {
    use super::{heatmap_fields, write_record, HeatmapRobustness};

    /// Rows written in place into one reused vector ([`super::ReusedFields`]) are the rows
    /// written into a fresh one, whatever the previous row's length and contents.
    #[test]
    fn a_reused_row_holds_what_a_fresh_row_holds() {
        let rows = [
            (
                [0.1, -0.82, 0.54],
                0.3,
                513.4034497960537,
                HeatmapRobustness::Evaluated {
                    energy_mean_j: 520.25,
                    p_near_best: 0.125,
                },
            ),
            ([-1.5e-7, 2.0, 1e21], -1.0, 1e-300, HeatmapRobustness::NoStudy),
            ([0.0, -0.0, 3.0], 0.0, 866.0, HeatmapRobustness::CertifiedFar),
            ([12345.678, 0.5, -0.25], 1.5, 700.5, HeatmapRobustness::Unknown),
            ([0.2, 0.2, 0.2], 0.1, 513.5, HeatmapRobustness::NoStudy),
        ];
        let mut reused = Vec::new();
        for (position, yaw, energy, robust) in rows {
            let mut fresh = Vec::new();
            heatmap_fields(&mut fresh, position, yaw, "v1000", energy, 513.0, robust);
            heatmap_fields(&mut reused, position, yaw, "v1000", energy, 513.0, robust);
            assert_eq!(reused, fresh);
            assert_eq!(fresh[0], format!("{}", position[0]));
            assert_eq!(fresh[6], format!("{}", energy / 513.0));
        }
    }

    /// The bytes of a `csv::Writer` with default settings for one record: the reference.
    fn csv_crate_bytes(fields: &[String]) -> Vec<u8> {
        let mut c = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        c.write_record(fields).unwrap();
        c.into_inner().unwrap()
    }

    /// `write_record` writes what the csv crate writes: plain and quoted fields, quotes doubled,
    /// line breaks, an empty record and a lone empty field (both `""`), non-ASCII text, and
    /// records longer than the stack stage (several writes).
    #[test]
    fn write_record_matches_the_csv_crate_byte_for_byte() {
        let long = "x,\"y\"\n".repeat(700);
        let cases: Vec<Vec<String>> = vec![
            vec![],
            vec![String::new()],
            vec![String::new(), String::new()],
            vec!["1".into(), "-0.25".into(), "1e-7".into(), "v1000".into()],
            vec![
                "a,b".into(),
                "say \"hi\"".into(),
                "two\nlines".into(),
                "cr\rhere".into(),
            ],
            vec!["full check: axis 2 speed 181.00 deg/s above limit 180.00 deg/s".into()],
            vec!["µ, °, ü".into(), " padded ".into(), "#".into()],
            vec![long.clone(), "tail".into(), long],
            (0..300).map(|k| format!("{}", k as f64 * 0.1)).collect(),
        ];
        for fields in &cases {
            let mut ours = Vec::new();
            write_record(&mut ours, fields).unwrap();
            assert_eq!(
                String::from_utf8_lossy(&ours),
                String::from_utf8_lossy(&csv_crate_bytes(fields)),
                "{fields:?}"
            );
        }
        // Records append: two calls give the two records in order.
        let mut both = Vec::new();
        write_record(&mut both, &cases[3]).unwrap();
        write_record(&mut both, &cases[4]).unwrap();
        let mut expected = csv_crate_bytes(&cases[3]);
        expected.extend(csv_crate_bytes(&cases[4]));
        assert_eq!(both, expected);
    }

    /// Random records over an alphabet of the bytes that matter to CSV (delimiter, quote, line
    /// breaks, spaces, multi-byte text) and field counts from 0 to 40, lengths from 0 to 1,500
    /// bytes (past the stack stage): the same bytes as the csv crate, every time.
    #[test]
    fn write_record_matches_the_csv_crate_on_random_records() {
        use rand::{rngs::SmallRng, Rng, SeedableRng};
        const ALPHABET: [&str; 9] = ["a", "7", ",", "\"", "\n", "\r", " ", "µ", "-0.25"];
        let mut rng = SmallRng::seed_from_u64(14);
        for _ in 0..3_000 {
            let n_fields = rng.random_range(0..=40);
            let fields: Vec<String> = (0..n_fields)
                .map(|_| {
                    let len = if rng.random_bool(0.02) {
                        rng.random_range(0..1_500)
                    } else {
                        rng.random_range(0..6)
                    };
                    (0..len)
                        .map(|_| ALPHABET[rng.random_range(0..ALPHABET.len())])
                        .collect()
                })
                .collect();
            let mut ours = Vec::new();
            write_record(&mut ours, &fields).unwrap();
            assert_eq!(ours, csv_crate_bytes(&fields), "{fields:?}");
        }
    }
}
