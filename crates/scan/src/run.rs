//! The scan: every grid point (times every yaw and speed) through the pipeline, in parallel,
//! streamed in chunks, with results identical for any thread count.
//!
//! Determinism: candidates are generated in a fixed order and evaluated independently (each on
//! its thread's own scratch), chunk results are collected in candidate order, and everything
//! handed to the sink is a function of the candidate alone. Memory: only the current chunk is
//! held; rows go to the [`RowSink`] as they are decided.

use crate::error::ScanError;
use crate::job::ScanJob;
use crate::report::{
    BoundsRecord, CapsuleRecord, Counts, JerkRecord, PlacementRecord, RejectionCount, ScanReport, Settings,
    SpeedResult, StageCount, Throughput, Times,
};
use crate::scenario::{Feasible, Rejection, Scenario, Stage, Verdict, Workspace};
use nalgebra::Vector3;
use ps_model::Pose;
use ps_motion::MotionPlanner;
use rayon::prelude::*;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Grid points tested against the capsule between two looks at the cancel flag.
const CANCEL_CHECK_POINTS: u64 = 1 << 16;

/// Chunks queued in the pool at once: one being delivered to the sink while the next is
/// evaluated, and one more so that a chunk's tail finds work for the idle workers.
const CHUNKS_IN_FLIGHT: usize = 3;

/// One candidate placement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Stable index: (grid index * yaws + yaw index) * speeds + speed index.
    pub index: u64,
    /// Work-object origin in the base frame (m).
    pub position: Vector3<f64>,
    pub yaw_rad: f64,
    /// Index into the scene's scenarios (one per programmed speed).
    pub speed_index: usize,
}

/// A candidate and its verdict.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanRow {
    pub candidate: Candidate,
    pub verdict: Verdict,
}

/// Where the rows of a scan go as they are decided, in candidate order.
pub trait RowSink {
    /// Called once before the first row with the number of rows to come (the candidates that
    /// passed the capsule), so that a sink can refuse a job too large for it.
    fn begin(&mut self, rows_to_come: u64) -> Result<(), ScanError> {
        let _ = rows_to_come;
        Ok(())
    }
    /// One evaluated candidate (feasible or rejected after the capsule).
    fn row(&mut self, row: &ScanRow) -> Result<(), ScanError>;
    /// The encoder of this sink's rows, asked once before the first chunk (after
    /// [`RowSink::begin`], or without it when the scan resumes); `None` (the default) when the
    /// sink takes its rows through [`RowSink::row`] only.
    fn row_encoder(&self) -> Option<std::sync::Arc<dyn RowEncoder>> {
        None
    }
    /// One evaluated candidate with the bytes the [`RowSink::row_encoder`] made of it; the
    /// default ignores them and calls [`RowSink::row`].
    fn encoded_row(&mut self, row: &ScanRow, encoded: &[u8]) -> Result<(), ScanError> {
        let _ = encoded;
        self.row(row)
    }
    /// Whether the sink saves checkpoints: then [`RowSink::checkpoint`] is called after every
    /// chunk.
    fn checkpoints(&self) -> bool {
        false
    }
    /// After every chunk's rows: the scan's state so far, which [`run_from`] continues from.
    fn checkpoint(&mut self, state: &RunState) -> Result<(), ScanError> {
        let _ = state;
        Ok(())
    }
}

/// Makes a sink's bytes of its rows (their CSV records, say) on the worker threads, a chunk's rows
/// in batches on every worker as soon as the chunk is evaluated: the one thread that hands the
/// rows to the sink in candidate order then only copies bytes, and does not hold the workers up
/// where the grid's rows are decided faster than one thread formats them.
pub trait RowEncoder: Send + Sync {
    /// Appends the bytes of each row of `rows` to `out` and, per row, the end of its bytes in
    /// `out` to `ends` (no bytes for `None`, a candidate skipped because the scan stopped).
    fn encode(&self, rows: &mut dyn Iterator<Item = Option<&ScanRow>>, out: &mut Vec<u8>, ends: &mut Vec<usize>);
}

/// Rows one task of the pool encodes: a chunk's 4,096 rows go to every worker.
const ENCODE_ROWS_PER_TASK: usize = 256;

/// A chunk's results in candidate order (`None` for candidates skipped after a stop) and, with
/// an encoder, the bytes of every row: row `k`'s are `encoded[ends[k - 1]..ends[k]]`, or why the
/// encoder's ends do not say that.
struct ChunkResults {
    timed: Vec<Option<Timed>>,
    encoded: Option<Result<EncodedRows, String>>,
}

/// The bytes of a chunk's rows and each row's end in them.
type EncodedRows = (Vec<u8>, Vec<usize>);

