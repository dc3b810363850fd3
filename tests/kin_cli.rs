//! `teleop kin` end to end: the real binary, JSON lines in and out.

use std::io::Write;
use std::process::{Command, Stdio};

fn run(args: &[&str], input: &str) -> Vec<serde_json::Value> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_teleop"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("teleop binary starts");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "teleop {args:?} failed");
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).expect("every output line is JSON"))
        .collect()
}

#[test]
fn crs_fk_answers_every_line_and_names_what_was_wrong() {
    let input = "{\"q\":[0,0,0,0,0,0]}\n{\"q\":[0.1,0.2]}\nnot json\n{\"q\":[0,0,\"x\",0,0,0]}\n{\"qq\":[0,0,0,0,0,0]}\n{\"q\":[0,0,0,0,0,1e400]}\n";
    let out = run(&["kin", "crs", "fk"], input);
    assert_eq!(out.len(), 6, "one output line per input line: {out:?}");
    let t = &out[0]["T"];
    assert!((t[0][3].as_f64().unwrap() - 45.72).abs() < 1e-9);
    assert!((t[2][3].as_f64().unwrap() - 63.5).abs() < 1e-9);
    assert_eq!(out[0]["J"].as_array().unwrap().len(), 6);
    assert!(out[1]["error"].as_str().unwrap().contains("6 numbers"));
    assert!(out[2]["error"].as_str().unwrap().contains("not JSON"));
    assert!(out[3]["error"].as_str().unwrap().contains("q[2]"));
    assert!(
        out[4]["error"]
            .as_str()
            .unwrap()
            .contains("unknown key `qq`")
    );
    let e = out[5]["error"].as_str().unwrap();
    assert!(e.contains("`q[5]` is not finite: 1e400"), "{e}");
}

#[test]
fn non_finite_joints_as_common_json_writers_spell_them_are_named() {
    // Python's json.dumps writes NaN and Infinity as bare tokens.
    let input = "{\"q\":[NaN,0,0,0,0,0]}\n{\"q\":[0,Infinity,0,0,0,0]}\n{\"q\":[0,0,-Infinity,0,0,0]}\n{\"T\":[[1,0,0,NaN],[0,1,0,0],[0,0,1,50],[0,0,0,1]]}\n{\"q\":[0,0,0,0,0,NaNx]}\n";
    let fk = run(&["kin", "crs", "fk"], input);
    assert_eq!(fk.len(), 5, "one output line per input line: {fk:?}");
    for (line, (idx, token)) in [(0, "NaN"), (1, "Infinity"), (2, "-Infinity")]
        .into_iter()
        .enumerate()
    {
        let e = fk[line]["error"].as_str().unwrap();
        assert!(
            e.contains(&format!("`q[{idx}]` is not finite: {token}")),
            "{e}"
        );
        assert!(fk[line].get("T").is_none());
    }
    assert!(fk[4]["error"].as_str().unwrap().contains("not JSON"));
    let ik = run(&["kin", "crs", "ik"], input);
    let e = ik[3]["error"].as_str().unwrap();
    assert!(e.contains("`T[0][3]` is not finite: NaN"), "{e}");
    let p = run(&["kin", "pantograph", "fk"], "{\"q\":[0,0,0,NaN,0,0,0]}\n");
    let e = p[0]["error"].as_str().unwrap();
    assert!(e.contains("`q[3]` is not finite: NaN"), "{e}");
}

#[test]
fn crs_ik_returns_all_branches_and_the_least_motion_one() {
    let fk = run(
        &["kin", "crs", "fk"],
        "{\"q\":[0.3,-0.4,0.5,1.0,0.8,-0.6]}\n",
    );
    let t = fk[0]["T"].to_string();
    let input = format!(
        "{{\"T\":{t},\"q_current\":[0.3,-0.4,0.5,1.0,0.8,-0.6]}}\n{{\"T\":[[1,0,0,200],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}}\n{{\"T\":[[2,0,0,0],[0,1,0,0],[0,0,1,50],[0,0,0,1]]}}\n"
    );
    let out = run(&["kin", "crs", "ik"], &input);
    let sols = out[0]["solutions"].as_array().unwrap();
    assert_eq!(sols.len(), 8);
    let best = out[0]["best"].as_u64().unwrap() as usize;
    let q: Vec<f64> = sols[best]["q"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (a, b) in q.iter().zip([0.3, -0.4, 0.5, 1.0, 0.8, -0.6]) {
        assert!((a - b).abs() < 1e-9, "best {q:?}");
    }
    for s in sols {
        assert!(["front", "back"].contains(&s["waist"].as_str().unwrap()));
        assert!(["up", "down"].contains(&s["elbow"].as_str().unwrap()));
        assert!(["flip", "noflip", "singular"].contains(&s["wrist"].as_str().unwrap()));
        assert!(s["feasible"].is_boolean());
    }
    assert!(out[1]["error"].as_str().unwrap().contains("unreachable"));
    assert!(out[2]["error"].as_str().unwrap().contains("orthonormal"));
}

#[test]
fn pantograph_ik_then_fk_returns_the_pose_and_faults_are_named() {
    use teleop_core::kinematics::pantograph::Pantograph;
    use teleop_core::kinematics::pose_to_rows;
    let home = Pantograph::default().home_pose();
    let t = serde_json::to_string(&pose_to_rows(&home)).unwrap();
    let ik = run(&["kin", "pantograph", "ik"], &format!("{{\"T\":{t}}}\n"));
    let q = ik[0]["q"].as_array().expect("home pose has an IK solution");
    assert_eq!(q.len(), 7);
    let fk = run(
        &["kin", "pantograph", "fk"],
        &format!("{{\"q\":{}}}\n{{\"q\":[0,0,0,0,0,0,0,0]}}\n", ik[0]["q"]),
    );
    let back = &fk[0]["T"];
    let rows = pose_to_rows(&home);
    for (i, row) in rows.iter().enumerate() {
        for (j, &x) in row.iter().enumerate() {
            assert!(
                (back[i][j].as_f64().unwrap() - x).abs() < 1e-9,
                "T[{i}][{j}]"
            );
        }
    }
    assert_eq!(fk[0]["JT"].as_array().unwrap().len(), 7);
    assert!(fk[0]["dexterous"].is_boolean());
    assert!(fk[1]["error"].as_str().unwrap().contains("7 numbers"));
}

#[test]
fn crs_ik_refuses_a_current_reading_beyond_the_joint_limits() {
    let fk = run(
        &["kin", "crs", "fk"],
        "{\"q\":[0.3,-0.4,0.5,1.0,0.8,-0.6]}\n",
    );
    let t = fk[0]["T"].to_string();
    let input = format!("{{\"T\":{t},\"q_current\":[20,-0.4,0.5,1.0,0.8,-0.6]}}\n");
    let out = run(&["kin", "crs", "ik"], &input);
    let e = out[0]["error"].as_str().unwrap();
    assert!(
        e.contains("current joint 1 at 20.0000 rad is outside its limits"),
        "{e}"
    );
}
