//! IPC and haptic-loop benchmarks (custom harness; prints tables, runs in well under 2 minutes).
//!
//! 1. ToolState → ForceModel round trip between two pinned, polling threads, over iceoryx2 (the
//!    real `HapticEndpoint`/`CoreEndpoint`, validation included), a Unix socket pair and TCP
//!    loopback (nodelay), all non-blocking polling, same message bytes, measured in one run.
//! 2. Missed deadlines and period percentiles of the haptic loop (`run_loop` with a null device
//!    and an echoing fake core) against a bare reference loop of the same design (the same
//!    `RateControl`, nothing else), idle and with a CPU-burning thread on the other core (which,
//!    for the haptic loop, is also the fake core), SCHED_FIFO when permitted.
//!
//! `cargo bench -p incise-benches --bench ipc -j2`; env `INCISE_IPC_BENCH_N` (round trips per
//! transport, default 20000) and `INCISE_IPC_BENCH_SECS` (seconds per loop case, default 3).

use std::io::{ErrorKind, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use incise_haptic_loop::rate::{RateControl, pin_current_thread, run_fifo};
use incise_haptic_loop::stats::Histogram;
use incise_haptic_loop::{DeviceLimits, LoopConfig, NullDevice, run_loop};
use incise_ipc::{CoreEndpoint, ForceModel, HapticEndpoint, Hello, Role, ToolState};

fn env_or(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn session(tag: &str) -> String {
    format!("bench-{tag}-{}", std::process::id())
}

fn pin(core: usize) {
    if let Err(e) = pin_current_thread(core) {
        eprintln!("note: {e}");
    }
}

fn state(seq: u64) -> ToolState {
    ToolState::new(
        0,
        seq,
        [0.01 * (seq % 100) as f32, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        0.0,
    )
}

fn reply(s: &ToolState) -> ForceModel {
    let mut m = ForceModel::zero(s.tool_id, s.sequence);
    m.x0 = s.position;
    m.k[0] = -100.0;
    m
}

struct Rtt {
    median_us: f64,
    p99_us: f64,
    mean_us: f64,
    max_us: f64,
}

fn summarize(mut ns: Vec<u64>) -> Rtt {
    ns.sort_unstable();
    let q = |f: f64| ns[((f * ns.len() as f64).ceil() as usize).clamp(1, ns.len()) - 1] as f64 * 1e-3;
    Rtt {
        median_us: q(0.5),
        p99_us: q(0.99),
        mean_us: ns.iter().sum::<u64>() as f64 / ns.len() as f64 * 1e-3,
        max_us: *ns.last().unwrap() as f64 * 1e-3,
    }
}

fn rtt_iceoryx2(n: usize, warm: usize) -> Rtt {
    let s = session("rtt");
    let stop = Arc::new(AtomicBool::new(false));
    let (s2, stop2) = (s.clone(), stop.clone());
    let core = std::thread::spawn(move || {
        pin(1);
        let mut core = CoreEndpoint::open(&s2).unwrap();
        let mut states = Vec::with_capacity(8);
        while !stop2.load(Ordering::Relaxed) {
            core.latest_tool_states(&mut states).unwrap();
            for st in &states {
                core.publish_force(&reply(st)).unwrap();
            }
        }
    });
    pin(0);
    let mut h = HapticEndpoint::connect(&s, Hello::new(Role::Haptic, &[0])).unwrap();
    h.wait_for_peer(Duration::from_secs(10))
        .expect("core thread did not come up");
    let mut samples = Vec::with_capacity(n);
    for seq in 1..=(n + warm) as u64 {
        let t0 = Instant::now();
        h.publish_tool_state(&state(seq)).unwrap();
        loop {
            if let Some(m) = h.receive_force_model().unwrap()
                && m.sequence == seq
            {
                break;
            }
            std::hint::spin_loop();
        }
        if seq as usize > warm {
            samples.push(t0.elapsed().as_nanos() as u64);
        }
    }
    stop.store(true, Ordering::Relaxed);
    core.join().unwrap();
    summarize(samples)
}

/// Polling read of exactly `buf.len()` bytes from a non-blocking stream.
fn read_poll(s: &mut impl Read, buf: &mut [u8], stop: &AtomicBool) -> bool {
    let mut off = 0;
    while off < buf.len() {
        match s.read(&mut buf[off..]) {
            Ok(0) => return false,
            Ok(k) => off += k,
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                if stop.load(Ordering::Relaxed) {
                    return false;
                }
                std::hint::spin_loop();
            }
            Err(_) => return false,
        }
    }
    true
}

fn write_poll(s: &mut impl Write, mut buf: &[u8]) {
    while !buf.is_empty() {
        match s.write(buf) {
            Ok(k) => buf = &buf[k..],
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) => panic!("socket write failed: {e}"),
        }
    }
}

fn rtt_stream<S: Read + Write + Send + 'static>(mut hap: S, mut core: S, n: usize, warm: usize) -> Rtt {
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let t = std::thread::spawn(move || {
        pin(1);
        let mut buf = [0u8; size_of::<ToolState>()];
        while read_poll(&mut core, &mut buf, &stop2) {
            let st: ToolState = bytemuck::pod_read_unaligned(&buf);
            if st.validate().is_ok() {
                write_poll(&mut core, bytemuck::bytes_of(&reply(&st)));
            }
        }
    });
    pin(0);
    let never = AtomicBool::new(false);
    let mut buf = [0u8; size_of::<ForceModel>()];
    let mut samples = Vec::with_capacity(n);
    for seq in 1..=(n + warm) as u64 {
        let t0 = Instant::now();
        write_poll(&mut hap, bytemuck::bytes_of(&state(seq)));
        assert!(read_poll(&mut hap, &mut buf, &never));
        let m: ForceModel = bytemuck::pod_read_unaligned(&buf);
        assert_eq!(m.sequence, seq);
        if seq as usize > warm {
            samples.push(t0.elapsed().as_nanos() as u64);
        }
    }
    stop.store(true, Ordering::Relaxed);
    drop(hap);
    t.join().unwrap();
    summarize(samples)
}

