//! `sixdma train` refuses nonsense settings with a clear error and exit status 2, before it
//! writes anything.
use std::process::Command;

fn train(args: &[&str]) -> (i32, String, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("sixdma-train-cli-{}-{}", std::process::id(), args.join("_").replace(['-', '.'], "")));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_sixdma"))
        .args(["train", "--quiet", "--episodes", "1", "--out"])
        .arg(&dir)
        .args(args)
        .output()
        .unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into(), dir)
}

#[test]
fn nonsense_flags_are_errors_that_name_the_setting() {
    let cases: [(&[&str], &str); 8] = [
        (&["--batch", "0"], "batch"),
        (&["--noise-std", "nan"], "noise_std"),
        (&["--noise-std-final=-0.1"], "noise_std_final"),
        (&["--checkpoint-every", "0"], "checkpoint_every"),
        (&["--actor-hidden", "0"], "hidden"),
        (&["--teacher-episodes", "0"], "episodes_per_round"),
        (&["--teacher-fit-steps", "0"], "fit_steps"),
        (&["--teacher-margin-db", "inf"], "margin_db"),
    ];
    for (args, key) in cases {
        let (code, stderr, dir) = train(args);
        assert_eq!(code, 2, "{args:?}: exit {code}, stderr {stderr}");
        assert!(stderr.contains(key), "{args:?}: the error does not name `{key}`: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(!dir.join("config.json").exists(), "{args:?} wrote a run folder");
    }
}

/// `sixdma eval --scenario` refuses a scenario of other sizes before it loads anything, naming
/// the key that has the wrong count.
#[test]
fn eval_in_a_scenario_of_other_sizes_names_the_mismatch() {
    let dir = std::env::temp_dir().join(format!("sixdma-eval-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = sixdma_host::scenario::file::DEFAULT_TOML.replace(
        "positions_m = [[12.0, 8.0, 215.0], [-10.0, 12.0, 218.0], [4.0, -14.0, 212.0]]",
        "positions_m = [[12.0, 8.0, 215.0], [-10.0, 12.0, 218.0]]",
    );
    assert_ne!(text, sixdma_host::scenario::file::DEFAULT_TOML, "the test's edit must apply");
    let file = dir.join("two-targets.toml");
    std::fs::write(&file, text).unwrap();
    let out =
        Command::new(env!("CARGO_BIN_EXE_sixdma")).args(["eval"]).arg(dir.join("no-run")).arg("--scenario").arg(&file).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("targets.positions_m") && stderr.contains("compiled for 3"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `sixdma train --main-job` is the main job's configuration, the one the figures' site job
/// trains (`figures::plan::site_config`), and an explicit value beats the main job's.
#[test]
fn the_main_job_flag_is_the_figures_site_configuration_and_explicit_values_win() {
    use sixdma_host::figures::plan::{SITE_TEACHER, site_config};
    use sixdma_host::learn::hdrl::TrainConfig;
    let config = |args: &[&str]| -> TrainConfig {
        // No teacher rounds and no episodes: the run folder's config.json, nothing trained.
        let dir = std::env::temp_dir().join(format!("sixdma-train-cli-{}-main-job-{}", std::process::id(), args.len()));
        let _ = std::fs::remove_dir_all(&dir);
        let out = Command::new(env!("CARGO_BIN_EXE_sixdma"))
            .args(["train", "--quiet", "--main-job", "--teacher-rounds", "0", "--episodes", "0", "--out"])
            .arg(&dir)
            .args(args)
            .output()
            .unwrap();
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        let text = std::fs::read_to_string(dir.join("config.json")).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        serde_json::from_str(&text).unwrap()
    };
    let cli = config(&[]);
    let figures = site_config(SITE_TEACHER, 0, sixdma_host::scenario::file::DEFAULT_TOML.to_string());
    let inputs = |c: &TrainConfig| (c.site_draws, c.site_nominal_share, c.presence, c.shared_uav_actor, c.uav_stations);
    assert_eq!(inputs(&cli), inputs(&figures));
    assert_eq!(cli.teacher.episodes_per_round, figures.teacher.episodes_per_round);
    let own = config(&["--site-nominal-share", "0.5", "--teacher-episodes", "7"]);
    assert_eq!((own.site_nominal_share, own.teacher.episodes_per_round), (0.5, 7));
    assert!(own.site_draws && own.presence && own.uav_stations);
    // The main job's layout 4 cannot be combined with another layout.
    let (code, stderr, _) = train(&["--main-job", "--uav-neighbours"]);
    assert_eq!(code, 2, "{stderr}");
}
