//! The stroke CSV: a tool trajectory sampled in time, shared by `incise cut` and the scripted
//! haptic device.
//!
//! Format (one header line, then one sample per line, blank lines ignored):
//!
//! ```text
//! t,px,py,pz,qx,qy,qz,qw,jaw
//! 0.0,0.0,0.1,0.0,0,0,0,1,0
//! 0.5,0.2,0.1,0.0,0,0,0,1,0
//! ```
//!
//! `t` in seconds, strictly increasing; `px..pz` in mesh units; `qx..qw` a unit quaternion
//! (normalised when within 1e-3 of unit length, rejected otherwise); `jaw` in radians. Start with
//! [`read_stroke`] / [`parse_stroke`] and [`sample_at`].

use std::path::{Path, PathBuf};

/// The exact header line of a stroke CSV.
pub const STROKE_HEADER: &str = "t,px,py,pz,qx,qy,qz,qw,jaw";

/// Column names in file order (1-based column `i` is `STROKE_COLUMNS[i - 1]`).
pub const STROKE_COLUMNS: [&str; 9] = ["t", "px", "py", "pz", "qx", "qy", "qz", "qw", "jaw"];

/// Largest accepted deviation of a quaternion's norm from 1 before normalisation.
pub const QUATERNION_NORM_TOLERANCE: f32 = 1e-3;

/// One sample of a tool trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrokeSample {
    /// Time in seconds from the start of the stroke.
    pub t: f64,
    /// Tool origin in mesh units.
    pub position: [f32; 3],
    /// Unit quaternion `[x, y, z, w]` (normalised by the parser).
    pub orientation: [f32; 4],
    /// Jaw angle in radians (scissors, loop); ignored by a scalpel.
    pub jaw: f32,
}

/// Why a stroke CSV could not be read. Lines and columns are 1-based.
#[derive(Debug, thiserror::Error)]
pub enum StrokeError {
    /// The file could not be read.
    #[error("cannot read stroke file {path}: {cause}")]
    Io { path: PathBuf, cause: std::io::Error },
    /// The file holds no header line.
    #[error("stroke file is empty (expected header `{STROKE_HEADER}`)")]
    Empty,
    /// The first line is not the stroke header.
    #[error("line 1: header is `{found}`, expected exactly `{STROKE_HEADER}`")]
    BadHeader { found: String },
    /// A data line does not have nine fields.
    #[error("line {line}: expected 9 comma-separated fields, found {found}")]
    WrongFieldCount { line: usize, found: usize },
    /// A field is not a number.
    #[error("line {line}, column {column} ({name}): `{text}` is not a number")]
    BadNumber {
        line: usize,
        column: usize,
        name: &'static str,
        text: String,
    },
    /// A field is NaN or infinite.
    #[error("line {line}, column {column} ({name}): value is not finite")]
    NonFinite {
        line: usize,
        column: usize,
        name: &'static str,
    },
    /// `t` does not increase strictly.
    #[error("line {line}, column 1 (t): time {t} does not increase after {previous}")]
    NonMonotonicTime { line: usize, t: f64, previous: f64 },
    /// The quaternion is further than [`QUATERNION_NORM_TOLERANCE`] from unit length.
    #[error("line {line}, columns 5-8 (qx,qy,qz,qw): quaternion norm {norm} is not 1 (tolerance 1e-3)")]
    NonUnitQuaternion { line: usize, norm: f32 },
    /// A header but no data lines.
    #[error("stroke file has a header but no samples")]
    NoSamples,
}

/// Reads and validates a stroke CSV file.
///
/// # Examples
///
/// ```no_run
/// let stroke = incise_ipc::stroke::read_stroke("data/strokes/scalpel.csv")?;
/// println!("{} samples over {} s", stroke.len(), stroke.last().unwrap().t);
/// # Ok::<(), incise_ipc::stroke::StrokeError>(())
/// ```
pub fn read_stroke(path: impl AsRef<Path>) -> Result<Vec<StrokeSample>, StrokeError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|cause| StrokeError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    parse_stroke(&text)
}

/// Parses and validates stroke CSV text (see the module docs for the format).
///
/// # Examples
///
/// ```
/// use incise_ipc::stroke::parse_stroke;
/// let s = parse_stroke("t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1,0\n1,1,0,0,0,0,0,1,0\n")?;
/// assert_eq!(s.len(), 2);
/// assert!(parse_stroke("t,px,py,pz,qx,qy,qz,qw,jaw\n0,NaN,0,0,0,0,0,1,0\n").is_err());
/// # Ok::<(), incise_ipc::stroke::StrokeError>(())
/// ```
pub fn parse_stroke(text: &str) -> Result<Vec<StrokeSample>, StrokeError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().enumerate();
    skip_header(&mut lines)?;
    let mut out: Vec<StrokeSample> = Vec::new();
    for (index, raw) in lines {
        if raw.trim().is_empty() {
            continue;
        }
        let sample = parse_line(index + 1, raw)?;
        if let Some(prev) = out.last()
            && sample.t <= prev.t
        {
            return Err(StrokeError::NonMonotonicTime {
                line: index + 1,
                t: sample.t,
                previous: prev.t,
            });
        }
        out.push(sample);
    }
    if out.is_empty() {
        return Err(StrokeError::NoSamples);
    }
    Ok(out)
}

