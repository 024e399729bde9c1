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
    let text = sixdma_host::scenario_file::DEFAULT_TOML.replace(
        "positions_m = [[12.0, 8.0, 215.0], [-10.0, 12.0, 218.0], [4.0, -14.0, 212.0]]",
        "positions_m = [[12.0, 8.0, 215.0], [-10.0, 12.0, 218.0]]",
    );
    assert_ne!(text, sixdma_host::scenario_file::DEFAULT_TOML, "the test's edit must apply");
    let file = dir.join("two-targets.toml");
    std::fs::write(&file, text).unwrap();
    let out =
        Command::new(env!("CARGO_BIN_EXE_sixdma")).args(["eval"]).arg(dir.join("no-run")).arg("--scenario").arg(&file).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("targets.positions_m") && stderr.contains("compiled for 3"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
