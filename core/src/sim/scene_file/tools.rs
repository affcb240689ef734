//! The `[[tools]]` sections of a scene file, checked into [`ToolSpec`]s.

use super::*;

/// The specs of the `[[tools]]` sections, checked: known kinds, positive blade lengths
/// (default a quarter of the first object's diagonal, `first_diag`), unique ids and names.
pub(super) fn tool_specs(
    file: &SceneFile,
    first_diag: Option<f32>,
    base: &Path,
) -> Result<Vec<ToolSpec>, SceneBuildError> {
    let mut tools = Vec::new();
    for (i, t) in file.tools.iter().enumerate() {
        if !matches!(t.kind.as_str(), "scalpel" | "scissors" | "loop") {
            bail!(
                "[[tools]] #{i}: unknown kind {:?} (expected scalpel, scissors or loop)",
                t.kind
            );
        }
        let blade_length = t.blade_length.unwrap_or(0.25 * first_diag.unwrap_or(1.0));
        if !(blade_length.is_finite() && blade_length > 0.0) {
            bail!("[[tools]] #{i}: blade_length {blade_length} must be finite and > 0");
        }
        let id = t.id.unwrap_or(i as u32);
        if tools.iter().any(|x: &ToolSpec| x.id == id) {
            bail!("[[tools]] #{i}: tool id {id} is used twice");
        }
        tools.push(tool_spec(t, id, blade_length, base).map_err(|e| e.within(format!("[[tools]] #{i}")))?);
    }
    for (i, t) in tools.iter().enumerate() {
        if tools[..i].iter().any(|x| x.name == t.name) {
            bail!("[[tools]] #{i}: tool name {:?} is used twice", t.name);
        }
    }
    Ok(tools)
}

/// `v` where it is finite and positive, else an error naming `name`.
fn positive(name: &str, v: f32) -> Result<f32, SceneBuildError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(SceneBuildError::new(format!(
            "{name} = {v} must be finite and > 0"
        )))
    }
}

fn tool_spec(t: &ToolSection, id: u32, blade_length: f32, base: &Path) -> Result<ToolSpec, SceneBuildError> {
    let mut spec = ToolSpec::new(&t.kind, blade_length);
    spec.id = id;
    spec.name = t.name.clone().unwrap_or_else(|| id.to_string());
    set_jaw(t, &mut spec)?;
    set_loop(t, &mut spec)?;
    if let Some(v) = t.allowed_angle_deg {
        if !(v.is_finite() && (0.0..=90.0).contains(&v)) {
            bail!("allowed_angle_deg = {v} must be in [0, 90]");
        }
        spec.allowed_angle = v.to_radians();
    }
    if let Some(m) = &t.mesh {
        if t.kind != "scalpel" {
            bail!(
                "a tool mesh replaces a scalpel's edge; kind {:?} builds its own",
                t.kind
            );
        }
        spec.mesh = Some(base.join(m));
    }
    Ok(spec)
}

/// The jaw range of section `t` into `spec`, checked (`jaw_min < jaw_max`).
fn set_jaw(t: &ToolSection, spec: &mut ToolSpec) -> Result<(), SceneBuildError> {
    if let Some(v) = t.jaw_min {
        spec.jaw_min = v;
    }
    if let Some(v) = t.jaw_max {
        spec.jaw_max = positive("jaw_max", v)?;
    }
    if !(spec.jaw_min.is_finite() && spec.jaw_min < spec.jaw_max) {
        bail!(
            "jaw_min = {} must be finite and below jaw_max = {}",
            spec.jaw_min,
            spec.jaw_max
        );
    }
    Ok(())
}

/// The loop's edges, radius and wire stiffness of section `t` into `spec`, checked.
fn set_loop(t: &ToolSection, spec: &mut ToolSpec) -> Result<(), SceneBuildError> {
    if let Some(n) = t.edges {
        if !(3..=1000).contains(&n) {
            bail!("edges = {n} must be in 3..=1000");
        }
        spec.edges = n;
    }
    if let Some(v) = t.loop_radius {
        spec.loop_radius = positive("loop_radius", v)?;
    }
    if let Some(v) = t.wire_stiffness {
        spec.wire_stiffness = positive("wire_stiffness", v)?;
    }
    Ok(())
}
