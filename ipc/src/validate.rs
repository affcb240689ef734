//! Checks run on every received message before it is used: a process never simulates or renders
//! a message that fails them (it counts it and drops it).

use crate::wire::{ForceModel, MessageHeader, MessageKind, PROTOCOL_VERSION, ToolState};

/// Largest accepted deviation of a wire quaternion's norm from 1.
pub const QUATERNION_TOLERANCE: f32 = 1e-3;
/// Largest accepted |jaw| in radians.
pub const JAW_LIMIT: f32 = std::f32::consts::PI;
/// Largest accepted |coordinate| of a position, mesh units.
pub const POSITION_LIMIT: f32 = 1.0e6;

/// A header that does not describe the expected message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum HeaderError {
    #[error("protocol version {found}, expected {expected}")]
    Version { expected: u32, found: u32 },
    #[error("message size {found} bytes, expected {expected}")]
    Size { expected: u32, found: u32 },
    #[error("message kind {found}, expected {expected}")]
    Kind { expected: u32, found: u32 },
}

/// Checks protocol version, size and kind of a header.
pub fn check_header(h: &MessageHeader, kind: MessageKind, size: usize) -> Result<(), HeaderError> {
    if h.protocol_version != PROTOCOL_VERSION {
        return Err(HeaderError::Version {
            expected: PROTOCOL_VERSION,
            found: h.protocol_version,
        });
    }
    if h.message_size != size as u32 {
        return Err(HeaderError::Size {
            expected: size as u32,
            found: h.message_size,
        });
    }
    if h.kind != kind as u32 {
        return Err(HeaderError::Kind {
            expected: kind as u32,
            found: h.kind,
        });
    }
    Ok(())
}

/// Why a received [`ToolState`] was rejected.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ToolStateError {
    #[error("tool state (tool {tool_id}, seq {sequence}): bad header: {error}")]
    Header {
        tool_id: u32,
        sequence: u64,
        error: HeaderError,
    },
    #[error("tool state (tool {tool_id}, seq {sequence}): {field} is not finite")]
    NonFinite {
        tool_id: u32,
        sequence: u64,
        field: &'static str,
    },
    #[error("tool state (tool {tool_id}, seq {sequence}): position beyond +-{POSITION_LIMIT}")]
    AbsurdPosition { tool_id: u32, sequence: u64 },
    #[error("tool state (tool {tool_id}, seq {sequence}): quaternion norm {norm} is not 1 (tolerance 1e-3)")]
    NonUnitQuaternion { tool_id: u32, sequence: u64, norm: f32 },
    #[error("tool state (tool {tool_id}, seq {sequence}): jaw {jaw} rad outside [-pi, pi]")]
    AbsurdJaw { tool_id: u32, sequence: u64, jaw: f32 },
    #[error("tool state (tool {tool_id}): sequence 0 is reserved")]
    ZeroSequence { tool_id: u32 },
}

/// Why a received [`ForceModel`] was rejected.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ForceModelError {
    #[error("force model (tool {tool_id}, seq {sequence}): bad header: {error}")]
    Header {
        tool_id: u32,
        sequence: u64,
        error: HeaderError,
    },
    #[error("force model (tool {tool_id}, seq {sequence}): {field} is not finite")]
    NonFinite {
        tool_id: u32,
        sequence: u64,
        field: &'static str,
    },
    #[error("force model (tool {tool_id}, seq {sequence}): max_force {max_force} is negative")]
    NegativeBound {
        tool_id: u32,
        sequence: u64,
        max_force: f32,
    },
}

fn all_finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl ToolState {
    /// Checks header, finiteness, unit quaternion (within 1e-3), jaw in [-pi, pi], position bounds.
    ///
    /// # Examples
    ///
    /// ```
    /// use incise_ipc::ToolState;
    /// let ok = ToolState::new(0, 1, [0.0; 3], [0.0, 0.0, 0.0, 1.0], 0.0);
    /// assert!(ok.validate().is_ok());
    /// let bad = ToolState::new(0, 1, [f32::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], 0.0);
    /// assert!(bad.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), ToolStateError> {
        let (tool_id, sequence) = (self.tool_id, self.sequence);
        check_header(&self.header, MessageKind::ToolState, size_of::<Self>()).map_err(|error| {
            ToolStateError::Header {
                tool_id,
                sequence,
                error,
            }
        })?;
        if sequence == 0 {
            return Err(ToolStateError::ZeroSequence { tool_id });
        }
        self.check_finite()?;
        self.check_ranges()
    }

    /// The first of position, orientation and jaw that is not finite, if any.
    #[inline]
    fn check_finite(&self) -> Result<(), ToolStateError> {
        let (tool_id, sequence) = (self.tool_id, self.sequence);
        let jaw = [self.jaw];
        for (field, v) in [
            ("position", &self.position[..]),
            ("orientation", &self.orientation[..]),
            ("jaw", &jaw[..]),
        ] {
            if !all_finite(v) {
                return Err(ToolStateError::NonFinite {
                    tool_id,
                    sequence,
                    field,
                });
            }
        }
        Ok(())
    }

    /// Position bounds, unit quaternion and jaw range, in that order (all finite).
    #[inline]
    fn check_ranges(&self) -> Result<(), ToolStateError> {
        let (tool_id, sequence) = (self.tool_id, self.sequence);
        if self.position.iter().any(|c| c.abs() > POSITION_LIMIT) {
            return Err(ToolStateError::AbsurdPosition { tool_id, sequence });
        }
        let norm = self.orientation.iter().map(|c| c * c).sum::<f32>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_TOLERANCE {
            return Err(ToolStateError::NonUnitQuaternion {
                tool_id,
                sequence,
                norm,
            });
        }
        if self.jaw.abs() > JAW_LIMIT {
            return Err(ToolStateError::AbsurdJaw {
                tool_id,
                sequence,
                jaw: self.jaw,
            });
        }
        Ok(())
    }
}