/// Takes the first non-blank line of `lines`, which must be [`STROKE_HEADER`].
fn skip_header<'a>(lines: &mut impl Iterator<Item = (usize, &'a str)>) -> Result<(), StrokeError> {
    let header = loop {
        match lines.next() {
            None => return Err(StrokeError::Empty),
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((_, l)) => break l.trim(),
        }
    };
    if header != STROKE_HEADER {
        return Err(StrokeError::BadHeader {
            found: header.to_string(),
        });
    }
    Ok(())
}

/// Parses the sample on line `line` (1-based), `raw`.
fn parse_line(line: usize, raw: &str) -> Result<StrokeSample, StrokeError> {
    let fields: Vec<&str> = raw.split(',').map(str::trim).collect();
    if fields.len() != 9 {
        return Err(StrokeError::WrongFieldCount {
            line,
            found: fields.len(),
        });
    }
    let mut v = [0f64; 9];
    for (i, text) in fields.iter().enumerate() {
        v[i] = parse_field(line, i, text)?;
    }
    let q = [v[4] as f32, v[5] as f32, v[6] as f32, v[7] as f32];
    let norm = q.iter().map(|c| c * c).sum::<f32>().sqrt();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(StrokeError::NonUnitQuaternion { line, norm });
    }
    Ok(StrokeSample {
        t: v[0],
        position: [v[1] as f32, v[2] as f32, v[3] as f32],
        orientation: q.map(|c| c / norm),
        jaw: v[8] as f32,
    })
}

/// Parses field `i` (0-based) of line `line`, `text`: a number, finite (and, but for `t`,
/// finite as `f32`).
fn parse_field(line: usize, i: usize, text: &str) -> Result<f64, StrokeError> {
    let (column, name) = (i + 1, STROKE_COLUMNS[i]);
    let x: f64 = text.parse().map_err(|_| StrokeError::BadNumber {
        line,
        column,
        name,
        text: text.to_string(),
    })?;
    if !x.is_finite() || (i > 0 && !(x as f32).is_finite()) {
        return Err(StrokeError::NonFinite { line, column, name });
    }
    Ok(x)
}

/// Writes samples as stroke CSV text (the inverse of [`parse_stroke`]).
pub fn format_stroke(samples: &[StrokeSample]) -> String {
    let mut s = String::with_capacity(64 * (samples.len() + 1));
    s.push_str(STROKE_HEADER);
    s.push('\n');
    for p in samples {
        let [x, y, z] = p.position;
        let [qx, qy, qz, qw] = p.orientation;
        s.push_str(&format!("{},{x},{y},{z},{qx},{qy},{qz},{qw},{}\n", p.t, p.jaw));
    }
    s
}

