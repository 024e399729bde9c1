//! The README's "Where it stands" table is `results/standing/standing.json` rendered, and so is
//! `results/standing/STANDING.md`: a figure changed by hand, or a re-measurement not carried
//! to the README, fails here (`sixdma standing` rewrites all three).
use std::path::{Path, PathBuf};

use sixdma_host::standing::{Figure, Standing, nominal_at, parse_eval, readme_block_of, with_readme_block};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn committed() -> Standing {
    serde_json::from_str(&read(&root().join("results/standing/standing.json"))).expect("results/standing/standing.json parses")
}

#[test]
fn the_readme_and_standing_md_are_the_standing_file_rendered() {
    let st = committed();
    let readme = read(&root().join("README.md"));
    assert_eq!(
        readme_block_of(&readme).unwrap(),
        st.readme_block(),
        "README.md's table is not results/standing/standing.json's: run `sixdma standing` (cargo run -p sixdma-host --bin sixdma -- standing)"
    );
    assert_eq!(
        read(&root().join("results/standing/STANDING.md")),
        st.markdown(),
        "results/standing/STANDING.md is stale: run `sixdma standing`"
    );
    // The committed file names the blobs it measured, and every command it ran.
    assert_eq!(st.blobs.len(), 6);
    assert!(st.rows.iter().all(|r| !r.cells.is_empty()));
}

#[test]
fn a_changed_figure_changes_the_block_and_a_missed_target_is_marked() {
    let mut st = committed();
    let before = st.readme_block();
    // The nominal f32 fraction, raised above and lowered below its 0.95 target.
    let row = st.rows.iter_mut().find(|r| r.label.starts_with("the shipped scenario's nominal")).unwrap();
    row.cells[0].figure = Figure::Episodes { fraction: 0.96 };
    let above = st.readme_block();
    assert_ne!(above, before);
    let line = |b: &str| b.lines().find(|l| l.contains("nominal missions, f32")).unwrap().to_string();
    assert!(line(&above).contains("| 0.960 / ") && line(&above).ends_with("| 0.95 |"), "{}", line(&above));
    let row = st.rows.iter_mut().find(|r| r.label.starts_with("the shipped scenario's nominal")).unwrap();
    row.cells[0].figure = Figure::Episodes { fraction: 0.5 };
    assert!(line(&st.readme_block()).ends_with("| 0.95 (**missed**) |"));
    // Rewriting the README touches only its block.
    let readme = format!("# T\n\nbefore\n{before}\nafter\n");
    let rewritten = with_readme_block(&readme, &st).unwrap();
    assert!(rewritten.starts_with("# T\n\nbefore\n") && rewritten.ends_with("\nafter\n") && rewritten.contains("0.500"));
    assert!(readme_block_of("no markers").is_err());
}

#[test]
fn eval_json_is_read_as_the_table_reads_it() {
    let episodes = concat!(
        "{\"policy\":\"learned (f32)\",\"episodes\":2,\"mean_sum_rate_bps_hz\":2.0,\"hard_violations\":0,\"destination_misses\":1}\n",
        "{\"policy\":\"heuristic\",\"episodes\":2,\"mean_sum_rate_bps_hz\":0.1,\"hard_violations\":0,\"destination_misses\":0}\n",
        "{\"policy\":\"optimizer\",\"episodes\":2,\"mean_sum_rate_bps_hz\":2.5,\"hard_violations\":0,\"destination_misses\":0}\n",
    );
    assert_eq!(parse_eval(episodes).unwrap(), (Figure::Episodes { fraction: 0.8 }, 0, 1));
    let draws = "{\"draw_seed\":1}\n{\"draws\":2,\"mean_fraction_of_optimizer\":0.9,\"worst_fraction_of_optimizer\":0.7,\"p10_fraction_of_optimizer\":0.7,\"sensing_met_fraction\":1.0,\"hard_violations\":3,\"destination_misses\":0}\n";
    assert_eq!(parse_eval(draws).unwrap(), (Figure::Draws { mean: 0.9, worst: 0.7, p10: 0.7, sensing_met: 1.0 }, 3, 0));
    assert!(parse_eval("{\"policy\":\"heuristic\"}").is_err());
}

#[test]
fn the_nominal_scenario_at_a_point_changes_only_p_max() {
    let default = read(&root().join("scenarios/default.toml"));
    let at = nominal_at(&default, 20).unwrap();
    let differ: Vec<(&str, &str)> = default.lines().zip(at.lines()).filter(|(a, b)| a != b).collect();
    assert_eq!(differ.len(), 1, "{differ:?}");
    assert!(differ[0].1.starts_with("tx_power_mw_max = 20.0"));
    assert!(nominal_at("x = 1", 20).is_err());
}