fn rtt_uds(n: usize, warm: usize) -> Rtt {
    let (a, b) = std::os::unix::net::UnixStream::pair().unwrap();
    a.set_nonblocking(true).unwrap();
    b.set_nonblocking(true).unwrap();
    rtt_stream(a, b, n, warm)
}

fn rtt_tcp(n: usize, warm: usize) -> Rtt {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let a = std::net::TcpStream::connect(listener.local_addr().unwrap()).unwrap();
    let (b, _) = listener.accept().unwrap();
    for s in [&a, &b] {
        s.set_nodelay(true).unwrap();
        s.set_nonblocking(true).unwrap();
    }
    rtt_stream(a, b, n, warm)
}

/// Result of one loop case.
#[derive(Debug)]
struct LoopCase {
    ticks: u64,
    missed: u64,
    p50: f64,
    p99: f64,
    max: f64,
    rtt_p50: f64,
}

fn bare_loop(duration: Duration) -> LoopCase {
    let period = Duration::from_millis(1);
    let start = Instant::now();
    let mut rate = RateControl::new(period, Duration::from_micros(200), start);
    let mut h = Histogram::new(20_000);
    let (mut prev, mut missed, mut ticks) = (start, 0, 0);
    while prev.duration_since(start) < duration {
        let now = rate.wait();
        let us = now.duration_since(prev).as_secs_f64() * 1e6;
        if ticks > 0 {
            h.add(us);
            missed += u64::from(us > 1500.0);
        }
        prev = now;
        ticks += 1;
    }
    let s = h.summary();
    LoopCase {
        ticks,
        missed,
        p50: s.p50,
        p99: s.p99,
        max: s.max,
        rtt_p50: f64::NAN,
    }
}

fn haptic_loop(duration: Duration, session: &str) -> LoopCase {
    let mut config = LoopConfig::new(session);
    config.duration = Some(duration);
    let mut device = NullDevice::new(DeviceLimits {
        max_force: 5.0,
        max_force_rate: 500.0,
    });
    let r = run_loop(&config, &mut device, &|| false).unwrap();
    let s = r.stats.period.summary();
    LoopCase {
        ticks: r.stats.ticks,
        missed: r.stats.missed_deadlines,
        p50: s.p50,
        p99: s.p99,
        max: s.max,
        rtt_p50: r.stats.round_trip.quantile(0.5),
    }
}

