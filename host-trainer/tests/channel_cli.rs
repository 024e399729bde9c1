//! `sixdma channel` end to end: the binary, its JSON, its errors and exit codes.
mod common;
use common::example;
use std::process::Command;

/// Runs `sixdma channel --input -` on `input`.
fn run(input: &str) -> (i32, String, String) {
    common::run("channel", input)
}

#[test]
fn example_state_prints_every_key() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/state.json");
    let out = Command::new(env!("CARGO_BIN_EXE_sixdma")).args(["channel", "--input", path]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "sinr",
        "rate_bps_hz",
        "sum_rate_bps_hz",
        "sensing_snr",
        "sensing_snr_mean_db",
        "tx_power_w",
        "normal",
        "antenna_positions",
        "half_space_ok",
    ] {
        assert!(v.get(key).is_some(), "missing output key {key}");
    }
    assert_eq!(v["sinr"].as_array().unwrap().len(), 4);
    assert_eq!(v["sensing_snr"].as_array().unwrap().len(), 3);
    assert!((v["tx_power_w"].as_f64().unwrap() - 0.04).abs() < 1e-6);
    let rates: f64 = v["rate_bps_hz"].as_array().unwrap().iter().map(|r| r.as_f64().unwrap()).sum();
    assert!((rates - v["sum_rate_bps_hz"].as_f64().unwrap()).abs() < 1e-6);
    let snr: Vec<f64> = v["sensing_snr"].as_array().unwrap().iter().map(|r| r.as_f64().unwrap()).collect();
    let mean_db = 10.0 * (snr.iter().sum::<f64>() / 3.0).log10();
    assert!((mean_db - v["sensing_snr_mean_db"].as_f64().unwrap()).abs() < 1e-4);
    assert_eq!(v["half_space_ok"], serde_json::Value::Bool(true));
}

#[test]
fn rotation_moves_normal_and_antennas() {
    let mut s = example();
    s["surface"]["rotation_deg"] = serde_json::json!([0.0, 0.0, 90.0]);
    let (code, out, err) = run(&s.to_string());
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    // Rz(90°) maps the element at (0.25, -0.25) to (0.25, 0.25).
    let p1 = &v["antenna_positions"][1];
    assert!((p1[0].as_f64().unwrap() - 0.25).abs() < 1e-6 && (p1[1].as_f64().unwrap() - 0.25).abs() < 1e-6);
    // Tilting the surface 100° about x puts targets above it behind the plane.
    s["surface"]["rotation_deg"] = serde_json::json!([100.0, 0.0, 0.0]);
    let (_, out, _) = run(&s.to_string());
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["half_space_ok"], serde_json::Value::Bool(false));
}

#[test]
fn malformed_inputs_exit_2_with_a_message() {
    let mut cases: Vec<(String, &str)> = vec![("not json".into(), "invalid state JSON")];
    let mut s = example();
    s.as_object_mut().unwrap().remove("surface");
    cases.push((s.to_string(), "surface"));
    let mut s = example();
    s["beamforming"].as_array_mut().unwrap().pop();
    cases.push((s.to_string(), "beams but there are 4 UAVs"));
    let mut s = example();
    s["beamforming"][1].as_array_mut().unwrap().pop();
    cases.push((s.to_string(), "beamforming[1] has 3 values"));
    let mut s = example();
    s["uavs"][2] = serde_json::json!([0.0, 0.0, 200.0]);
    cases.push((s.to_string(), "uavs[2] is"));
    let mut s = example();
    s["targets"][0] = serde_json::json!([1e39, 0.0, 200.0]);
    cases.push((s.to_string(), "targets[0][0] must be a finite number"));
    let mut s = example();
    s["wavelength_m"] = serde_json::json!(-1.0);
    cases.push((s.to_string(), "wavelength_m must be positive"));
    let mut s = example();
    s["surfce"] = serde_json::json!(1);
    cases.push((s.to_string(), "unknown field `surfce`"));
    let mut s = example();
    s["element_pattern"] = serde_json::json!("dipole");
    cases.push((s.to_string(), "element_pattern"));
    let mut s = example();
    s["uavs"] = serde_json::json!([[1.0, 2.0]]);
    cases.push((s.to_string(), "invalid state JSON"));
    for (input, needle) in cases {
        let (code, out, err) = run(&input);
        assert_eq!(code, 2, "input {input} should fail");
        assert!(out.is_empty());
        assert!(err.contains(needle), "stderr {err:?} should mention {needle:?}");
    }
}
