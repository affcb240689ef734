//! The core process's loop: tool states in, simulation steps, force models out, over
//! iceoryx2 (the `ipc` crate), never ahead of the wall clock.

use std::time::{Duration, Instant};

use anyhow::Context;
use glam::{Quat, Vec3};
use incise_ipc::wire::{buttons, contact};
use incise_ipc::{CoreEndpoint, ForceModel, PeerState, Role, Status, ToolState};
use serde::Serialize;

use crate::journal::{JournalWriter, Record};
use incise_core::sim::{Pose, Simulation};

/// When the loop stops.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// Stop after this long (default: never).
    pub duration: Option<Duration>,
    /// Stop once every tool's scripted stroke has ended (STROKE_END) and the haptic peer is
    /// gone or `settle` has passed (default false: serve until stopped).
    pub exit_when_stroke_ends: bool,
    /// Keep simulating this long after the stroke ended (default 0.2 s).
    pub settle: Duration,
    /// Give up when no haptic peer connects within this time (default: wait forever).
    pub connect_timeout: Option<Duration>,
    /// Print a progress line this often (default: never).
    pub progress_every: Option<Duration>,
    /// Step once per new tool-state sequence number, never by the wall clock, and answer
    /// each with the force models echoing it (default false: free-running). The haptic
    /// loop's `--lockstep` waits for that answer before its next tick, so the stroke is
    /// sampled at the same times whatever the load (`docs/haptics.md`, "Lockstep").
    pub lockstep: bool,
}

impl Default for ServeOptions {
    fn default() -> Self {
        Self {
            duration: None,
            exit_when_stroke_ends: false,
            settle: Duration::from_millis(200),
            connect_timeout: None,
            progress_every: None,
            lockstep: false,
        }
    }
}

/// What the loop measured.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ServeReport {
    /// Wall seconds of the loop.
    pub wall_seconds: f64,
    /// Simulation steps per wall second.
    pub sim_rate_hz: f64,
    /// Tool states received (valid or not).
    pub tool_states_received: u64,
    /// Tool states rejected by validation (never simulated).
    pub tool_states_rejected: u64,
    /// Poses refused by the simulation (unknown tool, …).
    pub poses_refused: u64,
    /// Why the last refused pose was refused.
    pub last_pose_refusal: Option<String>,
    /// Force models published.
    pub force_models_sent: u64,
    /// Times a restarted haptic process reconnected.
    pub peer_restarts: u64,
    /// Whether a haptic peer ever connected.
    pub peer_connected: bool,
    /// Haptic peers refused (protocol version mismatch, malformed hello).
    pub peers_refused: u64,
    /// Why the loop ended.
    pub stop_reason: String,
    /// Journal records written (0 without a journal).
    pub journal_records: u64,
    /// Why the journal stopped being written, if it did (the session went on).
    pub journal_error: Option<String>,
    /// Objects put on their fallback after a rejected step (the session went on).
    pub fallbacks: u64,
    /// Why the last object was put on its fallback.
    pub last_fallback: Option<String>,
    /// Steps taken because a new tool-state sequence arrived (lockstep mode only).
    pub lockstep_steps: u64,
}

/// The journal of a running session: a write error is reported once and ends the journal,
/// never the session (the device must keep getting force models).
struct Journaling<'a> {
    writer: Option<&'a mut JournalWriter>,
    error: Option<String>,
}

impl Journaling<'_> {
    fn with(&mut self, f: impl FnOnce(&mut JournalWriter) -> anyhow::Result<()>) {
        if let Some(w) = self.writer.as_deref_mut()
            && let Err(e) = f(w)
        {
            let msg = format!("{e:#}");
            eprintln!("incise serve: journal stopped: {msg}");
            self.error = Some(msg);
            self.writer = None;
        }
    }
}

fn now_ns(start: Instant) -> u64 {
    start.elapsed().as_nanos() as u64
}

