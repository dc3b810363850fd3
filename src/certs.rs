//! `teleop certs`: a deployment's CA and the certificates and keys of its sites,
//! observers and routers (rcgen), for Zenoh's mutual TLS (`quic/` endpoints).
//!
//! Every certificate's common name is its identity for access control:
//! `<cell>-master` and `<cell>-slave` for each `--cell`, observers and routers by
//! the names given. Keys are written owner-only (0600), certificates 0644. An
//! existing CA in the folder is reused (rotation: new leaf certificates under the
//! same CA need no change on the other hosts); `--new-ca` replaces it.

use anyhow::{Context, bail};
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa,
    Issuer, KeyPair, KeyUsagePurpose,
};
use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use teleop_shell::security::{CellAccess, acl_json, human_duration, now_unix, read_cert};
use time::OffsetDateTime;

/// Flags of `teleop certs`.
#[derive(clap::Args, Debug, Clone)]
pub struct CertsFlags {
    /// Folder to write to (created; an existing `ca.pem`/`ca.key` there is reused).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A cell: issues `<cell>-master` and `<cell>-slave` (repeatable).
    #[arg(long)]
    pub cell: Vec<String>,
    /// An observer's name (repeatable): it may read the cells' state, nothing else.
    #[arg(long)]
    pub observer: Vec<String>,
    /// A router's name (repeatable).
    #[arg(long)]
    pub router: Vec<String>,
    /// Another name to issue a certificate for, with no role in the ACL (repeatable).
    #[arg(long)]
    pub name: Vec<String>,
    /// `NAME=HOST[,HOST…]`: addresses or DNS names the certificate of NAME is valid
    /// for, beyond `localhost`, 127.0.0.1 and ::1 (repeatable). A node that others
    /// dial (a router, a listening site) needs the address they dial.
    #[arg(long)]
    pub san: Vec<String>,
    /// Days the issued certificates are valid.
    #[arg(long, default_value_t = 365)]
    pub days: u32,
    /// Days a new CA is valid.
    #[arg(long, default_value_t = 3650)]
    pub ca_days: u32,
    /// Make a new CA even if the folder has one (every host then needs the new
    /// ca.pem and new certificates).
    #[arg(long)]
    pub new_ca: bool,
    /// Overwrite existing certificates of the same names (rotation).
    #[arg(long)]
    pub force: bool,
    /// Test aid: start the validity this many days in the past.
    #[arg(long, hide = true, default_value_t = 0)]
    pub backdate_days: u32,
    /// Print what these certificate files say (identity, validity, days left) and
    /// exit; a certificate that has expired makes the command fail.
    #[arg(long, num_args = 1.., conflicts_with_all = ["out", "cell", "observer", "router", "name"])]
    pub show: Vec<PathBuf>,
}

/// Runs `teleop certs`.
pub fn run(f: CertsFlags) -> anyhow::Result<()> {
    if !f.show.is_empty() {
        return show(&f.show);
    }
    issue(&f, true)
}

/// A CA and a certificate for each of `names` in `out`, silently (for benches).
pub fn issue_quiet(out: &Path, names: &[&str]) -> anyhow::Result<()> {
    let f = CertsFlags {
        out: Some(out.to_path_buf()),
        cell: vec![],
        observer: vec![],
        router: vec![],
        name: names.iter().map(|n| n.to_string()).collect(),
        san: vec![],
        days: 1,
        ca_days: 1,
        new_ca: true,
        force: true,
        backdate_days: 0,
        show: vec![],
    };
    issue(&f, false)
}

