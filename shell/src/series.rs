//! The per-tick series a site writes (`--series FILE`): one CSV row per tick, from
//! the snapshots, for `teleop demo`'s merge, plots and passivity check. Written on
//! the async side through a buffered writer; columns in [`HEADER`].

use crate::snapshot::{Snapshot, mode_name};
use std::io::Write;

/// The CSV header.
pub const HEADER: &str = "t_ns,tick,mode,link,estop,port_energy_j,x,y,z,yaw,pitch,roll,fx,fy,fz,env_fx,env_fy,env_fz,contact,err_x,err_y,err_z,rtt_us,since_packet_us,accepted,lost,buffer_fill,period_ns,compute_ns,device_ns,deadline_misses";

/// Writes rows.
pub struct SeriesWriter {
    out: std::io::BufWriter<std::fs::File>,
}

impl SeriesWriter {
    /// Creates `path` and writes the header.
    pub fn create(path: &std::path::Path) -> std::io::Result<Self> {
        let mut out = std::io::BufWriter::with_capacity(1 << 16, std::fs::File::create(path)?);
        writeln!(out, "{HEADER}")?;
        Ok(SeriesWriter { out })
    }

    /// One row.
    pub fn row(&mut self, s: &Snapshot) -> std::io::Result<()> {
        let p = &s.pose;
        writeln!(
            self.out,
            "{},{},{},{},{},{:e},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.t_ns,
            s.tick,
            mode_name(s.mode),
            s.link.as_str(),
            s.estop as u8,
            s.port_energy_j,
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            p[5],
            s.force[0],
            s.force[1],
            s.force[2],
            s.f_env[0],
            s.f_env[1],
            s.f_env[2],
            s.contact as u8,
            s.tracking_error[0],
            s.tracking_error[1],
            s.tracking_error[2],
            s.rtt_us,
            if s.since_packet_us == u64::MAX {
                -1
            } else {
                s.since_packet_us as i64
            },
            s.rx.accepted,
            s.lost,
            s.buffer_fill,
            s.period_ns,
            s.compute_ns,
            s.device_ns,
            s.deadline_misses,
        )
    }

    /// Flushes to the file.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// One parsed row (what `teleop demo` reads back).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SeriesRow {
    /// Monotonic time (ns).
    pub t_ns: u64,
    /// Following.
    pub following: bool,
    /// The robot's contact-force guard has tripped: the arm yields.
    pub force_limited: bool,
    /// E-stop latched.
    pub estop: bool,
    /// Link engaged or degraded.
    pub link_up: bool,
    /// Cumulative port energy (J).
    pub port_energy_j: f64,
    /// Pose.
    pub pose: [f64; 6],
    /// Force (displayed / measured).
    pub force: [f64; 3],
    /// Environment force (slave).
    pub f_env: [f64; 3],
    /// Contact.
    pub contact: bool,
    /// Tracking error.
    pub err: [f64; 3],
    /// RTT (µs).
    pub rtt_us: u64,
    /// Accepted packets.
    pub accepted: u64,
    /// Lost packets.
    pub lost: u64,
    /// Buffer fill.
    pub buffer_fill: f64,
    /// Period (ns).
    pub period_ns: u64,
    /// Compute (ns): the tick without the device's read and write.
    pub compute_ns: u64,
    /// The device's read and write (ns).
    pub device_ns: u64,
    /// The loop's deadline misses so far.
    pub deadline_misses: u64,
}

/// Parses a series file written by [`SeriesWriter`]; a row that does not parse
/// (the last one of a killed process, say) ends the series.
pub fn read(path: &std::path::Path) -> std::io::Result<Vec<SeriesRow>> {
    let bytes = std::fs::read(path)?;
    // A killed writer's last line may be cut inside its last field, where it
    // still parses: only whole lines count (and bytes that are no text end the
    // series rather than all of it).
    let text = match std::str::from_utf8(&bytes) {
        Ok(t) => t,
        Err(e) => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or_default(),
    };
    let text = text.rfind('\n').map_or("", |i| &text[..=i]);
    let mut rows = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != HEADER.split(',').count() {
            break;
        }
        let num = |i: usize| f[i].parse::<f64>().ok();
        let int = |i: usize| f[i].parse::<u64>().ok();
        let Some(row) = (|| {
            Some(SeriesRow {
                t_ns: int(0)?,
                following: f[2] == "following",
                force_limited: f[2] == "force_limited",
                link_up: f[3] == "engaged" || f[3] == "degraded",
                estop: f[4] == "1",
                port_energy_j: num(5)?,
                pose: [num(6)?, num(7)?, num(8)?, num(9)?, num(10)?, num(11)?],
                force: [num(12)?, num(13)?, num(14)?],
                f_env: [num(15)?, num(16)?, num(17)?],
                contact: f[18] == "1",
                err: [num(19)?, num(20)?, num(21)?],
                rtt_us: int(22)?,
                accepted: int(24)?,
                lost: int(25)?,
                buffer_fill: num(26)?,
                period_ns: int(27)?,
                compute_ns: int(28)?,
                device_ns: int(29)?,
                deadline_misses: int(30)?,
            })
        })() else {
            break;
        };
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_last_line_cut_inside_its_last_field_is_not_read_and_stray_bytes_end_the_series() {
        let dir = std::env::temp_dir().join(format!("teleop-series-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.csv");
        let mut w = SeriesWriter::create(&path).unwrap();
        for tick in 0..3u64 {
            let s = Snapshot {
                tick,
                t_ns: 1_000_000 * tick,
                deadline_misses: 1234,
                ..Default::default()
            };
            w.row(&s).unwrap();
        }
        w.flush().unwrap();
        drop(w);
        let full = std::fs::read(&path).unwrap();
        assert_eq!(read(&path).unwrap().len(), 3);
        // Cut two digits off the last row's deadline_misses (1234 → 12): that
        // row still has every field, but it is not whole.
        std::fs::write(&path, &full[..full.len() - 3]).unwrap();
        let rows = read(&path).unwrap();
        assert_eq!(rows.len(), 2);
        assert!(rows.iter().all(|r| r.deadline_misses == 1234));
        // A byte that is no UTF-8 in the last row: the rows before it stand.
        let mut bad = full.clone();
        let n = bad.len();
        bad[n - 3] = 0xff;
        std::fs::write(&path, &bad).unwrap();
        assert_eq!(read(&path).unwrap().len(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
