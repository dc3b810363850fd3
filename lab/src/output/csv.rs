//! `series.csv`: one row per output period, columns:
//!
//! | column | unit | meaning |
//! |---|---|---|
//! | `t_s` | s | time |
//! | `master_{x,y,z}_cm`, `master_{phi,theta,psi}_rad` | cm, rad | master pose by FK of its encoders |
//! | `slave_{x,y,z}_cm`, `slave_{phi,theta,psi}_rad` | cm, rad | slave pose by FK of its encoders |
//! | `err_ctrl_…` | cm, rad | the controller's own error (figures 5.4, 5.6, …) |
//! | `err_fk_…` | cm, rad | master − slave by FK, live (figure 5.2; 5.5, 5.7, …) |
//! | `f_env_{x,y,z}_n`, `f_env_{phi,theta,psi}_nm` | N, N·m | wrench of the environment on the tool |
//! | `f_disp_…` | N, N·m | force displayed at the master |
//! | `energy_j` | J | channel energy E(k) at the ports (≥ 0 ⇔ passive so far) |
//! | `contact` | 0/1 | the tool touches the environment |
//! | `following` | 0/1 | the slave follows the master |
//!
//! φ θ ψ are yaw, pitch, roll (Z–Y–X, thesis (3.10)). Numbers are written in
//! Rust's shortest round-trip form (as `{}` writes them, by [`num::push_f64`]), so
//! the file is exact and reproducible.

use super::num;
use crate::error::LabError;
use crate::record::{AXES, Row};
use std::io::Write;
use std::path::Path;

/// The header line (without newline).
pub fn header() -> String {
    let mut cols = vec!["t_s".to_string()];
    for group in ["master", "slave", "err_ctrl", "err_fk"] {
        for (i, a) in AXES.iter().enumerate() {
            cols.push(format!("{group}_{a}_{}", if i < 3 { "cm" } else { "rad" }));
        }
    }
    for group in ["f_env", "f_disp"] {
        for (i, a) in AXES.iter().enumerate() {
            cols.push(format!("{group}_{a}_{}", if i < 3 { "n" } else { "nm" }));
        }
    }
    cols.push("energy_j".into());
    cols.push("contact".into());
    cols.push("following".into());
    cols.join(",")
}

/// Writes the rows as CSV to `w`: each line is laid out in a byte buffer with
/// [`num::push_f64`] (what `{}` writes, without `fmt`) and the buffer goes out in
/// chunks of about 64 KiB.
pub fn write_rows<W: Write>(w: &mut W, rows: &[Row]) -> std::io::Result<()> {
    const CHUNK: usize = 64 * 1024;
    let mut buf = Vec::with_capacity(CHUNK + 1024);
    buf.extend_from_slice(header().as_bytes());
    buf.push(b'\n');
    for r in rows {
        push_row(&mut buf, r);
        if buf.len() >= CHUNK {
            w.write_all(&buf)?;
            buf.clear();
        }
    }
    w.write_all(&buf)
}

/// A row's vector columns in the header's order: master, slave, the two
/// errors, the environment's and the displayed force.
fn vector_columns(r: &Row) -> impl Iterator<Item = &f64> {
    r.master
        .iter()
        .chain(&r.slave)
        .chain(&r.err_ctrl)
        .chain(&r.err_fk)
        .chain(&r.f_env)
        .chain(&r.f_display)
}

/// Appends one row (with its newline) to `buf`.
fn push_row(buf: &mut Vec<u8>, r: &Row) {
    num::push_f64(buf, r.t);
    for &v in vector_columns(r) {
        buf.push(b',');
        num::push_f64(buf, v);
    }
    buf.push(b',');
    num::push_f64(buf, r.energy_j);
    buf.extend_from_slice(match (r.contact, r.following) {
        (false, false) => b",0,0\n",
        (false, true) => b",0,1\n",
        (true, false) => b",1,0\n",
        (true, true) => b",1,1\n",
    });
}

/// Writes `series.csv` at `path`.
pub fn write_file(path: &Path, rows: &[Row]) -> Result<(), LabError> {
    let err = |source| LabError::Write {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::create(path).map_err(err)?;
    write_rows(&mut f, rows).map_err(err)?;
    f.flush().map_err(err)
}

/// The writer before [`num::push_f64`]: `write!` with `{}` for every number. Kept
/// as the reference the fast writer must match byte for byte (the unit test) and
/// as the baseline of `cargo bench -p teleop-lab --bench lab`; not used to write.
#[doc(hidden)]
pub fn write_rows_with_fmt(w: &mut Vec<u8>, rows: &[Row]) {
    // Writing into a Vec cannot fail.
    let _ = writeln!(w, "{}", header());
    for r in rows {
        let _ = write!(w, "{}", r.t);
        for v in vector_columns(r) {
            let _ = write!(w, ",{v}");
        }
        let _ = writeln!(
            w,
            ",{},{},{}",
            r.energy_j, r.contact as u8, r.following as u8
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_row_has_as_many_fields_as_the_header() {
        let rows = [
            Row::default(),
            Row {
                t: 0.5,
                contact: true,
                ..Row::default()
            },
        ];
        let mut out = Vec::new();
        write_rows(&mut out, &rows).unwrap();
        let text = String::from_utf8(out).unwrap();
        let n = header().split(',').count();
        assert_eq!(n, 40);
        for line in text.lines() {
            assert_eq!(line.split(',').count(), n, "{line}");
        }
        assert!(text.lines().nth(2).unwrap().starts_with("0.5,"));
    }

    #[test]
    fn rows_are_written_byte_for_byte_as_fmt_writes_them() {
        let mut rng = teleop_core::rng::Rng::new(5);
        let mut rows = Vec::new();
        for k in 0..3000 {
            let mut v = [0.0; 37];
            for (i, x) in v.iter_mut().enumerate() {
                let scale = 10f64.powi((i as i32 % 13) - 8);
                *x = (rng.uniform() - 0.5) * scale;
            }
            v[k % 37] = [0.0, -0.0, 1.0, 1e-9, 1e17, f64::NAN][k % 6];
            let a = |o: usize| [v[o], v[o + 1], v[o + 2], v[o + 3], v[o + 4], v[o + 5]];
            rows.push(Row {
                t: k as f64 * 0.005,
                master: a(1),
                slave: a(7),
                err_ctrl: a(13),
                err_fk: a(19),
                f_env: a(25),
                f_display: a(31),
                energy_j: v[0],
                contact: k % 3 == 0,
                following: k % 5 != 0,
            });
        }
        let mut ours = Vec::new();
        write_rows(&mut ours, &rows).unwrap();
        let mut reference = Vec::new();
        write_rows_with_fmt(&mut reference, &rows);
        assert!(ours == reference);
    }
}
