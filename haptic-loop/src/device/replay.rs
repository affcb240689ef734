use std::path::{Path, PathBuf};
use std::time::Duration;

use incise_ipc::wire::buttons;
use incise_ipc::{ToolState, validate::check_header, wire::MessageKind};

use super::{DeviceLimits, DeviceSample, HapticDevice};

/// Why a recording could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("cannot access recording {path}: {cause}")]
    Io { path: PathBuf, cause: std::io::Error },
    #[error("recording {path}: size {size} bytes is not a multiple of {record} (ToolState)")]
    BadSize {
        path: PathBuf,
        size: usize,
        record: usize,
    },
    #[error("recording {path}: record {index}: {error}")]
    BadRecord {
        path: PathBuf,
        index: usize,
        error: incise_ipc::validate::HeaderError,
    },
    #[error("recording {path} is empty")]
    Empty { path: PathBuf },
}

/// Writes tool states as a recording: the raw 72-byte `ToolState` records, back to back
/// (little-endian, as on the wire).
pub fn write_record(path: &Path, states: &[ToolState]) -> Result<(), ReplayError> {
    std::fs::write(path, bytemuck::cast_slice::<ToolState, u8>(states)).map_err(|cause| ReplayError::Io {
        path: path.to_path_buf(),
        cause,
    })
}

/// Reads a recording written by [`write_record`], checking every record's header.
pub fn read_record(path: &Path) -> Result<Vec<ToolState>, ReplayError> {
    let bytes = std::fs::read(path).map_err(|cause| ReplayError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let record = size_of::<ToolState>();
    if bytes.len() % record != 0 {
        return Err(ReplayError::BadSize {
            path: path.to_path_buf(),
            size: bytes.len(),
            record,
        });
    }
    if bytes.is_empty() {
        return Err(ReplayError::Empty {
            path: path.to_path_buf(),
        });
    }
    let states: Vec<ToolState> = bytes
        .chunks_exact(record)
        .map(bytemuck::pod_read_unaligned::<ToolState>)
        .collect();
    check_records(path, &states)?;
    Ok(states)
}

/// Checks the header of every record of `states`, read from `path`.
fn check_records(path: &Path, states: &[ToolState]) -> Result<(), ReplayError> {
    for (index, s) in states.iter().enumerate() {
        check_header(&s.header, MessageKind::ToolState, size_of::<ToolState>()).map_err(|error| {
            ReplayError::BadRecord {
                path: path.to_path_buf(),
                index,
                error,
            }
        })?;
    }
    Ok(())
}

/// Replays a recording tick by tick: the `i`-th `read` returns the pose, jaw and buttons of the
/// `i`-th recorded state, bit for bit (whatever the loop time), then holds the last one with
/// `finished` set.
#[derive(Debug, Clone)]
pub struct ReplayDevice {
    states: Vec<ToolState>,
    next: usize,
    limits: DeviceLimits,
}

impl ReplayDevice {
    /// A device replaying `states` (non-empty, e.g. from [`read_record`]).
    pub fn new(states: Vec<ToolState>, limits: DeviceLimits) -> Self {
        Self {
            states,
            next: 0,
            limits,
        }
    }

    /// Number of recorded ticks.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether the recording is empty.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }
}

impl HapticDevice for ReplayDevice {
    fn name(&self) -> &str {
        "replay"
    }
    fn limits(&self) -> DeviceLimits {
        self.limits
    }
    fn read(&mut self, _now: Duration) -> DeviceSample {
        let Some(last) = self.states.len().checked_sub(1) else {
            return DeviceSample {
                finished: true,
                ..DeviceSample::IDLE
            };
        };
        let i = self.next.min(last);
        self.next += 1;
        let s = &self.states[i];
        let finished = self.next > self.states.len();
        DeviceSample {
            position: s.position,
            orientation: s.orientation,
            jaw: s.jaw,
            buttons: if finished {
                s.buttons | buttons::STROKE_END
            } else {
                s.buttons
            },
            finished,
        }
    }
    fn apply_force(&mut self, _force: [f32; 3]) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recording_round_trips_and_replays_bit_exactly() {
        let dir = std::env::temp_dir().join(format!("incise-replay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rec.bin");
        let states: Vec<ToolState> = (1..=3)
            .map(|i| ToolState::new(0, i, [i as f32 * 0.1, 0.3, -0.7], [0.0, 0.6, 0.0, 0.8], 0.01))
            .collect();
        write_record(&path, &states).unwrap();
        let back = read_record(&path).unwrap();
        assert_eq!(back, states);
        let limits = DeviceLimits {
            max_force: 1.0,
            max_force_rate: 1.0,
        };
        let mut d = ReplayDevice::new(back, limits);
        for s in &states {
            let r = d.read(Duration::ZERO);
            assert_eq!(r.position.map(f32::to_bits), s.position.map(f32::to_bits));
            assert!(!r.finished);
        }
        assert!(d.read(Duration::ZERO).finished);
        std::fs::write(&path, [0u8; 10]).unwrap();
        assert!(matches!(
            read_record(&path),
            Err(ReplayError::BadSize { size: 10, .. })
        ));
        std::fs::write(&path, [0u8; 72]).unwrap();
        assert!(matches!(
            read_record(&path),
            Err(ReplayError::BadRecord { index: 0, .. })
        ));
        std::fs::remove_dir_all(&dir).ok();
    }
}