fn issue(f: &CertsFlags, say: bool) -> anyhow::Result<()> {
    let Some(out) = f.out.clone() else {
        bail!("--out DIR is needed (or --show FILE…)");
    };
    for c in &f.cell {
        anyhow::ensure!(
            teleop_shell::net::valid_cell(c),
            "--cell {c:?}: a cell is 1 to 64 characters of A-Z a-z 0-9 _ -"
        );
    }
    let mut names: Vec<String> = Vec::new();
    for c in &f.cell {
        names.push(format!("{c}-master"));
        names.push(format!("{c}-slave"));
    }
    names.extend(f.observer.iter().cloned());
    names.extend(f.router.iter().cloned());
    names.extend(f.name.iter().cloned());
    if names.is_empty() {
        bail!("nothing to issue: give --cell, --observer, --router or --name");
    }
    for n in &names {
        anyhow::ensure!(
            !n.is_empty()
                && n.len() <= 64
                && n.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)),
            "{n:?}: a name is 1 to 64 characters of A-Z a-z 0-9 - _ ."
        );
    }
    let mut sans: std::collections::BTreeMap<String, Vec<String>> = Default::default();
    for s in &f.san {
        let Some((n, hosts)) = s.split_once('=') else {
            bail!("--san {s:?}: expected NAME=HOST[,HOST…]");
        };
        anyhow::ensure!(
            names.iter().any(|x| x == n),
            "--san {s:?}: {n:?} is not issued here"
        );
        sans.entry(n.to_string())
            .or_default()
            .extend(hosts.split(',').filter(|h| !h.is_empty()).map(String::from));
    }
    anyhow::ensure!(f.days >= 1, "--days must be at least 1");
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let now = OffsetDateTime::now_utc();
    let start = now - time::Duration::days(f.backdate_days as i64) - time::Duration::minutes(5);

    let ca_pem = out.join("ca.pem");
    let ca_key = out.join("ca.key");
    let (issuer, made_ca) = if ca_pem.exists() && ca_key.exists() && !f.new_ca {
        let key = KeyPair::from_pem(&std::fs::read_to_string(&ca_key)?)
            .with_context(|| format!("{}: not a PEM private key", ca_key.display()))?;
        let pem = std::fs::read_to_string(&ca_pem)?;
        let info = read_cert(&ca_pem).map_err(anyhow::Error::msg)?;
        if info.not_after <= now_unix() {
            bail!(
                "the CA in {} expired: make a new one with --new-ca",
                out.display()
            );
        }
        (
            Issuer::from_ca_cert_pem(&pem, key)
                .with_context(|| format!("{}: not a usable CA certificate", ca_pem.display()))?,
            false,
        )
    } else {
        let key = KeyPair::generate()?;
        let mut p = CertificateParams::default();
        let mut dn = DistinguishedName::new();
        dn.push(DnType::CommonName, "teleop CA");
        dn.push(DnType::OrganizationName, "teleop deployment");
        p.distinguished_name = dn;
        p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        p.key_usages = vec![
            KeyUsagePurpose::KeyCertSign,
            KeyUsagePurpose::CrlSign,
            KeyUsagePurpose::DigitalSignature,
        ];
        p.not_before = start;
        p.not_after = start + time::Duration::days(f.ca_days as i64);
        let cert = p.self_signed(&key)?;
        write_file(&ca_pem, cert.pem().as_bytes(), 0o644, true)?;
        write_file(&ca_key, key.serialize_pem().as_bytes(), 0o600, true)?;
        (Issuer::new(p, key), true)
    };
    if !say {
    } else if made_ca {
        eprintln!(
            "teleop certs: new CA {} (key {}, keep it off the sites)",
            ca_pem.display(),
            ca_key.display()
        );
    } else {
        eprintln!("teleop certs: reusing the CA in {}", ca_pem.display());
    }
    for n in &names {
        let pem_path = out.join(format!("{n}.pem"));
        let key_path = out.join(format!("{n}.key"));
        if !f.force && (pem_path.exists() || key_path.exists()) {
            bail!(
                "{} exists: --force to replace it (rotation)",
                pem_path.display()
            );
        }
        let mut alt = vec![
            n.clone(),
            "localhost".into(),
            "127.0.0.1".into(),
            "::1".into(),
        ];
        alt.extend(sans.get(n).cloned().unwrap_or_default());
        let mut p = CertificateParams::new(alt.clone())
            .with_context(|| format!("{n}: a subject alternative name is not valid"))?;
        let mut dn = DistinguishedName::new();
        dn.push(DnType::CommonName, n.as_str());
        p.distinguished_name = dn;
        p.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        // Each node both listens and dials.
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        p.not_before = start;
        p.not_after = start + time::Duration::days(f.days as i64);
        p.use_authority_key_identifier_extension = true;
        let key = KeyPair::generate()?;
        let cert = p.signed_by(&key, &issuer)?;
        write_file(&pem_path, cert.pem().as_bytes(), 0o644, f.force)?;
        write_file(&key_path, key.serialize_pem().as_bytes(), 0o600, f.force)?;
        let info = read_cert(&pem_path).map_err(anyhow::Error::msg)?;
        let left = info.seconds_left(now_unix());
        if !say {
            continue;
        }
        outln!(
            "{n}: {} and {} (0600), valid for {} until {} ({})",
            pem_path.display(),
            key_path.display(),
            alt.join(", "),
            date(info.not_after),
            if left > 0 {
                format!("{} left", human_duration(left))
            } else {
                "already expired".to_string()
            }
        );
    }
    if !f.cell.is_empty() {
        let cells: Vec<CellAccess> = f
            .cell
            .iter()
            .map(|c| CellAccess {
                cell: c.clone(),
                master: format!("{c}-master"),
                slave: format!("{c}-slave"),
                observers: f.observer.clone(),
            })
            .collect();
        let acl = acl_json(&cells, &f.router);
        let path = out.join("access_control.json5");
        let text = format!(
            "// Zenoh access control for cells {}: the `access_control` section of a\n// router's configuration (zenohd: deploy/zenohd/router.json5). `teleop router`\n// makes the same from its [[router.cell]] entries.\n{}\n",
            f.cell.join(", "),
            serde_json::to_string_pretty(&acl)?
        );
        write_file(&path, text.as_bytes(), 0o644, true)?;
        if say {
            outln!("access control: {}", path.display());
        }
    }
    Ok(())
}

