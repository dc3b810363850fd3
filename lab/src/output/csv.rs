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
//! Rust's shortest round-trip form, so the file is exact and reproducible.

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

/// Writes the rows as CSV to `w`.
pub fn write_rows<W: Write>(w: &mut W, rows: &[Row]) -> std::io::Result<()> {
    writeln!(w, "{}", header())?;
    for r in rows {
        write!(w, "{}", r.t)?;
        for v in r
            .master
            .iter()
            .chain(&r.slave)
            .chain(&r.err_ctrl)
            .chain(&r.err_fk)
            .chain(&r.f_env)
            .chain(&r.f_display)
        {
            write!(w, ",{v}")?;
        }
        writeln!(
            w,
            ",{},{},{}",
            r.energy_j, r.contact as u8, r.following as u8
        )?;
    }
    Ok(())
}

/// Writes `series.csv` at `path`.
pub fn write_file(path: &Path, rows: &[Row]) -> Result<(), LabError> {
    let err = |source| LabError::Write {
        path: path.to_path_buf(),
        source,
    };
    let f = std::fs::File::create(path).map_err(err)?;
    let mut w = std::io::BufWriter::new(f);
    write_rows(&mut w, rows).map_err(err)?;
    w.flush().map_err(err)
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
}
