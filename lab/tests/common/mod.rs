//! What the lab's output tests share: a fresh scratch folder per test process and
//! the whole output tree read back as (relative path, bytes), to compare runs
//! byte for byte.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// An empty folder `teleop-lab-<prefix>-<pid>-<tag>` under the system's temp
/// folder (removed first if an earlier run left it).
pub fn scratch(prefix: &str, tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("teleop-lab-{prefix}-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Every file under `dir` (path relative to `dir`, bytes), sorted by path.
pub fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}
