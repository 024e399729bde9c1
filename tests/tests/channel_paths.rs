//! The host calculator (runtime sizes, slice primitives) and the controller's typed path
//! (const-generic arrays) compute the same bits for the same state.
use sixdma_core::channel::{C32, slot_metrics};
use sixdma_core::geometry::PlacedArray;
use sixdma_core::{Pose, Vec3};

#[test]
fn calculator_and_controller_paths_agree_bit_for_bit() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/state.json")).unwrap();
    for (k, rot) in [[0.0, 0.0, 0.0], [5.0, -3.0, 20.0], [-9.0, 9.0, -170.0]].iter().enumerate() {
        let mut state: serde_json::Value = serde_json::from_str(&text).unwrap();
        state["surface"]["rotation_deg"] = serde_json::json!(rot);
        state["uavs"][0][0] = serde_json::json!(60.0 + 13.0 * k as f64);
        let report = sixdma_host::slot::state::channel_command(&state.to_string()).unwrap();

        let f = |v: &serde_json::Value| v.as_f64().unwrap() as f32;
        let v3 = |v: &serde_json::Value| Vec3::new(f(&v[0]), f(&v[1]), f(&v[2]));
        let elems: [[f32; 3]; 4] = core::array::from_fn(|i| {
            let e = &state["surface"]["elements_local"][i];
            [f(&e[0]), f(&e[1]), f(&e[2])]
        });
        let pose = Pose { center_m: v3(&state["surface"]["center"]), rotation_rad: rot.map(|d: f64| (d as f32).to_radians()) };
        let array = PlacedArray::new(&pose, &elems);
        let radio = sixdma_core::RadioParams {
            wavelength_m: 0.125,
            noise_comm_w: sixdma_core::channel::dbm_to_w(-50.0),
            noise_sense_w: sixdma_core::channel::dbm_to_w(-50.0),
            pattern: Default::default(),
        };
        let uavs: [Vec3; 4] = core::array::from_fn(|i| v3(&state["uavs"][i]));
        let targets: [Vec3; 3] = core::array::from_fn(|i| v3(&state["targets"][i]));
        let beams: [[C32; 4]; 4] = core::array::from_fn(|m| {
            core::array::from_fn(|n| {
                let c = &state["beamforming"][m][n];
                C32::new(f(&c[0]), f(&c[1]))
            })
        });
        let m = slot_metrics(&array.channels(&radio, &uavs).unwrap(), &array.channels(&radio, &targets).unwrap(), &beams, &radio);
        assert_eq!(report.sinr, m.sinr.to_vec());
        assert_eq!(report.sensing_snr, m.sensing_snr.to_vec());
        assert_eq!(report.sum_rate_bps_hz, m.sum_rate_bps_hz);
        assert_eq!(report.tx_power_w, m.tx_power_w);
        assert_eq!(report.normal, [array.normal.x, array.normal.y, array.normal.z]);
    }
}
