fn main() {
    let (_, s) = sixdma_host::scenario_file::load(None).unwrap();
    let g = s.limits.sensing_snr_min as f64;
    let plan = sixdma_host::planner::hover_plan(&s, g).unwrap();
    for margin_db in [0.0f64, 0.1, 0.25, 0.5, 1.0] {
        let mut planner = sixdma_host::planner::Planner::new(g * 10f64.powf(margin_db / 10.0));
        println!("margin {margin_db} dB: rate at stations {}", planner.solve(&s, &s.rest_pose, &plan.stations_m).unwrap().0);
    }
}