impl ChunkResults {
    /// Evaluated rows, encoded in batches in the pool.
    fn encode(timed: Vec<Option<Timed>>, encoder: Option<&dyn RowEncoder>) -> ChunkResults {
        let encoded = encoder.map(|encoder| {
            let batches: Vec<(Vec<u8>, Vec<usize>)> = timed
                .par_chunks(ENCODE_ROWS_PER_TASK)
                .map(|batch| {
                    let (mut out, mut ends) = (Vec::new(), Vec::with_capacity(batch.len()));
                    encoder.encode(
                        &mut batch.iter().map(|t| t.as_ref().map(|t| &t.row)),
                        &mut out,
                        &mut ends,
                    );
                    (out, ends)
                })
                .collect();
            let mut bytes = Vec::with_capacity(batches.iter().map(|(b, _)| b.len()).sum());
            let mut ends = Vec::with_capacity(timed.len());
            for ((batch, batch_ends), rows) in batches.iter().zip(timed.chunks(ENCODE_ROWS_PER_TASK)) {
                // A sink's encoder that breaks its contract is an error, not rows paired with
                // other rows' bytes.
                let broken = if batch_ends.len() != rows.len() {
                    Some(format!("{} row ends for {} rows", batch_ends.len(), rows.len()))
                } else if !batch_ends.windows(2).all(|w| w[0] <= w[1]) {
                    Some("row ends that fall".to_string())
                } else if batch_ends.last().copied().unwrap_or(0) != batch.len() {
                    Some(format!(
                        "{} bytes but a last row end at {}",
                        batch.len(),
                        batch_ends.last().copied().unwrap_or(0)
                    ))
                } else {
                    None
                };
                if let Some(broken) = broken {
                    return Err(format!(
                        "the sink's row encoder broke its contract (one rising end per row, the last at the end of its bytes): {broken}"
                    ));
                }
                let offset = bytes.len();
                ends.extend(batch_ends.iter().map(|end| offset + end));
                bytes.extend_from_slice(batch);
            }
            Ok((bytes, ends))
        });
        ChunkResults { timed, encoded }
    }
}

/// Collects every row in memory: for small scans and tests.
impl RowSink for Vec<ScanRow> {
    fn row(&mut self, row: &ScanRow) -> Result<(), ScanError> {
        self.push(row.clone());
        Ok(())
    }
}

/// Discards the rows: when only the report is wanted.
pub struct DiscardRows;

impl RowSink for DiscardRows {
    fn row(&mut self, _row: &ScanRow) -> Result<(), ScanError> {
        Ok(())
    }
}

/// Progress after each chunk: grid points through the capsule so far, evaluated so far, feasible.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    pub grid_done: u64,
    pub grid_total: u64,
    pub evaluated: u64,
    pub to_evaluate: u64,
    pub feasible: u64,
}

/// Counts and CPU time of one pipeline stage.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct StageStats {
    entered: u64,
    passed: u64,
    /// Summed over threads (s).
    cpu_s: f64,
}

/// Everything counted during a scan.
#[derive(Clone, Debug, Default)]
struct ScanStats {
    capsule: StageStats,
    quick: StageStats,
    full: StageStats,
    energy: StageStats,
    /// Rejections per (stage, reason code), in pipeline order.
    reasons: BTreeMap<(Stage, &'static str), u64>,
    /// CPU time (s) of the whole pipeline (quick, full, energy) on the feasible placements only.
    feasible_cpu_s: f64,
    /// Controller samples of every timed path.
    samples_simulated: u64,
}

/// The best (least energy, ties: lowest index) and worst (most energy, ties: highest index)
/// feasible placement of one speed: the order of `placements.csv`.
#[derive(Clone, Debug, Default)]
struct Extremes {
    feasible: u64,
    best: Option<(Candidate, Feasible)>,
    worst: Option<(Candidate, Feasible)>,
}

impl Extremes {
    fn add(&mut self, c: &Candidate, f: &Feasible) {
        self.feasible += 1;
        if self.best.as_ref().is_none_or(|(_, b)| f.energy_j < b.energy_j) {
            self.best = Some((*c, f.clone()));
        }
        if self.worst.as_ref().is_none_or(|(_, w)| f.energy_j >= w.energy_j) {
            self.worst = Some((*c, f.clone()));
        }
    }
}

/// Where a scan stands after a chunk: enough to continue it with the same results
/// ([`run_from`]). Saved by a checkpointing sink (see [`crate::resume`]).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunState {
    /// Grid index at which the next chunk starts.
    pub next_grid_index: u64,
    pub chunks_done: u64,
    /// Candidates evaluated so far (rows delivered).
    pub evaluated: u64,
    quick: StageStats,
    full: StageStats,
    energy: StageStats,
    /// Rejections after the capsule: (stage name, reason code, count).
    reasons: Vec<(String, String, u64)>,
    feasible_cpu_s: f64,
    #[serde(default)]
    samples_simulated: u64,
    /// Per speed: feasible placements, and the candidate indices of the best and the worst.
    extremes: Vec<(u64, Option<u64>, Option<u64>)>,
}

