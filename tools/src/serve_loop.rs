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

/// Nanoseconds since `start`.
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
    let mut session = ServeLoop::new(sim, endpoint, options, journal);
    loop {
        if let Some(reason) = session.pass(stop)? {
            session.report.stop_reason = reason.into();
            break;
        }
    }
    Ok(session.finish())
}

/// The state the core loop carries from one pass to the next; one method per stage.
struct ServeLoop<'a> {
    sim: &'a mut Simulation,
    endpoint: &'a mut CoreEndpoint,
    options: &'a ServeOptions,
    journal: Journaling<'a>,
    start: Instant,
    report: ServeReport,
    /// The tool states received this pass.
    states: Vec<ToolState>,
    /// The newest accepted sequence, per tool.
    last_seq: Vec<(u32, u64)>,
    /// Tools whose stroke has ended (STROKE_END seen).
    ended: Vec<u32>,
    /// When every tool's stroke had ended.
    ended_at: Option<Instant>,
    /// Haptic restarts seen so far.
    restarts: u64,
    /// Time step (s).
    dt: f64,
    /// Simulated time (s).
    sim_time: f64,
    last_status: Instant,
    last_progress: Instant,
    status: Status,
    /// Why the last haptic peer was refused (each reason is reported once in a row).
    last_refusal: Option<String>,
    /// Lockstep: the newest sequence received (accepted or refused: each is answered),
    /// per tool.
    received_seq: Vec<(u32, u64)>,
    /// Lockstep: the newest sequence stepped for, per tool.
    stepped_seq: Vec<(u32, u64)>,
}

impl<'a> ServeLoop<'a> {
    /// The loop's state before its first pass.
    fn new(
        sim: &'a mut Simulation,
        endpoint: &'a mut CoreEndpoint,
        options: &'a ServeOptions,
        journal: Option<&'a mut JournalWriter>,
    ) -> Self {
        let journal = Journaling {
            writer: journal,
            error: None,
        };
        let start = Instant::now();
        let last_seq: Vec<(u32, u64)> = sim.tool_ids().into_iter().map(|id| (id, 0)).collect();
        let dt = sim.scene().parameters().dt as f64;
        let status = Status::new(Role::Core, endpoint.hello().instance_id);
        Self {
            journal,
            start,
            report: ServeReport::default(),
            states: Vec::with_capacity(8),
            received_seq: last_seq.clone(),
            stepped_seq: last_seq.clone(),
            last_seq,
            ended: Vec::new(),
            ended_at: None,
            restarts: 0,
            dt,
            sim_time: 0.0,
            last_status: Instant::now(),
            last_progress: Instant::now(),
            status,
            last_refusal: None,
            sim,
            endpoint,
            options,
        }
    }

