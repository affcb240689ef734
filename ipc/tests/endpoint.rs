//! Real iceoryx2 shared memory, one process, unique session names per test.
//!
//! No test waits for time: each waits for an event (a hello, a message, a counter) under
//! [`HANG`], a bound that only catches hangs.

use std::time::Duration;

use incise_ipc::testing::{WaitBound, wait_until};
use incise_ipc::{
    CoreEndpoint, ForceModel, HandshakeError, HapticEndpoint, Hello, PROTOCOL_VERSION, PeerState, Role,
    ToolState, ToolStateError,
};

fn session(tag: &str) -> String {
    format!(
        "test-{tag}-{}-{}",
        std::process::id(),
        incise_ipc::wire::new_instance_id() % 1_000_000
    )
}

/// Longest any wait of these tests may take: it only catches hangs.
const HANG: Duration = Duration::from_secs(30);
/// Every wait of these tests: [`HANG`], a short sleep between polls.
const WAIT: WaitBound = WaitBound {
    limit: HANG,
    poll_every: Duration::from_micros(100),
};

fn haptic_hello(tool: u32) -> Hello {
    let mut h = Hello::new(Role::Haptic, &[tool]);
    h.max_force = 5.0;
    h.max_force_rate = 500.0;
    h
}

fn state(tool: u32, seq: u64, x: f32) -> ToolState {
    ToolState::new(tool, seq, [x, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], 0.0)
}

#[test]
fn tool_state_and_force_model_round_trip_between_two_threads() {
    let s = session("rt");
    let mut core = CoreEndpoint::open(&s).unwrap();
    let s2 = s.clone();
    let haptic = std::thread::spawn(move || {
        let mut h = HapticEndpoint::connect(&s2, haptic_hello(4)).unwrap();
        let peer = h.wait_for_peer(HANG).unwrap();
        assert_eq!(peer.role, Role::Core as u32);
        let mut answered = Vec::new();
        for seq in 1..=20u64 {
            h.publish_tool_state(&state(4, seq, seq as f32 * 0.01)).unwrap();
            let m = wait_until(&format!("answer to seq {seq}"), WAIT, || {
                h.receive_force_model().unwrap().filter(|m| m.sequence == seq)
            });
            answered.push(m);
        }
        answered
    });
    let hello = core.wait_for_peer(HANG).unwrap();
    assert_eq!(hello.tools(), &[4]);
    assert_eq!(hello.max_force, 5.0);
    let mut states = Vec::new();
    let mut last = 0;
    wait_until("tool state 20", WAIT, || {
        core.latest_tool_states(&mut states).unwrap();
        for st in &states {
            let mut m = ForceModel::zero(st.tool_id, st.sequence);
            m.f0 = [st.position[0], 1.0, 2.0];
            core.publish_force(&m).unwrap();
            last = st.sequence;
        }
        (last >= 20).then_some(())
    });
    let answered = haptic.join().unwrap();
    assert_eq!(answered.len(), 20);
    for (i, m) in answered.iter().enumerate() {
        assert_eq!(m.tool_id, 4);
        assert_eq!(m.f0, [(i + 1) as f32 * 0.01, 1.0, 2.0]);
        assert!(m.validate().is_ok());
    }
    assert_eq!(core.counters().tool_states_rejected, 0);
    assert!(core.peer_alive());
}