impl ForceModel {
    /// Checks header, finiteness of `f0`, `k`, `x0`, `max_force`, and `max_force >= 0`.
    pub fn validate(&self) -> Result<(), ForceModelError> {
        let (tool_id, sequence) = (self.tool_id, self.sequence);
        check_header(&self.header, MessageKind::ForceModel, size_of::<Self>()).map_err(|error| {
            ForceModelError::Header {
                tool_id,
                sequence,
                error,
            }
        })?;
        self.check_finite()?;
        if self.max_force < 0.0 {
            return Err(ForceModelError::NegativeBound {
                tool_id,
                sequence,
                max_force: self.max_force,
            });
        }
        Ok(())
    }

    /// The first of `f0`, `k`, `x0` and `max_force` that is not finite, if any.
    #[inline]
    fn check_finite(&self) -> Result<(), ForceModelError> {
        let (tool_id, sequence) = (self.tool_id, self.sequence);
        let bound = [self.max_force];
        for (field, v) in [
            ("f0", &self.f0[..]),
            ("k", &self.k[..]),
            ("x0", &self.x0[..]),
            ("max_force", &bound[..]),
        ] {
            if !all_finite(v) {
                return Err(ForceModelError::NonFinite {
                    tool_id,
                    sequence,
                    field,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> ToolState {
        ToolState::new(3, 7, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0], 0.5)
    }

    #[test]
    fn good_state_and_model_pass() {
        assert_eq!(good().validate(), Ok(()));
        assert_eq!(ForceModel::zero(3, 7).validate(), Ok(()));
    }

    #[test]
    fn a_force_bound_that_is_not_finite_or_negative_is_rejected() {
        let mut m = ForceModel::zero(3, 7);
        m.max_force = 0.8;
        assert_eq!(m.validate(), Ok(()));
        m.max_force = f32::NAN;
        assert_eq!(
            m.validate(),
            Err(ForceModelError::NonFinite {
                tool_id: 3,
                sequence: 7,
                field: "max_force"
            })
        );
        m.max_force = -1.0;
        let e = m.validate().unwrap_err();
        assert!(e.to_string().contains("max_force -1 is negative"), "{e}");
    }

    #[test]
    fn non_finite_pose_is_rejected() {
        let mut s = good();
        s.position[1] = f32::NAN;
        assert_eq!(
            s.validate(),
            Err(ToolStateError::NonFinite {
                tool_id: 3,
                sequence: 7,
                field: "position"
            })
        );
        let mut s = good();
        s.orientation[0] = f32::INFINITY;
        assert!(matches!(
            s.validate(),
            Err(ToolStateError::NonFinite {
                field: "orientation",
                ..
            })
        ));
        let mut s = good();
        s.jaw = f32::NAN;
        assert!(matches!(
            s.validate(),
            Err(ToolStateError::NonFinite { field: "jaw", .. })
        ));
        let mut s = good();
        s.position[0] = 1e7;
        assert!(matches!(s.validate(), Err(ToolStateError::AbsurdPosition { .. })));
    }

    #[test]
    fn non_unit_quaternion_and_absurd_jaw_are_rejected() {
        let mut s = good();
        s.orientation = [0.0, 0.0, 0.0, 1.0005];
        assert!(s.validate().is_ok(), "within tolerance");
        s.orientation = [0.0, 0.0, 0.0, 1.01];
        assert!(matches!(
            s.validate(),
            Err(ToolStateError::NonUnitQuaternion { .. })
        ));
        s.orientation = [0.0; 4];
        assert!(matches!(
            s.validate(),
            Err(ToolStateError::NonUnitQuaternion { .. })
        ));
        let mut s = good();
        s.jaw = 4.0;
        assert!(matches!(s.validate(), Err(ToolStateError::AbsurdJaw { .. })));
    }

    #[test]
    fn bad_header_is_rejected() {
        let mut s = good();
        s.header.protocol_version = PROTOCOL_VERSION + 1;
        let e = s.validate().unwrap_err();
        assert!(matches!(
            e,
            ToolStateError::Header {
                error: HeaderError::Version { .. },
                ..
            }
        ));
        assert!(
            e.to_string()
                .contains(&format!("protocol version {}", PROTOCOL_VERSION + 1))
        );
        let mut s = good();
        s.header.message_size = 64;
        assert!(matches!(
            s.validate(),
            Err(ToolStateError::Header {
                error: HeaderError::Size { .. },
                ..
            })
        ));
        let mut s = good();
        s.header.kind = MessageKind::ForceModel as u32;
        assert!(matches!(
            s.validate(),
            Err(ToolStateError::Header {
                error: HeaderError::Kind { .. },
                ..
            })
        ));
        let mut s = good();
        s.sequence = 0;
        assert!(matches!(
            s.validate(),
            Err(ToolStateError::ZeroSequence { tool_id: 3 })
        ));
        let mut m = ForceModel::zero(1, 2);
        m.k[4] = f32::NAN;
        assert!(matches!(
            m.validate(),
            Err(ForceModelError::NonFinite { field: "k", .. })
        ));
        let mut m = ForceModel::zero(1, 2);
        m.header.protocol_version = 0;
        assert!(m.validate().is_err());
    }

    #[test]
    fn wire_bytes_round_trip_through_bytemuck() {
        let s = good();
        let bytes = bytemuck::bytes_of(&s);
        assert_eq!(bytes.len(), 72);
        let back: ToolState = bytemuck::pod_read_unaligned(bytes);
        assert_eq!(back, s);
    }
}