/// The pose at time `t`: linear in position and jaw, normalised-linear (nlerp, shortest arc) in
/// orientation, clamped to the first/last sample outside the stroke. `None` for an empty slice.
///
/// `samples` must be sorted by `t` (as [`parse_stroke`] guarantees); no allocation.
///
/// # Examples
///
/// ```
/// use incise_ipc::stroke::{parse_stroke, sample_at};
/// let s = parse_stroke("t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1,0\n1,2,0,0,0,0,0,1,0\n")?;
/// assert_eq!(sample_at(&s, 0.25).unwrap().position, [0.5, 0.0, 0.0]);
/// assert_eq!(sample_at(&s, 9.0).unwrap().position, [2.0, 0.0, 0.0]);
/// # Ok::<(), incise_ipc::stroke::StrokeError>(())
/// ```
pub fn sample_at(samples: &[StrokeSample], t: f64) -> Option<StrokeSample> {
    let first = samples.first()?;
    let last = samples.last()?;
    if t.is_nan() || t <= first.t {
        return Some(StrokeSample { t, ..*first });
    }
    if t >= last.t {
        return Some(StrokeSample { t, ..*last });
    }
    // First index with samples[i].t > t; 1 <= i < len here.
    let i = samples.partition_point(|s| s.t <= t);
    let (a, b) = (&samples[i - 1], &samples[i]);
    let u = ((t - a.t) / (b.t - a.t)) as f32;
    let lerp = |x: f32, y: f32| x + (y - x) * u;
    let dot: f32 = (0..4).map(|k| a.orientation[k] * b.orientation[k]).sum();
    let sign = if dot < 0.0 { -1.0 } else { 1.0 };
    let q: [f32; 4] = std::array::from_fn(|k| lerp(a.orientation[k], sign * b.orientation[k]));
    let n = q.iter().map(|c| c * c).sum::<f32>().sqrt();
    let orientation = if n > 1e-6 { q.map(|c| c / n) } else { a.orientation };
    Some(StrokeSample {
        t,
        position: [0, 1, 2].map(|k| lerp(a.position[k], b.position[k])),
        orientation,
        jaw: lerp(a.jaw, b.jaw),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "t,px,py,pz,qx,qy,qz,qw,jaw\n\
        0.0,0,0,0,0,0,0,1,0\n\
        0.5,1,2,3,0,0,0.7071068,0.7071068,0.2\n\
        \n\
        1.0,2,4,6,0,0,1,0,0.4\n";

    #[test]
    fn good_file_parses_with_normalised_quaternions() {
        let s = parse_stroke(GOOD).unwrap();
        assert_eq!(s.len(), 3);
        assert_eq!(s[1].position, [1.0, 2.0, 3.0]);
        for p in &s {
            let n: f32 = p.orientation.iter().map(|c| c * c).sum();
            assert!((n - 1.0).abs() < 1e-6);
        }
        let again = parse_stroke(&format_stroke(&s)).unwrap();
        assert_eq!(again, s);
    }

    #[test]
    fn slightly_off_unit_quaternion_is_normalised_and_far_off_is_rejected() {
        let near = "t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1.0005,0\n";
        assert_eq!(parse_stroke(near).unwrap()[0].orientation, [0.0, 0.0, 0.0, 1.0]);
        let far = "t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1,0\n1,0,0,0,0,0,0,1.1,0\n";
        let e = parse_stroke(far).unwrap_err();
        assert!(matches!(e, StrokeError::NonUnitQuaternion { line: 3, .. }), "{e}");
        assert!(e.to_string().contains("line 3"));
    }

    #[test]
    fn errors_name_line_and_column() {
        let h = STROKE_HEADER;
        let nan = format!("{h}\n0,0,0,0,0,0,0,1,0\n1,0,NaN,0,0,0,0,1,0\n");
        let e = parse_stroke(&nan).unwrap_err();
        assert!(
            matches!(
                e,
                StrokeError::NonFinite {
                    line: 3,
                    column: 3,
                    name: "py"
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("line 3, column 3 (py)"));
        let bad = format!("{h}\n0,0,0,0,0,0,0,1,abc\n");
        let e = parse_stroke(&bad).unwrap_err();
        assert!(
            matches!(
                e,
                StrokeError::BadNumber {
                    line: 2,
                    column: 9,
                    ..
                }
            ),
            "{e}"
        );
        let inf = format!("{h}\n0,0,0,1e300,0,0,0,1,0\n");
        assert!(matches!(
            parse_stroke(&inf).unwrap_err(),
            StrokeError::NonFinite { column: 4, .. }
        ));
        let short = format!("{h}\n0,0,0,0,0,0,1,0\n");
        assert!(matches!(
            parse_stroke(&short).unwrap_err(),
            StrokeError::WrongFieldCount { line: 2, found: 8 }
        ));
        let back = format!("{h}\n0,0,0,0,0,0,0,1,0\n0.5,0,0,0,0,0,0,1,0\n0.5,0,0,0,0,0,0,1,0\n");
        assert!(matches!(
            parse_stroke(&back).unwrap_err(),
            StrokeError::NonMonotonicTime { line: 4, .. }
        ));
    }

    #[test]
    fn empty_headerless_and_sampleless_files_are_rejected() {
        assert!(matches!(parse_stroke("").unwrap_err(), StrokeError::Empty));
        assert!(matches!(parse_stroke("\n \n").unwrap_err(), StrokeError::Empty));
        assert!(matches!(
            parse_stroke("t,x,y,z\n0,0,0,0\n").unwrap_err(),
            StrokeError::BadHeader { .. }
        ));
        assert!(matches!(
            parse_stroke("t,px,py,pz,qx,qy,qz,qw,jaw\n").unwrap_err(),
            StrokeError::NoSamples
        ));
        let e = read_stroke("/nonexistent/stroke.csv").unwrap_err();
        assert!(e.to_string().contains("/nonexistent/stroke.csv"));
    }

    #[test]
    fn sample_at_interpolates_and_clamps() {
        let s = parse_stroke(GOOD).unwrap();
        assert_eq!(sample_at(&[], 0.0), None);
        assert_eq!(sample_at(&s, -1.0).unwrap().position, s[0].position);
        assert_eq!(sample_at(&s, f64::NAN).unwrap().position, s[0].position);
        assert_eq!(sample_at(&s, 5.0).unwrap().position, s[2].position);
        let m = sample_at(&s, 0.75).unwrap();
        assert_eq!(m.position, [1.5, 3.0, 4.5]);
        assert!((m.jaw - 0.3).abs() < 1e-6);
        // Halfway between 90 deg and 180 deg about z: 135 deg.
        let half = (135f32.to_radians() / 2.0).sin();
        assert!((m.orientation[2] - half).abs() < 2e-3, "{:?}", m.orientation);
        // Exactly at a knot returns the knot.
        assert_eq!(sample_at(&s, 0.5).unwrap().position, s[1].position);
    }

    #[test]
    fn sample_at_takes_the_shortest_arc() {
        let h = STROKE_HEADER;
        let s = parse_stroke(&format!("{h}\n0,0,0,0,0,0,0,1,0\n1,0,0,0,0,0,0,-1,0\n")).unwrap();
        let m = sample_at(&s, 0.5).unwrap();
        assert!((m.orientation[3].abs() - 1.0).abs() < 1e-6);
    }
}
