//! The `firmware-sim` binary: a clear error and exit status 2 for every kind of bad weight
//! directory or argument, never a panic; exit 1 for a failed verdict; 0 for a passing run.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use firmware_sim::weights::{WeightSet, blob_file_names, encode_blob};
use sixdma_core::blob::{self, AgentKind, BlobMeta, Scheme};
use sixdma_core::mlp::{LayerShape, Numeric};
use sixdma_core::scenario::{UAVS, UavActor};

fn sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_firmware-sim")).args(args).output().expect("runs")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("firmware-sim-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn good_dir(name: &str) -> PathBuf {
    let d = scratch(name);
    WeightSet::random(9, Numeric::F32, Scheme::Proposed).write_dir(&d).unwrap();
    d
}

/// Runs on `dir` and expects exit 2 with `needle` (and the file) in the message.
fn expect_bad(dir: &Path, file: &str, needle: &str) {
    let out = sim(&["run", "--weights", dir.to_str().unwrap(), "--no-latency"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{file}: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains(file) && stderr.contains(needle), "expected `{file}` and `{needle}` in: {stderr}");
}

fn rewrite(dir: &Path, file: &str, f: impl FnOnce(&mut Vec<u8>)) {
    let p = dir.join(file);
    let mut b = std::fs::read(&p).unwrap();
    f(&mut b);
    std::fs::write(p, b).unwrap();
}

#[test]
fn a_good_directory_runs_and_reports() {
    let d = good_dir("good");
    // Half the default clock (84 MHz, CPI 1.5) overruns the 1 ms budget: verdict FAIL, status 1.
    let out = sim(&["run", "--weights", d.to_str().unwrap(), "--episodes", "2", "--cpu-mhz", "84"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    for needle in [
        "hard violations total: 0",
        "sensing-SNR shortfall slots",
        "destination misses: 0",
        "mean sum rate",
        "latency_us_p99",
        "6DMA agent",
        "verdict: FAIL",
    ] {
        assert!(stdout.contains(needle), "missing `{needle}` in:\n{stdout}");
    }
    // On the default part (168 MHz, CPI 1.5) every slot is bounded by the allowance (a slot with
    // a pose decision sheds agents to fit): PASS, status 0, and the trace is written.
    let trace = d.join("run.trace");
    let out = sim(&["run", "--weights", d.to_str().unwrap(), "--trace", trace.to_str().unwrap(), "--no-latency"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(stdout.contains("verdict: PASS"), "{stdout}");
    assert_eq!(std::fs::read_to_string(&trace).unwrap().lines().count(), 62);
}

#[test]
fn every_bad_blob_is_a_clear_error() {
    let names = blob_file_names();
    // Missing file.
    let d = good_dir("missing");
    std::fs::remove_file(d.join("beam.blob")).unwrap();
    expect_bad(&d, "beam.blob", "cannot read weight blob");
    // Empty and truncated.
    let d = good_dir("empty");
    std::fs::write(d.join("uav2.blob"), b"").unwrap();
    expect_bad(&d, "uav2.blob", "truncated");
    let d = good_dir("truncated");
    rewrite(&d, "sixdma.blob", |b| b.truncate(b.len() / 2));
    expect_bad(&d, "sixdma.blob", "truncated");
    // A flipped weight byte: the CRC.
    let d = good_dir("crc");
    rewrite(&d, "uav1.blob", |b| {
        let i = b.len() / 2;
        b[i] ^= 0x40;
    });
    expect_bad(&d, "uav1.blob", "CRC mismatch");
    // Not a blob at all.
    let d = good_dir("magic");
    std::fs::write(d.join("uav0.blob"), b"this is not a weight blob, just text").unwrap();
    expect_bad(&d, "uav0.blob", "magic");
    // Two UAV blobs swapped: agent index.
    let d = good_dir("swapped");
    std::fs::rename(d.join("uav0.blob"), d.join("tmp")).unwrap();
    std::fs::rename(d.join("uav3.blob"), d.join("uav0.blob")).unwrap();
    std::fs::rename(d.join("tmp"), d.join("uav3.blob")).unwrap();
    expect_bad(&d, "uav0.blob", "another agent");
    // The beam blob where the 6DMA blob belongs.
    let d = good_dir("kind");
    std::fs::copy(d.join("beam.blob"), d.join("sixdma.blob")).unwrap();
    expect_bad(&d, "sixdma.blob", "another agent");
    // Trained for other sizes: fingerprint.
    let d = good_dir("fingerprint");
    let w = vec![0u8; 4 * UavActor::WORDS];
    let mut layers = heapless::Vec::new();
    UavActor::SHAPES.iter().for_each(|s| layers.push(*s).unwrap());
    let meta = BlobMeta {
        agent: AgentKind::Uav,
        agent_index: 1,
        scheme: Scheme::Proposed,
        numeric: Numeric::F32,
        fingerprint: 0xDEAD,
        layers,
        stations_m: None,
        padding: &[],
        weights: &w,
    };
    let mut buf = vec![0u8; blob::encoded_len_max(w.len())];
    let n = blob::encode(&meta, &mut buf).unwrap();
    std::fs::write(d.join("uav1.blob"), &buf[..n]).unwrap();
    expect_bad(&d, "uav1.blob", "fingerprint");
    // Right agent, other shapes (hidden layers twice as wide: a UAV blob of release 0.15.0).
    let d = good_dir("shape");
    let hidden = 2 * sixdma_core::scenario::UAV_ACTOR_HIDDEN as u16;
    let narrow = [
        LayerShape { inputs: 10, outputs: hidden, activation: UavActor::SHAPES[0].activation },
        LayerShape { inputs: hidden, outputs: hidden, activation: UavActor::SHAPES[1].activation },
        LayerShape { inputs: hidden, outputs: 4, activation: UavActor::SHAPES[2].activation },
    ];
    let words: usize = narrow.iter().map(|s| s.words()).sum();
    let blob = encode_blob(AgentKind::Uav, 2, Scheme::Proposed, Numeric::F32, &narrow, &vec![0u8; 4 * words]);
    std::fs::write(d.join("uav2.blob"), blob).unwrap();
    expect_bad(&d, "uav2.blob", "layer shapes");
    // A NaN weight.
    let d = good_dir("nan");
    let mut w: Vec<u8> = (0..UavActor::WORDS).flat_map(|_| 0.5f32.to_le_bytes()).collect();
    w[400..404].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(d.join("uav3.blob"), encode_blob(AgentKind::Uav, 3, Scheme::Proposed, Numeric::F32, &UavActor::SHAPES, &w)).unwrap();
    expect_bad(&d, "uav3.blob", "NaN or infinite");
    // Blobs of two schemes.
    let d = good_dir("scheme");
    let td3 = scratch("scheme-td3");
    WeightSet::random(9, Numeric::F32, Scheme::Td3).write_dir(&td3).unwrap();
    std::fs::copy(td3.join("beam.blob"), d.join("beam.blob")).unwrap();
    expect_bad(&d, "beam.blob", "scheme");
    // Far too large to be a blob.
    let d = good_dir("huge");
    std::fs::write(d.join("uav0.blob"), vec![0u8; 2 << 20]).unwrap();
    expect_bad(&d, "uav0.blob", "larger than any weight blob");
    // No such directory.
    expect_bad(Path::new("/nonexistent/weights"), &names[0], "cannot read");
}

#[test]
fn bad_arguments_are_usage_errors() {
    for args in [
        &["run", "--numeric", "f64"][..],
        &["run", "--seed", "minus-one"],
        &["run", "--episodes", "0"],
        &["run", "--cpi", "-1"],
        &["run", "--weights"],
        &["run", "--bogus"],
        &["frobnicate"],
        &["export-random"],
        &["run", "--targets", "1,2,3"],
        &["run", "--targets", "1,2,3;4,5,6;7,8"],
        &["run", "--targets", "1,2,3;4,5,6;7,8,nan"],
    ] {
        let out = sim(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.starts_with("firmware-sim: error:") && !stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

#[test]
fn exported_random_weights_load_with_the_fast_path() {
    let d = scratch("export");
    let out = sim(&["export-random", "--out", d.to_str().unwrap(), "--storage", "q16", "--weights-seed", "3"]);
    assert_eq!(out.status.code(), Some(0));
    let w = WeightSet::load_dir(&d).unwrap();
    assert_eq!(w.blobs, WeightSet::random(3, Numeric::Q16_16, Scheme::Proposed).blobs);
    let ctrl = w.controller(sixdma_core::controller::InferenceMode::Fixed).unwrap();
    assert!(ctrl.weights_aligned());
    assert_eq!(ctrl.storage(), [Numeric::Q16_16; UAVS + 2]);
}

/// `--targets` replays an instance with other targets (a campaign episode's): the run is
/// another one, and the shipped targets given explicitly change nothing.
#[test]
fn targets_replace_the_shipped_ones() {
    let hash = |extra: &[&str]| {
        let out = sim(&[&["run", "--no-latency"], extra].concat());
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        stdout.lines().find(|l| l.starts_with("trace hash")).map(String::from).unwrap_or_else(|| panic!("{extra:?}: {stdout}"))
    };
    let shipped = sixdma_core::scenario::Scenario::paper_default().targets_m;
    let spec: Vec<String> = shipped.iter().map(|t| format!("{:?},{:?},{:?}", t.x, t.y, t.z)).collect();
    assert_eq!(hash(&[]), hash(&["--targets", &spec.join(";")]));
    assert_ne!(hash(&[]), hash(&["--targets", "-39.5,-37.2,203.8;-31.8,-35.8,236.8;11.3,-24.4,225.1"]));
}