#[test]
fn version_mismatch_names_both_versions_on_both_sides() {
    let s = session("ver");
    let theirs = PROTOCOL_VERSION + 41;
    let mut core = CoreEndpoint::open_with_version(&s, theirs).unwrap();
    let mut haptic = HapticEndpoint::connect(&s, haptic_hello(0)).unwrap();
    let e = wait_until("mismatch report", WAIT, || {
        let _ = core.poll_handshake();
        haptic.poll_handshake().err()
    });
    assert_eq!(
        e,
        HandshakeError::VersionMismatch {
            ours: PROTOCOL_VERSION,
            theirs
        }
    );
    let text = e.to_string();
    assert!(
        text.contains(&format!("v{PROTOCOL_VERSION}")) && text.contains(&format!("v{theirs}")),
        "{text}"
    );
    let e = core.wait_for_peer(HANG).unwrap_err();
    assert_eq!(
        e,
        HandshakeError::VersionMismatch {
            ours: theirs,
            theirs: PROTOCOL_VERSION
        }
    );
    // No data crosses between the versions: a state of ours goes out first, then a marker
    // from a haptic endpoint of the core's version; once the core has the marker it has
    // drained everything on its tool-state service, and the marker is all there was.
    haptic.publish_tool_state(&state(0, 1, 0.0)).unwrap();
    let mut hello = haptic_hello(0);
    hello.header.protocol_version = theirs;
    let mut marker = HapticEndpoint::connect(&s, hello).unwrap();
    marker.publish_tool_state(&state(0, 77, 0.7)).unwrap();
    let mut out = Vec::new();
    wait_until("the marker", WAIT, || {
        (core.latest_tool_states(&mut out).unwrap() > 0).then_some(())
    });
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].sequence, 77);
    assert_eq!(core.counters().tool_states_received, 1);
}

#[test]
fn haptic_started_first_connects_and_a_restarted_haptic_reconnects() {
    let s = session("restart");
    let mut first = HapticEndpoint::connect(&s, haptic_hello(1)).unwrap();
    let _ = first.poll_handshake().unwrap();
    let mut core = CoreEndpoint::open(&s).unwrap();
    let h1 = wait_until("handshake", WAIT, || {
        let a = first.poll_handshake().unwrap();
        let b = core.poll_handshake().unwrap();
        match (a, b) {
            (PeerState::Connected(_), PeerState::Connected(h)) => Some(h),
            _ => None,
        }
    });
    assert_eq!(h1.instance_id, first.hello().instance_id);
    drop(first);
    let mut second = HapticEndpoint::connect(&s, haptic_hello(1)).unwrap();
    let id2 = second.hello().instance_id;
    assert_ne!(id2, h1.instance_id);
    wait_until("the restarted haptic side", WAIT, || {
        let _ = second.poll_handshake();
        matches!(core.poll_handshake(), Ok(PeerState::Connected(h)) if h.instance_id == id2).then_some(())
    });
    assert_eq!(core.counters().peer_restarts, 1);
    second.publish_tool_state(&state(1, 1, 0.5)).unwrap();
    let mut out = Vec::new();
    wait_until("its tool state", WAIT, || {
        (core.latest_tool_states(&mut out).unwrap() > 0).then_some(())
    });
    assert_eq!(out[0].position[0], 0.5);
}

#[test]
fn core_rejects_and_counts_malformed_tool_states_and_keeps_newest_per_tool() {
    let s = session("reject");
    let mut core = CoreEndpoint::open(&s).unwrap();
    let mut haptic = HapticEndpoint::connect(&s, haptic_hello(0)).unwrap();
    let mut nan = state(0, 1, 0.0);
    nan.position[2] = f32::NAN;
    let mut skew = state(1, 1, 0.0);
    skew.orientation = [0.0, 0.0, 0.5, 1.0];
    let mut badv = state(0, 2, 0.0);
    badv.header.protocol_version = 99;
    for m in [
        nan,
        skew,
        badv,
        state(0, 3, 0.1),
        state(1, 2, 0.2),
        state(0, 4, 0.3),
    ] {
        haptic.publish_tool_state(&m).unwrap();
    }
    let mut out = Vec::new();
    let mut newest = std::collections::HashMap::new();
    wait_until("all six states", WAIT, || {
        core.latest_tool_states(&mut out).unwrap();
        for st in &out {
            newest.insert(st.tool_id, st.sequence);
        }
        (core.counters().tool_states_received >= 6).then_some(())
    });
    assert_eq!(core.counters().tool_states_received, 6);
    assert_eq!(core.counters().tool_states_rejected, 3);
    assert!(matches!(
        core.last_rejection(),
        Some(ToolStateError::Header { .. })
    ));
    assert_eq!(newest.get(&0), Some(&4));
    assert_eq!(newest.get(&1), Some(&2));
}

#[test]
fn bad_session_names_are_refused() {
    assert!(CoreEndpoint::open("a/b").is_err());
    let e = HapticEndpoint::connect("", haptic_hello(0)).unwrap_err();
    assert!(e.to_string().contains("session name"));
}