/// `--show`.
fn show(files: &[PathBuf]) -> anyhow::Result<()> {
    let now = now_unix();
    let mut expired = Vec::new();
    for f in files {
        let c = read_cert(f).map_err(anyhow::Error::msg)?;
        let left = c.seconds_left(now);
        let state = if left <= 0 {
            expired.push(f.display().to_string());
            format!("EXPIRED {} ago", human_duration(-left))
        } else {
            format!("{} left", human_duration(left))
        };
        outln!(
            "{}: CN {:?}{}, valid {} to {} ({state})",
            f.display(),
            c.common_name,
            if c.is_ca { " (CA)" } else { "" },
            date(c.not_before),
            date(c.not_after)
        );
    }
    if !expired.is_empty() {
        bail!("expired: {}", expired.join(", "));
    }
    Ok(())
}

/// `2027-12-18 02:40 UTC`.
fn date(unix: i64) -> String {
    match OffsetDateTime::from_unix_timestamp(unix) {
        Ok(t) => format!(
            "{:04}-{:02}-{:02} {:02}:{:02} UTC",
            t.year(),
            u8::from(t.month()),
            t.day(),
            t.hour(),
            t.minute()
        ),
        Err(_) => unix.to_string(),
    }
}

/// Writes `bytes` to `path` with `mode`, replacing it only if `replace`.
fn write_file(path: &Path, bytes: &[u8], mode: u32, replace: bool) -> anyhow::Result<()> {
    let mut o = std::fs::OpenOptions::new();
    o.write(true).mode(mode);
    if replace {
        o.create(true).truncate(true);
    } else {
        o.create_new(true);
    }
    let mut file = o
        .open(path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    file.write_all(bytes)?;
    // The mode of a file that existed is not changed by open.
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode))?;
    file.sync_all()?;
    Ok(())
}