/// Runs the core loop on `endpoint` until `options` say stop or `stop()` returns true.
pub fn serve(
    sim: &mut Simulation,
    endpoint: &mut CoreEndpoint,
    options: &ServeOptions,
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<ServeReport> {
    serve_journaled(sim, endpoint, options, stop, None)
}

/// [`serve`], writing every tool state (with the step it was applied before), every
/// reacquisition, a mark each 0.1 s and the end of the session to `journal`.
pub fn serve_journaled(
    sim: &mut Simulation,
    endpoint: &mut CoreEndpoint,
    options: &ServeOptions,
    stop: &dyn Fn() -> bool,
    journal: Option<&mut JournalWriter>,
) -> anyhow::Result<ServeReport> {
    let mut journal = Journaling {
        writer: journal,
        error: None,
    };
    let start = Instant::now();
    let mut report = ServeReport::default();
    let mut states: Vec<ToolState> = Vec::with_capacity(8);
    let mut last_seq: Vec<(u32, u64)> = sim.tool_ids().into_iter().map(|id| (id, 0)).collect();
    let mut ended: Vec<u32> = Vec::new();
    let mut ended_at: Option<Instant> = None;
    let mut restarts = 0;
    let dt = sim.scene().parameters().dt as f64;
    let mut sim_time = 0.0f64;
    let mut last_status = Instant::now();
    let mut last_progress = Instant::now();
    let mut status = Status::new(Role::Core, endpoint.hello().instance_id);
    let mut last_refusal: Option<String> = None;
    // Lockstep: the newest sequence received (accepted or refused: each is answered),
    // and the newest one stepped for, per tool.
    let mut received_seq: Vec<(u32, u64)> = last_seq.clone();
    let mut stepped_seq: Vec<(u32, u64)> = last_seq.clone();
    loop {
        if stop() {
            report.stop_reason = "stopped by signal".into();
            break;
        }
        let elapsed = start.elapsed();
        if options.duration.is_some_and(|d| elapsed >= d) {
            report.stop_reason = "duration reached".into();
            break;
        }
        match endpoint.poll_handshake() {
            Ok(PeerState::Connected(_)) => report.peer_connected = true,
            Ok(_) => {}
            // A mismatched peer is refused (it gets the same error on its side) and
            // reported once; the core keeps serving for a peer of the right version.
            Err(e) => {
                let msg = e.to_string();
                if last_refusal.as_deref() != Some(msg.as_str()) {
                    eprintln!("incise serve: refused a haptic peer: {msg}");
                    report.peers_refused += 1;
                    last_refusal = Some(msg);
                }
            }
        }
        if !report.peer_connected
            && let Some(t) = options.connect_timeout
            && elapsed >= t
        {
            anyhow::bail!("no haptic process connected within {:.1} s", t.as_secs_f64());
        }
        endpoint
            .latest_tool_states(&mut states)
            .context("receiving tool states")?;
        let c = endpoint.counters();
        if c.peer_restarts != restarts {
            restarts = c.peer_restarts;
            sim.reacquire_tools();
            let step = sim.totals().steps;
            let core_ns = now_ns(start);
            journal.with(|j| j.record(&Record::Reacquire { step, core_ns }));
        }
        for s in &states {
            let pose = Pose {
                position: Vec3::from_array(s.position),
                orientation: Quat::from_array(s.orientation),
            };
            // Pose, then jaw (scissors, loop); replay applies them in the same order.
            let result = sim
                .set_tool_pose(s.tool_id, pose)
                .and_then(|()| sim.set_tool_jaw(s.tool_id, s.jaw));
            let accepted = result.is_ok();
            if let Some(e) = received_seq.iter_mut().find(|e| e.0 == s.tool_id) {
                e.1 = e.1.max(s.sequence);
            }
            if let Err(e) = result {
                report.last_pose_refusal = Some(e.to_string());
            }
            let step = sim.totals().steps;
            let core_ns = now_ns(start);
            journal.with(|j| {
                j.record(&Record::pose(
                    step,
                    s.tool_id,
                    s.sequence,
                    s.timestamp_ns,
                    core_ns,
                    s.position,
                    s.orientation,
                    s.jaw,
                    s.buttons,
                    accepted,
                ))
            });
            if !accepted {
                report.poses_refused += 1;
                continue;
            }
            if let Some(e) = last_seq.iter_mut().find(|e| e.0 == s.tool_id) {
                e.1 = s.sequence;
            }
            if s.buttons & buttons::STROKE_END != 0 && !ended.contains(&s.tool_id) {
                ended.push(s.tool_id);
            }
        }
        // Never run ahead of the wall clock: simulated time follows real time. In lockstep,
        // step once per new sequence instead.
        let due = if options.lockstep {
            let fresh = received_seq != stepped_seq;
            stepped_seq.clone_from(&received_seq);
            fresh
        } else {
            sim_time <= start.elapsed().as_secs_f64()
        };
        if due {
            let step = sim.totals().steps;
            if let Err(e) = sim.step() {
                let step = sim.totals().steps;
                let core_ns = now_ns(start);
                let reason = format!("{e:#}");
                let hash = crate::journal::hex(sim.state_hash());
                journal.with(|j| {
                    j.record(&Record::Failed {
                        step,
                        core_ns,
                        reason,
                        hash,
                    })?;
                    j.flush()
                });
                return Err(e.into());
            }
            for ev in sim.take_fallback_events() {
                let reason = ev.reason.to_string();
                eprintln!(
                    "incise serve: step {step}: object {} rolled back and put on {}: {reason}",
                    ev.object, ev.fallback
                );
                let core_ns = now_ns(start);
                journal.with(|j| {
                    j.record(&Record::Fallback {
                        step,
                        core_ns,
                        object: ev.object,
                        fallback: ev.fallback.to_string(),
                        reason: reason.clone(),
                    })
                });
                report.fallbacks += 1;
                report.last_fallback = Some(reason);
            }
            report.lockstep_steps += u64::from(options.lockstep);
            sim_time += dt;
        } else {
            std::thread::yield_now();
        }
        // In lockstep a model answers a step, echoing the newest sequence received;
        // free-running, the newest accepted one, every pass.
        let answered = if options.lockstep {
            &received_seq
        } else {
            &last_seq
        };
        for &(id, seq) in answered {
            if options.lockstep && !due {
                break;
            }
            if seq == 0 {
                continue;
            }
            let f = sim.force(id).unwrap_or_default();
            let mut m = ForceModel::zero(id, seq);
            m.timestamp_ns = now_ns(start);
            m.f0 = f.f0;
            m.k = f.k;
            m.x0 = f.x0;
            m.max_force = f.max_force;
            m.contact_flags = if f.touching { contact::TOUCHING } else { 0 }
                | if f.cutting { contact::CUTTING } else { 0 }
                | if f.unstable { contact::UNSTABLE } else { 0 };
            endpoint.publish_force(&m).context("publishing a force model")?;
        }
        let core_ns = now_ns(start);
        journal.with(|j| j.tick(sim, core_ns));
        if last_status.elapsed() >= Duration::from_millis(50) {
            last_status = Instant::now();
            let c = endpoint.counters();
            status.state = incise_ipc::wire::state::RUNNING;
            status.ticks = sim.totals().steps;
            status.messages_sent = c.force_models_sent;
            status.messages_received = c.tool_states_received;
            status.messages_rejected = c.tool_states_rejected;
            let _ = endpoint.publish_status(&status);
        }
        if let Some(every) = options.progress_every
            && last_progress.elapsed() >= every
        {
            last_progress = Instant::now();
            let t = sim.totals();
            eprintln!(
                "  t={:5.2}s steps={} cut={} created={} peer={}",
                start.elapsed().as_secs_f64(),
                t.steps,
                t.primitives_cut,
                t.primitives_created,
                if endpoint.peer_alive() { "up" } else { "down" }
            );
        }
        if options.exit_when_stroke_ends
            && !last_seq.is_empty()
            && last_seq.iter().all(|e| ended.contains(&e.0))
        {
            let at = *ended_at.get_or_insert_with(Instant::now);
            // In lockstep the haptic loop's tail is steps too: serve until it is gone.
            let settled = if options.lockstep {
                !endpoint.peer_alive()
            } else {
                at.elapsed() >= options.settle
            };
            if settled {
                report.stop_reason = "stroke ended".into();
                break;
            }
        }
    }
    sim.finish();
    let core_ns = now_ns(start);
    journal.with(|j| j.end(sim, core_ns, &report.stop_reason));
    report.journal_records = journal.writer.as_ref().map_or(0, |w| w.records());
    report.journal_error = journal.error;
    let c = endpoint.counters();
    report.wall_seconds = start.elapsed().as_secs_f64();
    report.sim_rate_hz = sim.totals().steps as f64 / report.wall_seconds.max(1e-9);
    report.tool_states_received = c.tool_states_received;
    report.tool_states_rejected = c.tool_states_rejected;
    report.force_models_sent = c.force_models_sent;
    report.peer_restarts = c.peer_restarts;
    status.state = incise_ipc::wire::state::STOPPING;
    let _ = endpoint.publish_status(&status);
    Ok(report)
}