/// A reason code read back from a checkpoint, as the `&'static str` the report holds. Codes are
/// a small fixed set, each leaked at most once per process (the set remembers them).
fn intern_code(code: &str) -> &'static str {
    static CODES: std::sync::Mutex<std::collections::BTreeSet<&'static str>> =
        std::sync::Mutex::new(std::collections::BTreeSet::new());
    let mut codes = CODES.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(c) = codes.get(code) {
        return c;
    }
    let c: &'static str = Box::leak(code.to_owned().into_boxed_str());
    codes.insert(c);
    c
}

/// The candidate with stable index `index` (see [`Candidate::index`]).
pub(crate) fn candidate_at(job: &ScanJob, index: u64) -> Candidate {
    let n_yaw = job.yaws_rad.len() as u64;
    let n_speed = job.scene.scenarios.len() as u64;
    let grid_index = index / (n_yaw * n_speed);
    Candidate {
        index,
        position: job.grid.point(grid_index),
        yaw_rad: job.yaws_rad[((index / n_speed) % n_yaw) as usize],
        speed_index: (index % n_speed) as usize,
    }
}

struct Timed {
    row: ScanRow,
    /// CPU seconds of the quick check, the full check and the energy.
    seconds: [f64; 3],
    /// Controller samples of the paths timed.
    samples: u64,
}

