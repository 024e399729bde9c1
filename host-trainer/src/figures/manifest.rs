//! The files `sixdma figures render` writes and `check` expects.

/// The CSVs `render` writes, each checked by parsing it as its row type.
pub const CSV_FILES: [&str; 10] = [
    "convergence.csv",
    "pmax_sweep.csv",
    "tr_sweep.csv",
    "patterns.csv",
    "latency.csv",
    "trajectory.csv",
    "fraction_of_optimizer.csv",
    "sixdma_value.csv",
    "teacher_rounds.csv",
    "imperfect_information.csv",
];

/// The figures `render` writes, each as PNG and SVG.
pub const FIGURES: [&str; 13] = [
    "fig5_reward_beam",
    "fig6_reward_sixdma",
    "fig7_sum_rate_convergence",
    "teacher_rounds",
    "fig7_trajectory_uav1",
    "trajectory_all_uavs",
    "fig8_sum_rate_vs_pmax",
    "fig9_sensing_snr_vs_pmax",
    "fig10_sum_rate_vs_tr",
    "patterns_rotation_only",
    "sixdma_value_pmax",
    "imperfect_information_sum_rate",
    "imperfect_information_gamma_met",
];

/// What `render` copies from the held-out draws' job (a base scenario with a distribution).
pub const DRAWS_FILES: [&str; 3] = ["draws.csv", "draws_fraction.png", "draws_fraction.svg"];

/// Every file `render` writes into the output folder (and [`DRAWS_FILES`] where the plan has
/// a draws job).
pub fn expected_files() -> Vec<String> {
    let mut files: Vec<String> = CSV_FILES.iter().map(|s| s.to_string()).collect();
    for f in FIGURES {
        files.push(format!("{f}.png"));
        files.push(format!("{f}.svg"));
    }
    files.push("RESULTS.md".into());
    files
}