/// The other-core thread: burns CPU flat out when `burn`, else sleeps 200 us between polls;
/// answers tool states when `session` is given.
fn spawn_other_core(
    burn: bool,
    session: Option<String>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        pin(1);
        let mut core = session.map(|s| CoreEndpoint::open(&s).unwrap());
        let mut states = Vec::with_capacity(8);
        let mut x = 1.0f64;
        while !stop.load(Ordering::Relaxed) {
            if burn {
                let t = Instant::now();
                while t.elapsed() < Duration::from_micros(100) {
                    x = std::hint::black_box(x * 1.000001 + 1e-9);
                }
            } else {
                std::thread::sleep(Duration::from_micros(200));
            }
            if let Some(c) = core.as_mut() {
                c.latest_tool_states(&mut states).unwrap();
                for st in &states {
                    c.publish_force(&reply(st)).unwrap();
                }
            }
        }
    })
}

fn loop_case(haptic: bool, burn: bool, duration: Duration, fifo: &mut Option<String>) -> LoopCase {
    let stop = Arc::new(AtomicBool::new(false));
    let s = session(if haptic { "loop" } else { "bare" });
    let other = spawn_other_core(burn, haptic.then(|| s.clone()), stop.clone());
    let run = || {
        if haptic {
            haptic_loop(duration, &s)
        } else {
            bare_loop(duration)
        }
    };
    let result = match run_fifo(Some(0), run) {
        Ok(r) => r,
        Err(e) => {
            *fifo = Some(e);
            pin(0);
            run()
        }
    };
    stop.store(true, Ordering::Relaxed);
    other.join().unwrap();
    result
}

fn main() {
    incise_ipc::quiet_iceoryx2_logging();
    let n = env_or("INCISE_IPC_BENCH_N", 20_000.0) as usize;
    let secs = env_or("INCISE_IPC_BENCH_SECS", 3.0);
    let warm = (n / 10).max(100);
    println!("## ToolState -> ForceModel round trip, two pinned polling threads, {n} round trips each\n");
    println!("| transport | median us | p99 us | mean us | max us |");
    println!("|---|---|---|---|---|");
    for (name, f) in [
        (
            "iceoryx2 (CoreEndpoint/HapticEndpoint)",
            rtt_iceoryx2 as fn(usize, usize) -> Rtt,
        ),
        ("Unix socket pair", rtt_uds),
        ("TCP loopback (nodelay)", rtt_tcp),
    ] {
        let r = f(n, warm);
        println!(
            "| {name} | {:.2} | {:.2} | {:.2} | {:.1} |",
            r.median_us, r.p99_us, r.mean_us, r.max_us
        );
    }
    let d = Duration::from_secs_f64(secs);
    let mut fifo = None;
    println!("\n## 1 kHz loop, {secs} s per case, loop pinned to core 0, other thread on core 1\n");
    println!(
        "| load on core 1 | loop | ticks | missed (>1.5 ms) | period p50 us | p99 us | max us | loop RTT p50 us |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for burn in [false, true] {
        for haptic in [false, true] {
            let c = loop_case(haptic, burn, d, &mut fifo);
            println!(
                "| {} | {} | {} | {} | {:.0} | {:.0} | {:.0} | {} |",
                if burn {
                    "CPU burner (+ fake core)"
                } else {
                    "idle (fake core polls every 200 us)"
                },
                if haptic {
                    "haptic run_loop"
                } else {
                    "bare reference"
                },
                c.ticks,
                c.missed,
                c.p50,
                c.p99,
                c.max,
                if c.rtt_p50.is_nan() {
                    "-".to_string()
                } else {
                    format!("{:.0}", c.rtt_p50)
                }
            );
        }
    }
    match fifo {
        Some(e) => println!("\nloop thread: {e}; ran at normal priority"),
        None => println!("\nloop thread: SCHED_FIFO"),
    }
}
