//! The column layout shared by every time-series output (`energy`, `trace`, best/worst traces).

use crate::energy::SampleOutput;

/// `t, q1..qN, qd1..qdN, qdd1..qdN, tau1..tauN, tau_motor1..tau_motorN, p1..pN, p_total, energy`
/// (SI: s, rad, rad/s, rad/s², N·m, N·m, W, W, J).
pub fn energy_columns(dof: usize, with_time: bool) -> Vec<String> {
    let mut h = Vec::new();
    if with_time {
        h.push("t".to_string());
    }
    for p in ["q", "qd", "qdd", "tau", "tau_motor", "p"] {
        h.extend((1..=dof).map(|i| format!("{p}{i}")));
    }
    h.push("p_total".into());
    h.push("energy".into());
    h
}

/// Appends the values of [`energy_columns`] (without `t`) for one sample, formatted to read back
/// exactly (Rust's shortest round-trip form).
pub fn push_energy_fields(q: &[f64], qd: &[f64], qdd: &[f64], out: &SampleOutput, fields: &mut Vec<String>) {
    for v in q
        .iter()
        .chain(qd)
        .chain(qdd)
        .chain(&out.tau)
        .chain(&out.tau_motor)
        .chain(&out.p_axis)
    {
        fields.push(format!("{v}"));
    }
    fields.push(format!("{}", out.p_total));
    fields.push(format!("{}", out.energy));
}
