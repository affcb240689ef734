//! Minimal readers of the shared real meshes for the tests (TetGen `.node/.ele`, OBJ);
//! they return `None` when `/work/shared/data` is absent or a file does not parse.

use std::path::PathBuf;

use glam::Vec3;

/// The shared data folder, if present.
pub fn data_dir() -> Option<PathBuf> {
    let d = PathBuf::from("/work/shared/data");
    d.is_dir().then_some(d)
}

/// Reads `<stem>.node` / `<stem>.ele` (0- or 1-based, as the node file says).
pub fn load_tetgen(stem: &str) -> Option<(Vec<Vec3>, Vec<[u32; 4]>)> {
    let dir = data_dir()?;
    let node = std::fs::read_to_string(dir.join(format!("{stem}.node"))).ok()?;
    let ele = std::fs::read_to_string(dir.join(format!("{stem}.ele"))).ok()?;
    let rows = |s: &str| -> Vec<Vec<f64>> {
        s.lines()
            .map(|l| l.split('#').next().unwrap_or(""))
            .filter(|l| !l.trim().is_empty())
            .map(|l| l.split_whitespace().filter_map(|x| x.parse().ok()).collect())
            .collect()
    };
    let nodes = rows(&node);
    let first = nodes.get(1)?.first().copied()? as u32;
    let positions: Vec<Vec3> = nodes[1..]
        .iter()
        .map(|r| Vec3::new(r[1] as f32, r[2] as f32, r[3] as f32))
        .collect();
    let tets = rows(&ele)[1..]
        .iter()
        .map(|r| {
            [
                r[1] as u32 - first,
                r[2] as u32 - first,
                r[3] as u32 - first,
                r[4] as u32 - first,
            ]
        })
        .collect();
    Some((positions, tets))
}

/// Reads the vertices and (fan-triangulated) faces of an OBJ file.
pub fn load_obj(name: &str) -> Option<(Vec<Vec3>, Vec<[u32; 3]>)> {
    let text = std::fs::read_to_string(data_dir()?.join(name)).ok()?;
    let (mut p, mut t) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).filter_map(|x| x.parse().ok()).collect();
                p.push(Vec3::new(*c.first()?, *c.get(1)?, *c.get(2)?));
            }
            Some("f") => {
                let idx: Vec<u32> = it
                    .filter_map(|x| x.split('/').next()?.parse::<u32>().ok())
                    .map(|i| i - 1)
                    .collect();
                for k in 1..idx.len().saturating_sub(1) {
                    t.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Some((p, t))
}
