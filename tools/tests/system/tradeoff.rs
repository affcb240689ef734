//! `incise tradeoff --quick --json`: the report's shape, and implicit Euler stable where
//! explicit Euler diverges.

use crate::common::{incise, scratch_dir};

use serde_json::Value;

#[test]
fn quick_tradeoff_reports_every_integrator_and_implicit_euler_survives_where_explicit_diverges() {
    let dir = scratch_dir("tradeoff");
    let json = dir.join("tradeoff.json");
    let png = dir.join("tradeoff.png");
    let out = incise()
        .args(["tradeoff", "--quick", "--json"])
        .arg(&json)
        .arg("--plot")
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("ns/node/step") && stdout.contains("stability limit of"),
        "{stdout}"
    );
    let png_bytes = std::fs::read(&png).unwrap();
    assert_eq!(&png_bytes[1..4], b"PNG");

    let report: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let problems = report["problems"].as_array().unwrap();
    let names: Vec<&str> = problems.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["hanging_sheet", "oscillating_block", "stiff_sheet"]);
    assert!(
        problems
            .iter()
            .any(|p| p["stiffness_ratio"].as_f64().unwrap() >= 1e4)
    );

    let all = [
        "explicit_euler",
        "semi_implicit_euler",
        "rk2",
        "rk4",
        "quasi_static",
        "ordered_quasi_static",
        "implicit_euler_cg",
        "implicit_euler_cholesky",
    ];
    let mut explicit_diverged_implicit_stable = 0;
    for p in problems {
        assert!(
            p["reference_uncertainty"].as_f64().unwrap() < 1e-6,
            "{}",
            p["name"]
        );
        let runs = p["runs"].as_array().unwrap();
        for name in all {
            assert!(
                runs.iter().any(|r| r["integrator"] == name),
                "{} lacks {name}",
                p["name"]
            );
        }
        for r in runs {
            for key in [
                "dt",
                "steps",
                "cost_ns_per_node_step",
                "diverged",
                "max_error",
                "energy_drift",
            ] {
                assert!(r.get(key).is_some(), "run lacks {key}: {r}");
            }
            assert!(r["cost_ns_per_node_step"].as_f64().unwrap() > 0.0);
            if r["diverged"] == false {
                assert!(r["max_error"].as_f64().unwrap().is_finite());
            }
        }
        // Same dt: explicit Euler diverged, both implicit solvers did not.
        for r in runs
            .iter()
            .filter(|r| r["integrator"] == "explicit_euler" && r["diverged"] == true)
        {
            let at = |n: &str| {
                runs.iter()
                    .find(|q| q["integrator"] == n && q["dt"] == r["dt"])
                    .unwrap()
            };
            if at("implicit_euler_cg")["diverged"] == false
                && at("implicit_euler_cholesky")["diverged"] == false
            {
                explicit_diverged_implicit_stable += 1;
            }
        }
        let limits = p["stability_limits"].as_array().unwrap();
        assert_eq!(limits.len(), 4);
        let beyond = p["implicit_beyond_limit"].as_array().unwrap();
        assert_eq!(beyond.len(), 4);
        for b in beyond {
            assert_eq!(b["diverged"], false, "{b}");
            assert!(b["times_explicit_limit"].as_f64().unwrap() >= 10.0);
        }
    }
    assert!(explicit_diverged_implicit_stable > 0);
    let _ = std::fs::remove_dir_all(&dir);
}
