//! The layout's arrows, checked on the dependency graph (`cargo tree -e normal`, default features): the
//! vehicle model and the stage algorithms know no transport, the payload crate knows only iceoryx2's
//! zero-copy marker, and no library crate knows the command-line parser.

use std::process::Command;

fn normal_dependencies(package: &str) -> Vec<String> {
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../Cargo.toml");
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "--manifest-path",
            manifest,
            "-p",
            package,
            "-e",
            "normal",
            "--prefix",
            "none",
        ])
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|line| line.split_whitespace().next().map(str::to_owned))
        .collect()
}

#[test]
fn the_model_and_the_stage_algorithms_do_not_depend_on_iceoryx2() {
    for package in ["model", "plant", "publisher", "sampler", "optimizer"] {
        let deps = normal_dependencies(package);
        assert!(deps.len() > 1, "{package}: {deps:?}");
        let transport: Vec<_> = deps.iter().filter(|d| d.starts_with("iceoryx2")).collect();
        assert!(transport.is_empty(), "{package} depends on {transport:?}");
        assert!(
            !deps.iter().any(|d| d == "transport" || d == "msg"),
            "{package}: {deps:?}"
        );
    }
}

#[test]
fn the_payload_crate_depends_on_the_zero_copy_marker_only() {
    let deps = normal_dependencies("msg");
    // iceoryx2's derive and trait crates pull in a few of iceoryx2's basic building blocks, never the
    // transport itself (services, shared memory, the POSIX layer)
    for forbidden in [
        "iceoryx2",
        "iceoryx2-cal",
        "iceoryx2-bb-posix",
        "iceoryx2-pal-posix",
        "transport",
    ] {
        assert!(
            !deps.iter().any(|d| d == forbidden),
            "msg depends on {forbidden}: {deps:?}"
        );
    }
    assert!(deps.iter().any(|d| d == "iceoryx2-bb-derive-macros"));
}

#[test]
fn no_library_crate_depends_on_clap() {
    for package in [
        "model",
        "msg",
        "transport",
        "plant",
        "publisher",
        "sampler",
        "optimizer",
        "runtime",
        "studies",
        "benches",
    ] {
        let deps = normal_dependencies(package);
        assert!(
            !deps.iter().any(|d| d.starts_with("clap")),
            "{package} depends on clap"
        );
    }
    // the binaries do
    assert!(normal_dependencies("saarti").iter().any(|d| d == "clap"));
}