    /// One pass of the loop; `Some(reason)` when the loop ends here.
    fn pass(&mut self, stop: &dyn Fn() -> bool) -> anyhow::Result<Option<&'static str>> {
        if stop() {
            return Ok(Some("stopped by signal"));
        }
        let elapsed = self.start.elapsed();
        if self.options.duration.is_some_and(|d| elapsed >= d) {
            return Ok(Some("duration reached"));
        }
        self.poll_peer(elapsed)?;
        self.receive()?;
        let due = self.step_if_due()?;
        self.publish_forces(due)?;
        let core_ns = now_ns(self.start);
        self.journal.with(|j| j.tick(self.sim, core_ns));
        self.publish_status();
        self.print_progress();
        Ok(self.stroke_settled().then_some("stroke ended"))
    }

    /// Polls the handshake; fails when no peer connected within the connect timeout.
    fn poll_peer(&mut self, elapsed: Duration) -> anyhow::Result<()> {
        match self.endpoint.poll_handshake() {
            Ok(PeerState::Connected(_)) => self.report.peer_connected = true,
            Ok(_) => {}
            // A mismatched peer is refused (it gets the same error on its side) and
            // reported once; the core keeps serving for a peer of the right version.
            Err(e) => {
                let msg = e.to_string();
                if self.last_refusal.as_deref() != Some(msg.as_str()) {
                    eprintln!("incise serve: refused a haptic peer: {msg}");
                    self.report.peers_refused += 1;
                    self.last_refusal = Some(msg);
                }
            }
        }
        if !self.report.peer_connected
            && let Some(t) = self.options.connect_timeout
            && elapsed >= t
        {
            anyhow::bail!("no haptic process connected within {:.1} s", t.as_secs_f64());
        }
        Ok(())
    }

    /// Takes the newest tool states, reacquires the tools after a haptic restart, and
    /// applies each state.
    fn receive(&mut self) -> anyhow::Result<()> {
        self.endpoint
            .latest_tool_states(&mut self.states)
            .context("receiving tool states")?;
        let c = self.endpoint.counters();
        if c.peer_restarts != self.restarts {
            self.restarts = c.peer_restarts;
            self.sim.reacquire_tools();
            let step = self.sim.totals().steps;
            let core_ns = now_ns(self.start);
            self.journal
                .with(|j| j.record(&Record::Reacquire { step, core_ns }));
        }
        let states = std::mem::take(&mut self.states);
        for s in &states {
            self.apply(s);
        }
        self.states = states;
        Ok(())
    }

    /// Applies one tool state (pose, then jaw), journals it, and notes its sequence and
    /// whether its stroke ended.
    fn apply(&mut self, s: &ToolState) {
        let pose = Pose {
            position: Vec3::from_array(s.position),
            orientation: Quat::from_array(s.orientation),
        };
        // Pose, then jaw (scissors, loop); replay applies them in the same order.
        let result = self
            .sim
            .set_tool_pose(s.tool_id, pose)
            .and_then(|()| self.sim.set_tool_jaw(s.tool_id, s.jaw));
        let accepted = result.is_ok();
        if let Some(e) = self.received_seq.iter_mut().find(|e| e.0 == s.tool_id) {
            e.1 = e.1.max(s.sequence);
        }
        if let Err(e) = result {
            self.report.last_pose_refusal = Some(e.to_string());
        }
        let step = self.sim.totals().steps;
        let core_ns = now_ns(self.start);
        self.journal
            .with(|j| j.record(&Record::pose(step, core_ns, s, accepted)));
        if !accepted {
            self.report.poses_refused += 1;
            return;
        }
        if let Some(e) = self.last_seq.iter_mut().find(|e| e.0 == s.tool_id) {
            e.1 = s.sequence;
        }
        if s.buttons & buttons::STROKE_END != 0 && !self.ended.contains(&s.tool_id) {
            self.ended.push(s.tool_id);
        }
    }

    /// Steps when a step is due (returning whether it was): never ahead of the wall
    /// clock, or in lockstep once per new sequence.
    fn step_if_due(&mut self) -> anyhow::Result<bool> {
        // Never run ahead of the wall clock: simulated time follows real time. In lockstep,
        // step once per new sequence instead.
        let due = if self.options.lockstep {
            let fresh = self.received_seq != self.stepped_seq;
            self.stepped_seq.clone_from(&self.received_seq);
            fresh
        } else {
            self.sim_time <= self.start.elapsed().as_secs_f64()
        };
        if due {
            self.step()?;
        } else {
            std::thread::yield_now();
        }
        Ok(due)
    }

    /// One simulation step: a rejection is journaled and ends the session; fallbacks are
    /// reported and journaled.
    fn step(&mut self) -> anyhow::Result<()> {
        let step = self.sim.totals().steps;
        if let Err(e) = self.sim.step() {
            self.journal_failure(&e);
            return Err(e.into());
        }
        for ev in self.sim.take_fallback_events() {
            let reason = ev.reason.to_string();
            eprintln!(
                "incise serve: step {step}: object {} rolled back and put on {}: {reason}",
                ev.object, ev.fallback
            );
            let core_ns = now_ns(self.start);
            self.journal.with(|j| {
                j.record(&Record::Fallback {
                    step,
                    core_ns,
                    object: ev.object,
                    fallback: ev.fallback.to_string(),
                    reason: reason.clone(),
                })
            });
            self.report.fallbacks += 1;
            self.report.last_fallback = Some(reason);
        }
        self.report.lockstep_steps += u64::from(self.options.lockstep);
        self.sim_time += self.dt;
        Ok(())
    }

    /// Journals a rejected step (`failed`) and flushes.
    fn journal_failure(&mut self, e: &impl std::fmt::Display) {
        let step = self.sim.totals().steps;
        let core_ns = now_ns(self.start);
        let reason = format!("{e:#}");
        let hash = crate::journal::hex(self.sim.state_hash());
        self.journal.with(|j| {
            j.record(&Record::Failed {
                step,
                core_ns,
                reason,
                hash,
            })?;
            j.flush()
        });
    }

    /// Publishes the force models: in lockstep one per tool answering a step, echoing the
    /// newest sequence received; free-running, the newest accepted one, every pass.
    fn publish_forces(&mut self, due: bool) -> anyhow::Result<()> {
        let answered = if self.options.lockstep {
            &self.received_seq
        } else {
            &self.last_seq
        };
        for &(id, seq) in answered {
            if self.options.lockstep && !due {
                break;
            }
            if seq == 0 {
                continue;
            }
            let f = self.sim.force(id).unwrap_or_default();
            let mut m = ForceModel::zero(id, seq);
            m.timestamp_ns = now_ns(self.start);
            m.f0 = f.f0;
            m.k = f.k;
            m.x0 = f.x0;
            m.max_force = f.max_force;
            m.contact_flags = if f.touching { contact::TOUCHING } else { 0 }
                | if f.cutting { contact::CUTTING } else { 0 }
                | if f.unstable { contact::UNSTABLE } else { 0 };
            self.endpoint
                .publish_force(&m)
                .context("publishing a force model")?;
        }
        Ok(())
    }

    /// Publishes the core's status every 50 ms.
    fn publish_status(&mut self) {
        if self.last_status.elapsed() < Duration::from_millis(50) {
            return;
        }
        self.last_status = Instant::now();
        let c = self.endpoint.counters();
        self.status.state = incise_ipc::wire::state::RUNNING;
        self.status.ticks = self.sim.totals().steps;
        self.status.messages_sent = c.force_models_sent;
        self.status.messages_received = c.tool_states_received;
        self.status.messages_rejected = c.tool_states_rejected;
        let _ = self.endpoint.publish_status(&self.status);
    }

    /// Prints a progress line every [`ServeOptions::progress_every`].
    fn print_progress(&mut self) {
        if let Some(every) = self.options.progress_every
            && self.last_progress.elapsed() >= every
        {
            self.last_progress = Instant::now();
            let t = self.sim.totals();
            eprintln!(
                "  t={:5.2}s steps={} cut={} created={} peer={}",
                self.start.elapsed().as_secs_f64(),
                t.steps,
                t.primitives_cut,
                t.primitives_created,
                if self.endpoint.peer_alive() { "up" } else { "down" }
            );
        }
    }

    /// Whether every tool's stroke has ended and the session has settled (with
    /// [`ServeOptions::exit_when_stroke_ends`]).
    fn stroke_settled(&mut self) -> bool {
        if !(self.options.exit_when_stroke_ends
            && !self.last_seq.is_empty()
            && self.last_seq.iter().all(|e| self.ended.contains(&e.0)))
        {
            return false;
        }
        let at = *self.ended_at.get_or_insert_with(Instant::now);
        // In lockstep the haptic loop's tail is steps too: serve until it is gone.
        if self.options.lockstep {
            !self.endpoint.peer_alive()
        } else {
            at.elapsed() >= self.options.settle
        }
    }

    /// Finishes the open cuts, ends the journal, says goodbye on the status channel and
    /// returns the report.
    fn finish(mut self) -> ServeReport {
        self.sim.finish();
        let core_ns = now_ns(self.start);
        let reason = &self.report.stop_reason;
        self.journal.with(|j| j.end(self.sim, core_ns, reason));
        let mut report = self.report;
        report.journal_records = self.journal.writer.as_ref().map_or(0, |w| w.records());
        report.journal_error = self.journal.error;
        let c = self.endpoint.counters();
        report.wall_seconds = self.start.elapsed().as_secs_f64();
        report.sim_rate_hz = self.sim.totals().steps as f64 / report.wall_seconds.max(1e-9);
        report.tool_states_received = c.tool_states_received;
        report.tool_states_rejected = c.tool_states_rejected;
        report.force_models_sent = c.force_models_sent;
        report.peer_restarts = c.peer_restarts;
        self.status.state = incise_ipc::wire::state::STOPPING;
        let _ = self.endpoint.publish_status(&self.status);
        report
    }
}
