//! The column layout shared by every time-series output (`energy`, `trace`, best/worst traces),
//! and the streaming writer of a joint trajectory's energy time series.

use crate::drive::PowerModel;
use crate::energy::{EnergySummary, EnergyWorkspace, JointTrajectory, SampleOutput};
use crate::rnea::DynamicsModel;
use crate::DynamicsError;
use std::io::Write;

/// `t, q1..qN, qd1..qdN, qdd1..qdN, tau1..tauN, tau_motor1..tau_motorN, p1..pN, p_total, energy`
/// (SI: s, rad, rad/s, rad/s², N·m, N·m, W, W, J). Without drive data (`power.has_drives()`
/// false) the power and energy are rigid-body mechanical only and the columns say so:
/// `p_mech1..p_mechN, p_mech_total, energy_mech`.
pub fn energy_columns(dof: usize, with_time: bool, power: &PowerModel) -> Vec<String> {
    let mech = if power.has_drives() { "" } else { "_mech" };
    let mut h = Vec::new();
    if with_time {
        h.push("t".to_string());
    }
    for p in ["q", "qd", "qdd", "tau", "tau_motor"] {
        h.extend((1..=dof).map(|i| format!("{p}{i}")));
    }
    h.extend((1..=dof).map(|i| format!("p{mech}{i}")));
    h.push(format!("p{mech}_total"));
    h.push(format!("energy{mech}"));
    h
}

/// Writes the values of [`energy_columns`] (without `t`) for one sample to `w`, formatted to read
/// back exactly (Rust's shortest round-trip form), without building strings per row.
pub fn write_energy_fields<W: Write>(
    w: &mut csv::Writer<W>,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    out: &SampleOutput,
) -> csv::Result<()> {
    let mut buf = String::new();
    let values = q
        .iter()
        .chain(qd)
        .chain(qdd)
        .chain(&out.tau)
        .chain(&out.tau_motor)
        .chain(&out.p_axis)
        .chain([&out.p_total, &out.energy]);
    for v in values {
        use std::fmt::Write as _;
        buf.clear();
        let _ = write!(buf, "{v}");
        w.write_field(&buf)?;
    }
    Ok(())
}

/// Simulates `traj` and streams its time series (header [`energy_columns`] with `t`) to `w`,
/// one row per sample as it is computed: memory stays constant whatever the log's length.
/// Stops at the first non-finite value ([`DynamicsError::NonFinite`]) or write error
/// ([`DynamicsError::Io`]); the caller discards the partial output (write through
/// `ps_model::io::write_atomically`).
pub fn write_energy_csv<W: Write>(
    w: W,
    model: &DynamicsModel,
    power: &PowerModel,
    traj: &JointTrajectory,
) -> Result<EnergySummary, DynamicsError> {
    traj.check_shape(model.dof())?;
    let mut csv = csv::Writer::from_writer(w);
    csv.write_record(energy_columns(traj.dof, true, power))
        .map_err(csv_io)?;
    let mut ws = EnergyWorkspace::new(model);
    for k in 0..traj.len() {
        let (q, qd, qdd) = traj.sample(k);
        ws.push(model, power, traj.t[k], q, qd, qdd);
        if let Some(e) = ws.failure() {
            return Err(e);
        }
        csv.write_field(format!("{}", traj.t[k])).map_err(csv_io)?;
        write_energy_fields(&mut csv, q, qd, qdd, &ws.out).map_err(csv_io)?;
        csv.write_record(None::<&[u8]>).map_err(csv_io)?;
    }
    csv.flush()?;
    ws.summary(power)
}

fn csv_io(e: csv::Error) -> DynamicsError {
    DynamicsError::Io(e.into())
}
