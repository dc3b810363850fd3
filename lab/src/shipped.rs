//! The scenario set shipped in `scenarios/`, compiled in so that `teleop lab` with
//! no argument runs the chapter 5 set (and the harsher cases) from any directory.

/// (file name as shown in errors, file text) of the shipped set, in table order:
/// the five chapter 5 experiments × the schemes, a stiff wall at 200 ms, and the
/// internet cases.
pub const CHAPTER5: &[(&str, &str)] = &[
    (
        "scenarios/5.1-box-kfb-0ms.toml",
        include_str!("../../scenarios/5.1-box-kfb-0ms.toml"),
    ),
    (
        "scenarios/5.1-box-peb-0ms.toml",
        include_str!("../../scenarios/5.1-box-peb-0ms.toml"),
    ),
    (
        "scenarios/5.1-box-wave-0ms.toml",
        include_str!("../../scenarios/5.1-box-wave-0ms.toml"),
    ),
    (
        "scenarios/5.1-box-wave-matrix-0ms.toml",
        include_str!("../../scenarios/5.1-box-wave-matrix-0ms.toml"),
    ),
    (
        "scenarios/5.1-box-tdpa-0ms.toml",
        include_str!("../../scenarios/5.1-box-tdpa-0ms.toml"),
    ),
    (
        "scenarios/5.2-stiff-kfb-0ms.toml",
        include_str!("../../scenarios/5.2-stiff-kfb-0ms.toml"),
    ),
    (
        "scenarios/5.2-stiff-peb-0ms.toml",
        include_str!("../../scenarios/5.2-stiff-peb-0ms.toml"),
    ),
    (
        "scenarios/5.2-stiff-wave-0ms.toml",
        include_str!("../../scenarios/5.2-stiff-wave-0ms.toml"),
    ),
    (
        "scenarios/5.2-stiff-wave-matrix-0ms.toml",
        include_str!("../../scenarios/5.2-stiff-wave-matrix-0ms.toml"),
    ),
    (
        "scenarios/5.2-stiff-tdpa-0ms.toml",
        include_str!("../../scenarios/5.2-stiff-tdpa-0ms.toml"),
    ),
    (
        "scenarios/5.3-free-kfb-50ms.toml",
        include_str!("../../scenarios/5.3-free-kfb-50ms.toml"),
    ),
    (
        "scenarios/5.3-free-peb-50ms.toml",
        include_str!("../../scenarios/5.3-free-peb-50ms.toml"),
    ),
    (
        "scenarios/5.3-free-wave-50ms.toml",
        include_str!("../../scenarios/5.3-free-wave-50ms.toml"),
    ),
    (
        "scenarios/5.3-free-wave-matrix-50ms.toml",
        include_str!("../../scenarios/5.3-free-wave-matrix-50ms.toml"),
    ),
    (
        "scenarios/5.3-free-tdpa-50ms.toml",
        include_str!("../../scenarios/5.3-free-tdpa-50ms.toml"),
    ),
    (
        "scenarios/5.4-box-kfb-50ms.toml",
        include_str!("../../scenarios/5.4-box-kfb-50ms.toml"),
    ),
    (
        "scenarios/5.4-box-peb-50ms.toml",
        include_str!("../../scenarios/5.4-box-peb-50ms.toml"),
    ),
    (
        "scenarios/5.4-box-wave-50ms.toml",
        include_str!("../../scenarios/5.4-box-wave-50ms.toml"),
    ),
    (
        "scenarios/5.4-box-wave-matrix-50ms.toml",
        include_str!("../../scenarios/5.4-box-wave-matrix-50ms.toml"),
    ),
    (
        "scenarios/5.4-box-tdpa-50ms.toml",
        include_str!("../../scenarios/5.4-box-tdpa-50ms.toml"),
    ),
    (
        "scenarios/5.5-stiff-kfb-50ms.toml",
        include_str!("../../scenarios/5.5-stiff-kfb-50ms.toml"),
    ),
    (
        "scenarios/5.5-stiff-peb-50ms.toml",
        include_str!("../../scenarios/5.5-stiff-peb-50ms.toml"),
    ),
    (
        "scenarios/5.5-stiff-wave-50ms.toml",
        include_str!("../../scenarios/5.5-stiff-wave-50ms.toml"),
    ),
    (
        "scenarios/5.5-stiff-wave-matrix-50ms.toml",
        include_str!("../../scenarios/5.5-stiff-wave-matrix-50ms.toml"),
    ),
    (
        "scenarios/5.5-stiff-tdpa-50ms.toml",
        include_str!("../../scenarios/5.5-stiff-tdpa-50ms.toml"),
    ),
    (
        "scenarios/delay-stiff-peb-200ms.toml",
        include_str!("../../scenarios/delay-stiff-peb-200ms.toml"),
    ),
    (
        "scenarios/delay-stiff-wave-200ms.toml",
        include_str!("../../scenarios/delay-stiff-wave-200ms.toml"),
    ),
    (
        "scenarios/delay-stiff-wave-drift-200ms-loss10.toml",
        include_str!("../../scenarios/delay-stiff-wave-drift-200ms-loss10.toml"),
    ),
    (
        "scenarios/delay-stiff-tdpa-200ms.toml",
        include_str!("../../scenarios/delay-stiff-tdpa-200ms.toml"),
    ),
    (
        "scenarios/internet-100ms-loss10-wave-plain.toml",
        include_str!("../../scenarios/internet-100ms-loss10-wave-plain.toml"),
    ),
    (
        "scenarios/internet-100ms-loss10-wave-plain-hold.toml",
        include_str!("../../scenarios/internet-100ms-loss10-wave-plain-hold.toml"),
    ),
    (
        "scenarios/internet-100ms-loss10-wave-csm.toml",
        include_str!("../../scenarios/internet-100ms-loss10-wave-csm.toml"),
    ),
    (
        "scenarios/internet-100ms-loss10-wave-csm-fifo.toml",
        include_str!("../../scenarios/internet-100ms-loss10-wave-csm-fifo.toml"),
    ),
    (
        "scenarios/internet-100ms-loss10-wave-wave-integral.toml",
        include_str!("../../scenarios/internet-100ms-loss10-wave-wave-integral.toml"),
    ),
    (
        "scenarios/internet-100ms-loss10-wave-wave-integral-fifo.toml",
        include_str!("../../scenarios/internet-100ms-loss10-wave-wave-integral-fifo.toml"),
    ),
    (
        "scenarios/internet-300ms-loss30-wave-plain.toml",
        include_str!("../../scenarios/internet-300ms-loss30-wave-plain.toml"),
    ),
    (
        "scenarios/internet-300ms-loss30-wave-plain-hold.toml",
        include_str!("../../scenarios/internet-300ms-loss30-wave-plain-hold.toml"),
    ),
    (
        "scenarios/internet-300ms-loss30-wave-csm.toml",
        include_str!("../../scenarios/internet-300ms-loss30-wave-csm.toml"),
    ),
    (
        "scenarios/internet-300ms-loss30-wave-wave-integral.toml",
        include_str!("../../scenarios/internet-300ms-loss30-wave-wave-integral.toml"),
    ),
];

#[cfg(test)]
mod tests {
    use super::CHAPTER5;

    #[test]
    fn every_scenario_file_in_the_folder_is_shipped_once_and_nothing_else() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".toml"))
            .map(|n| format!("scenarios/{n}"))
            .collect();
        on_disk.sort();
        let mut shipped: Vec<String> = CHAPTER5.iter().map(|(f, _)| f.to_string()).collect();
        shipped.sort();
        assert_eq!(on_disk, shipped);
        for (f, text) in CHAPTER5 {
            let on_disk = std::fs::read_to_string(dir.join(f.trim_start_matches("scenarios/")));
            assert_eq!(on_disk.unwrap(), *text, "{f} compiled in is not the file");
        }
    }
}
