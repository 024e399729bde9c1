fn main() {
    let (_, s) = sixdma_host::scenario_file::load(None).unwrap();
    let aim = s.limits.sensing_snr_min as f64 * 10f64.powf(0.1);
    let plan = sixdma_host::planner::hover_plan(&s, aim).unwrap();
    println!("teacher stations (aim +1 dB) {:?}", plan.stations_m.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>());
    let ws = sixdma_host::eval::load_weights(std::path::Path::new("runs/default/weights")).unwrap();
    let ctrl = ws.controller(sixdma_core::controller::InferenceMode::F32).unwrap();
    let mut k = 0;
    sixdma_host::eval::play_episode(&ctrl, s, 1_000_000, |env| {
        if k % 5 == 0 && k > 5 && k < 55 {
            let d: Vec<f32> = (0..4).map(|m| (env.uav_positions_m()[m] - plan.stations_m[m]).norm()).collect();
            println!("slot {k}: dist to station {:?} pose {:?}", d, env.pose());
        }
        k += 1;
    })
    .unwrap();
}