/// The verdict on one placement of the work object (`wobj_in_base`) at one speed
/// (`scenario`), through the scan's whole pipeline (quick check, full check, energy) once per
/// planner (one per arm configuration), keeping the best (see [`Verdict::better`]); with the
/// CPU seconds spent in the quick check, the full check and the energy. The capsule is not
/// checked here (see [`Scenario::capsule_check`]). This is the one evaluation the scan, the
/// search and the bindings share.
pub fn evaluate_placement(
    scenario: &Scenario,
    planners: &[MotionPlanner<'_>],
    wobj_in_base: &Pose,
    ws: &mut Workspace,
) -> Result<(Verdict, [f64; 3]), ScanError> {
    let mut seconds = [0.0; 3];
    let mut best: Option<Verdict> = None;
    for planner in planners {
        let t0 = Instant::now();
        let v = match scenario.quick_check(planner, wobj_in_base, ws) {
            Err(r) => {
                seconds[0] += t0.elapsed().as_secs_f64();
                Verdict::Rejected(r)
            }
            Ok(()) => {
                let t1 = Instant::now();
                seconds[0] += (t1 - t0).as_secs_f64();
                match scenario.full_check(planner, wobj_in_base, ws) {
                    Err(r) => {
                        seconds[1] += t1.elapsed().as_secs_f64();
                        Verdict::Rejected(r)
                    }
                    Ok(()) => {
                        let t2 = Instant::now();
                        seconds[1] += (t2 - t1).as_secs_f64();
                        let v = match scenario.feasible(planner.options.config, wobj_in_base, ws) {
                            Ok(f) => Verdict::Feasible(f),
                            Err(r) => Verdict::Rejected(r),
                        };
                        seconds[2] += t2.elapsed().as_secs_f64();
                        v
                    }
                }
            }
        };
        best = Some(match best {
            None => v,
            Some(b) => b.better(v),
        });
    }
    let verdict = best.ok_or_else(|| {
        ScanError::settings(
            "configs",
            "no arm configuration to try",
            "give at least one configuration",
        )
    })?;
    Ok((verdict, seconds))
}

fn evaluate(scenarios: &[Scenario], planners: &[Vec<MotionPlanner<'_>>], c: &Candidate, ws: &mut Workspace) -> Timed {
    let wobj = ps_motion::work_object_pose([c.position.x, c.position.y, c.position.z], c.yaw_rad);
    // A job holds at least one configuration (ScanConfig::validate).
    let (verdict, seconds) = evaluate_placement(&scenarios[c.speed_index], &planners[c.speed_index], &wobj, ws)
        .unwrap_or_else(|_| unreachable!("a scan job has at least one configuration"));
    Timed {
        row: ScanRow { candidate: *c, verdict },
        seconds,
        samples: ws.take_samples_timed(),
    }
}

/// The target offsets of the path rotated by each yaw: a candidate passes the capsule when its
/// origin plus every rotated offset lies inside.
fn rotated_offsets(job: &ScanJob) -> Vec<Vec<Vector3<f64>>> {
    let offsets = job.scene.scenarios[0].target_offsets();
    job.yaws_rad
        .iter()
        .map(|&yaw| {
            let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
            offsets.iter().map(|d| rot * d).collect()
        })
        .collect()
}

/// Runs the scan: `sink` receives every row that passed the capsule, in candidate order, as soon
/// as its chunk is done; `progress` is called after each chunk; `cancel` is looked at between
/// chunks (and during the capsule count), and when set the scan stops with
/// [`ScanError::Cancelled`]. The report has no trace files (see [`crate::output`]).
pub fn run(
    job: &ScanJob,
    sink: &mut dyn RowSink,
    progress: &dyn Fn(Progress),
    cancel: &AtomicBool,
) -> Result<ScanReport, ScanError> {
    run_from(job, sink, progress, cancel, None)
}

/// [`run`], continuing from `resume` (a [`RunState`] the same job saved through
/// [`RowSink::checkpoint`]; the sink already holds the rows before it): the report and the rows
/// are those of an uninterrupted run. The grid points of other shards ([`ScanJob::shard`]) are
/// skipped.
pub fn run_from(
    job: &ScanJob,
    sink: &mut dyn RowSink,
    progress: &dyn Fn(Progress),
    cancel: &AtomicBool,
    resume: Option<RunState>,
) -> Result<ScanReport, ScanError> {
    job.check()?;
    let shard = job.shard;
    let (pool, threads) = job.worker_pool()?;
    // Only the evaluation of a chunk runs in the pool: the sink and the progress callback are
    // called on the caller's thread, so they need not be thread-safe.
    let start = Instant::now();
    let scenarios = &job.scene.scenarios;
    let grid = &job.grid;
    let n_yaw = job.yaws_rad.len() as u64;
    let n_speed = scenarios.len() as u64;
    let capsule = *job.scene.capsule();
    let offsets = rotated_offsets(job);
    let admits = |p: &Vector3<f64>, yaw_index: usize| offsets[yaw_index].iter().all(|d| capsule.contains(&(p + d)));
    let planners: Vec<Vec<MotionPlanner<'_>>> = scenarios
        .iter()
        .map(|s| job.configs.iter().map(|&c| s.planner(c)).collect())
        .collect::<Result<_, _>>()?;
    let candidates = job.shard_candidates();
    let mut stats = ScanStats::default();
    let cancelled = || cancel.load(Ordering::Relaxed);
    // The capsule depends on the robot, tool and yaw only, the same for every speed.
    let to_evaluate = {
        let t = Instant::now();
        let mut inside = 0u64;
        for (k, i) in (shard.index as u64..grid.len())
            .step_by(shard.count as usize)
            .enumerate()
        {
            if (k as u64).is_multiple_of(CANCEL_CHECK_POINTS) && cancelled() {
                return Err(ScanError::Cancelled);
            }
            let p = grid.point(i);
            inside += (0..offsets.len()).filter(|&y| admits(&p, y)).count() as u64;
        }
        stats.capsule.cpu_s += t.elapsed().as_secs_f64();
        inside * n_speed
    };
    stats.capsule.entered = candidates;
    stats.capsule.passed = to_evaluate;
    stats
        .reasons
        .insert((Stage::Capsule, "outside_capsule"), candidates - to_evaluate);
    let mut extremes = vec![Extremes::default(); scenarios.len()];
    let mut evaluated = 0u64;
    let mut chunks_done = 0u64;
    let mut i = shard.first_owned_from(0);
    match resume {
        None => sink.begin(to_evaluate)?,
        Some(state) => {
            // The best and worst so far are evaluated again (deterministic: the same result).
            let mut ws = scenarios[0].workspace();
            let mut restore = |index: Option<u64>| -> Result<Option<(Candidate, Feasible)>, ScanError> {
                let Some(index) = index else { return Ok(None) };
                let c = candidate_at(job, index);
                match evaluate(scenarios, &planners, &c, &mut ws).row.verdict {
                    Verdict::Feasible(f) => Ok(Some((c, f))),
                    Verdict::Rejected(_) => Err(ScanError::Internal(format!(
                        "candidate {index}, feasible before the interruption, is not on re-evaluation"
                    ))),
                }
            };
            if state.extremes.len() != extremes.len() {
                return Err(ScanError::Internal("a checkpoint of another number of speeds".into()));
            }
            for (e, &(feasible, best, worst)) in extremes.iter_mut().zip(&state.extremes) {
                e.feasible = feasible;
                e.best = restore(best)?;
                e.worst = restore(worst)?;
            }
            stats.quick = state.quick;
            stats.full = state.full;
            stats.energy = state.energy;
            stats.feasible_cpu_s = state.feasible_cpu_s;
            stats.samples_simulated = state.samples_simulated;
            for (stage, code, n) in state.reasons {
                let stage = [Stage::Capsule, Stage::Quick, Stage::Full, Stage::Energy]
                    .into_iter()
                    .find(|s| s.name() == stage)
                    .ok_or_else(|| ScanError::Internal(format!("a checkpoint names an unknown stage `{stage}`")))?;
                stats.reasons.insert((stage, intern_code(&code)), n);
            }
            evaluated = state.evaluated;
            chunks_done = state.chunks_done;
            i = shard.first_owned_from(state.next_grid_index);
        }
    }
    // Chunks are evaluated in the pool while this thread hands the previous chunk's rows to the
    // sink: the workers never wait for the rows to be written, and the next chunk's work is
    // queued before a chunk's last candidates finish, so no worker idles at a chunk's tail.
    // Rows still reach the sink in candidate order, chunk after chunk.
    let encoder = sink.row_encoder();
    let aborted = AtomicBool::new(false);
    let stop = || cancelled() || aborted.load(Ordering::Relaxed);
    pool.in_place_scope(|scope| -> Result<(), ScanError> {
        // The scope waits for every spawned chunk: on an error the rest skip their candidates.
        let abort_on_error = |r: Result<(), ScanError>| {
            if r.is_err() {
                aborted.store(true, Ordering::Relaxed);
            }
            r
        };
        let mut in_flight: VecDeque<(std::sync::mpsc::Receiver<ChunkResults>, u64)> = VecDeque::new();
        let mut last_checkpoint = Instant::now();
        loop {
            while in_flight.len() < CHUNKS_IN_FLIGHT && i < grid.len() {
                if cancelled() {
                    return Err(ScanError::Cancelled);
                }
                let mut chunk: Vec<Candidate> = Vec::with_capacity(job.chunk);
                while i < grid.len() && chunk.len() < job.chunk {
                    let p = grid.point(i);
                    for (yi, &yaw) in job.yaws_rad.iter().enumerate() {
                        if !admits(&p, yi) {
                            continue;
                        }
                        for s in 0..scenarios.len() {
                            chunk.push(Candidate {
                                index: (i * n_yaw + yi as u64) * n_speed + s as u64,
                                position: p,
                                yaw_rad: yaw,
                                speed_index: s,
                            });
                        }
                    }
                    i += shard.count as u64;
                }
                let (done, results) = std::sync::mpsc::sync_channel(1);
                let (planners, stop, encoder) = (&planners, &stop, encoder.as_deref());
                // Each candidate looks at the flag too, so that a stop comes within one
                // evaluation, not one chunk (seconds on one thread).
                scope.spawn(move |_| {
                    let timed: Vec<Option<Timed>> = chunk
                        .par_iter()
                        .map_init(
                            || scenarios[0].workspace(),
                            |ws, c| (!stop()).then(|| evaluate(scenarios, planners, c, ws)),
                        )
                        .collect();
                    // The receiver is gone only when the scan already stopped.
                    let _ = done.send(ChunkResults::encode(timed, encoder));
                });
                in_flight.push_back((results, i));
            }
            let Some((results, chunk_end)) = in_flight.pop_front() else {
                return Ok(());
            };
            let results = match results.recv() {
                Ok(r) => r,
                Err(_) => {
                    return abort_on_error(Err(ScanError::Internal(
                        "a chunk's evaluation ended without its results".into(),
                    )))
                }
            };
            if cancelled() {
                return Err(ScanError::Cancelled);
            }
            // A checkpoint at most every `checkpoint_interval` (each waits for the disk), and
            // none after the last chunk: the run ends there.
            let checkpoint = !in_flight.is_empty() && last_checkpoint.elapsed() >= job.checkpoint_interval;
            abort_on_error(deliver_chunk(
                results,
                sink,
                &mut stats,
                &mut extremes,
                &mut evaluated,
                &mut chunks_done,
                chunk_end,
                checkpoint,
            ))?;
            if checkpoint {
                last_checkpoint = Instant::now();
            }
            progress(Progress {
                grid_done: chunk_end.min(grid.len()),
                grid_total: grid.len(),
                evaluated,
                to_evaluate,
                feasible: stats.energy.passed,
            });
        }
    })?;
    if cancelled() {
        return Err(ScanError::Cancelled);
    }
    let wall_s = start.elapsed().as_secs_f64();
    Ok(report(job, &stats, &extremes, threads, wall_s))
}

/// One chunk's results, in candidate order, into the counts, the extremes and `sink`, then,
/// when `checkpoint` is set and the sink keeps them, a checkpoint that continues at grid index
/// `chunk_end`.
#[allow(clippy::too_many_arguments)]
fn deliver_chunk(
    results: ChunkResults,
    sink: &mut dyn RowSink,
    stats: &mut ScanStats,
    extremes: &mut [Extremes],
    evaluated: &mut u64,
    chunks_done: &mut u64,
    chunk_end: u64,
    checkpoint: bool,
) -> Result<(), ScanError> {
    let encoded_rows = match &results.encoded {
        None => None,
        Some(Ok((bytes, ends))) => Some((bytes, ends)),
        Some(Err(why)) => return Err(ScanError::Internal(why.clone())),
    };
    let mut row_start = 0;
    for (k, t) in results.timed.into_iter().enumerate() {
        // Checked in `ChunkResults::encode`: one rising end per row, within the bytes.
        let encoded = encoded_rows.map(|(bytes, ends)| {
            let row = &bytes[row_start..ends[k]];
            row_start = ends[k];
            row
        });
        let Some(t) = t else { continue };
        stats.quick.cpu_s += t.seconds[0];
        stats.full.cpu_s += t.seconds[1];
        stats.energy.cpu_s += t.seconds[2];
        stats.samples_simulated += t.samples;
        stats.quick.entered += 1;
        match &t.row.verdict {
            Verdict::Rejected(Rejection { stage, code, .. }) => {
                if *stage >= Stage::Full {
                    stats.quick.passed += 1;
                    stats.full.entered += 1;
                }
                if *stage == Stage::Energy {
                    stats.full.passed += 1;
                    stats.energy.entered += 1;
                }
                *stats.reasons.entry((*stage, code)).or_insert(0) += 1;
            }
            Verdict::Feasible(f) => {
                stats.feasible_cpu_s += t.seconds.iter().sum::<f64>();
                stats.quick.passed += 1;
                stats.full.entered += 1;
                stats.full.passed += 1;
                stats.energy.entered += 1;
                stats.energy.passed += 1;
                extremes[t.row.candidate.speed_index].add(&t.row.candidate, f);
            }
        }
        match encoded {
            Some(bytes) => sink.encoded_row(&t.row, bytes)?,
            None => sink.row(&t.row)?,
        }
        *evaluated += 1;
    }
    *chunks_done += 1;
    if checkpoint && sink.checkpoints() {
        sink.checkpoint(&RunState {
            next_grid_index: chunk_end,
            chunks_done: *chunks_done,
            evaluated: *evaluated,
            quick: stats.quick.clone(),
            full: stats.full.clone(),
            energy: stats.energy.clone(),
            reasons: stats
                .reasons
                .iter()
                .filter(|((stage, _), _)| *stage != Stage::Capsule)
                .map(|(&(stage, code), &n)| (stage.name().to_string(), code.to_string(), n))
                .collect(),
            feasible_cpu_s: stats.feasible_cpu_s,
            samples_simulated: stats.samples_simulated,
            extremes: extremes
                .iter()
                .map(|e| {
                    (
                        e.feasible,
                        e.best.as_ref().map(|(c, _)| c.index),
                        e.worst.as_ref().map(|(c, _)| c.index),
                    )
                })
                .collect(),
        })?;
    }
    Ok(())
}

/// CPU seconds per simulated sample, in µs (0 without samples).
pub(crate) fn per_sample_us(cpu_s: f64, samples: u64) -> f64 {
    if samples > 0 {
        cpu_s / samples as f64 * 1e6
    } else {
        0.0
    }
}

/// The report of a scan that evaluated nothing yet: its program, inputs and settings.
pub(crate) fn settings_report(job: &ScanJob) -> ScanReport {
    report(job, &ScanStats::default(), &[], 0, 0.0)
}

fn placement_record(c: &Candidate, f: &Feasible) -> PlacementRecord {
    PlacementRecord {
        at: crate::report::PlacementId::of(c, f.config),
        energy_j: f.energy_j,
        peak_power_w: f.peak_power_w,
        cycle_time_s: f.cycle_time_s,
        standby_energy_j: f.standby_energy_j,
        min_abs_q5_deg: f.utilisation.min_abs_q5_deg,
        joint_speed_util: f.utilisation.joint_speed,
        torque_util: f.utilisation.torque,
        candidate: *c,
        arm_config: f.config,
    }
}

fn report(job: &ScanJob, stats: &ScanStats, extremes: &[Extremes], threads: usize, wall_s: f64) -> ScanReport {
    let scene = &job.scene;
    let sc = &scene.scenarios[0];
    let rate = |entered: u64, cpu: f64| {
        if cpu > 0.0 {
            entered as f64 / (cpu / threads as f64)
        } else {
            0.0
        }
    };
    let per_speed = extremes
        .iter()
        .zip(&scene.speed_labels)
        .map(|(e, label)| {
            let best = e.best.as_ref().map(|(c, f)| placement_record(c, f));
            let worst = e.worst.as_ref().map(|(c, f)| placement_record(c, f));
            let spread_percent = match (&best, &worst) {
                (Some(b), Some(w)) => Some((w.energy_j - b.energy_j) / b.energy_j * 100.0),
                _ => None,
            };
            SpeedResult {
                speed: label.clone(),
                feasible: e.feasible,
                best,
                worst,
                spread_percent,
                traces: None,
            }
        })
        .collect();
    let g = &job.grid;
    let m = &sc.motion;
    ScanReport {
        program: Default::default(),
        inputs: scene.inputs.clone(),
        settings: Settings {
            grid_m: g.step,
            bounds_m: BoundsRecord {
                min: [g.min.x, g.min.y, g.min.z],
                max: [g.max.x, g.max.y, g.max.z],
            },
            grid_counts: g.counts,
            yaw_deg: job.yaws_rad.iter().map(|y| y.to_degrees()).collect(),
            speeds: scene.speed_labels.clone(),
            configs: job.configs.iter().map(|c| c.to_string()).collect(),
            regen: sc.power.regen.to_string(),
            gravity_m_s2: [
                sc.dynamics.gravity_in_base.x,
                sc.dynamics.gravity_in_base.y,
                sc.dynamics.gravity_in_base.z,
            ],
            power_model: sc.power.describe(),
            dt_s: m.dt,
            on_joint_speed: format!("{:?}", m.policy),
            on_torque_limit: format!("{:?}", m.torque_policy),
            tcp_acceleration_m_s2: m.tcp_acceleration_m_s2,
            tcp_jerk_m_s3: if m.tcp_jerk_m_s3.is_finite() {
                JerkRecord::Limit(m.tcp_jerk_m_s3)
            } else {
                JerkRecord::Unlimited("inf")
            },
            clearance_m: sc.collision.clearance,
            quick_check_points: sc.quick_points,
            capsule: CapsuleRecord {
                radius_m: sc.capsule.radius,
                z_low_m: sc.capsule.z_low,
                z_high_m: sc.capsule.z_high,
            },
            threads,
            max_candidates: job.limits.max_candidates,
        },
        energy_model: if scene.has_drives() {
            "motor energy: rigid-body dynamics with the drive model (gear, friction, rotor, copper and drive losses)"
                .into()
        } else {
            "rigid-body mechanical work only (no drives file): no friction, gear, motor or drive losses".into()
        },
        warnings: scene.warnings.clone(),
        counts: Counts {
            grid_points: job.shard.grid_points(g.len()),
            candidates: job.shard_candidates(),
            capsule: StageCount {
                entered: stats.capsule.entered,
                passed: stats.capsule.passed,
            },
            quick: StageCount {
                entered: stats.quick.entered,
                passed: stats.quick.passed,
            },
            full: StageCount {
                entered: stats.full.entered,
                passed: stats.full.passed,
            },
            simulated: stats.energy.passed,
            samples_simulated: stats.samples_simulated,
        },
        rejections: stats
            .reasons
            .iter()
            .filter(|(_, &n)| n > 0)
            .map(|(&(stage, reason), &count)| RejectionCount {
                stage: stage.name(),
                reason,
                count,
            })
            .collect(),
        time_s: Times {
            capsule_cpu: stats.capsule.cpu_s,
            quick_cpu: stats.quick.cpu_s,
            full_cpu: stats.full.cpu_s,
            energy_cpu: stats.energy.cpu_s,
            wall: wall_s,
            cpu_per_sample_us: per_sample_us(
                stats.capsule.cpu_s + stats.quick.cpu_s + stats.full.cpu_s + stats.energy.cpu_s,
                stats.samples_simulated,
            ),
        },
        throughput_per_s: Throughput {
            note: "candidates entering the stage per second of its CPU time divided by the thread count",
            capsule: rate(stats.capsule.entered, stats.capsule.cpu_s),
            quick: rate(stats.quick.entered, stats.quick.cpu_s),
            full: rate(stats.full.entered, stats.full.cpu_s),
            energy: rate(stats.energy.entered, stats.energy.cpu_s),
            feasible_fully_simulated: rate(stats.energy.entered, stats.feasible_cpu_s),
            overall_candidates: if wall_s > 0.0 {
                job.shard_candidates() as f64 / wall_s
            } else {
                0.0
            },
        },
        per_speed,
        uncertainty: None,
        wall_time_s: wall_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write as _;

    /// Encodes a row as its candidate index and `;`.
    struct IndexEncoder;

    impl RowEncoder for IndexEncoder {
        fn encode(&self, rows: &mut dyn Iterator<Item = Option<&ScanRow>>, out: &mut Vec<u8>, ends: &mut Vec<usize>) {
            for row in rows {
                if let Some(row) = row {
                    write!(out, "{};", row.candidate.index).unwrap();
                }
                ends.push(out.len());
            }
        }
    }

    /// What the sink was handed: the candidate index and the bytes (`row` for [`RowSink::row`]).
    #[derive(Default)]
    struct Handed(Vec<(u64, Vec<u8>)>);

    impl RowSink for Handed {
        fn row(&mut self, row: &ScanRow) -> Result<(), ScanError> {
            self.0.push((row.candidate.index, b"row".to_vec()));
            Ok(())
        }
        fn encoded_row(&mut self, row: &ScanRow, encoded: &[u8]) -> Result<(), ScanError> {
            self.0.push((row.candidate.index, encoded.to_vec()));
            Ok(())
        }
    }

    /// A chunk of 1,000 rows (four encoding batches), every seventh skipped as after a stop.
    fn chunk() -> Vec<Option<Timed>> {
        (0..1_000u64)
            .map(|index| {
                (index % 7 != 3).then(|| Timed {
                    row: ScanRow {
                        candidate: Candidate {
                            index,
                            position: Vector3::zeros(),
                            yaw_rad: 0.0,
                            speed_index: 0,
                        },
                        verdict: Verdict::Rejected(Rejection {
                            stage: Stage::Quick,
                            code: "unreachable",
                            detail: String::new(),
                        }),
                    },
                    seconds: [0.0; 3],
                    samples: 0,
                })
            })
            .collect()
    }

    fn deliver(results: ChunkResults) -> Vec<(u64, Vec<u8>)> {
        let mut sink = Handed::default();
        let mut extremes = [Extremes::default()];
        deliver_chunk(
            results,
            &mut sink,
            &mut ScanStats::default(),
            &mut extremes,
            &mut 0,
            &mut 0,
            0,
            false,
        )
        .unwrap();
        sink.0
    }

    /// One way of breaking the encoder's contract.
    #[derive(Clone, Copy, Debug)]
    enum Broken {
        /// The end of every tenth row left out.
        MissingEnds,
        /// Ends that fall back.
        FallingEnds,
        /// Bytes after the last row's end.
        TrailingBytes,
    }

    impl RowEncoder for Broken {
        fn encode(&self, rows: &mut dyn Iterator<Item = Option<&ScanRow>>, out: &mut Vec<u8>, ends: &mut Vec<usize>) {
            for (k, _) in rows.enumerate() {
                out.push(b'x');
                match self {
                    Broken::MissingEnds if k % 10 == 9 => {}
                    Broken::FallingEnds if k == 5 => ends.push(0),
                    _ => ends.push(out.len()),
                }
            }
            if let Broken::TrailingBytes = self {
                out.push(b'!');
            }
        }
    }

    /// An encoder that breaks its contract stops the chunk with an internal error before any
    /// row reaches the sink with another row's bytes.
    #[test]
    fn a_broken_encoder_is_an_error_not_mispaired_rows() {
        for broken in [Broken::MissingEnds, Broken::FallingEnds, Broken::TrailingBytes] {
            let mut sink = Handed::default();
            let got = deliver_chunk(
                ChunkResults::encode(chunk(), Some(&broken)),
                &mut sink,
                &mut ScanStats::default(),
                &mut [Extremes::default()],
                &mut 0,
                &mut 0,
                0,
                false,
            );
            match got {
                Err(ScanError::Internal(why)) => assert!(why.contains("row encoder broke its contract"), "{why}"),
                other => panic!("{broken:?}: {other:?}"),
            }
            assert!(sink.0.is_empty(), "{broken:?}");
        }
    }

    /// Rows encoded in batches in the pool reach the sink in candidate order, each with its own
    /// bytes, across batch boundaries and skipped candidates; without an encoder, through `row`.
    #[test]
    fn encoded_rows_reach_the_sink_in_order_with_their_own_bytes() {
        let kept = (0..1_000u64).filter(|i| i % 7 != 3);
        let handed = deliver(ChunkResults::encode(chunk(), Some(&IndexEncoder)));
        let expected: Vec<(u64, Vec<u8>)> = kept.clone().map(|i| (i, format!("{i};").into_bytes())).collect();
        assert_eq!(handed, expected);
        let handed = deliver(ChunkResults::encode(chunk(), None));
        assert_eq!(handed, kept.map(|i| (i, b"row".to_vec())).collect::<Vec<_>>());
    }
}
